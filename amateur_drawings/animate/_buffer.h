/* The one buffer check of the animation's C extensions (_native.c, _solve.c): a C-contiguous buffer of exactly
 * `length` bytes (writable when asked), else -1 with a ValueError naming it. */
#ifndef AMATEUR_DRAWINGS_BUFFER_H
#define AMATEUR_DRAWINGS_BUFFER_H
#include <Python.h>

static int get_buffer(PyObject *object, Py_buffer *view, int writable, Py_ssize_t length, const char *name) {
    if (PyObject_GetBuffer(object, view, (writable ? PyBUF_WRITABLE : 0) | PyBUF_C_CONTIGUOUS) < 0) return -1;
    if (view->len != length) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, expected %zd", name, view->len, length);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

#endif
