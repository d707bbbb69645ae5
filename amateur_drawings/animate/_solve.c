/*
 * ARAP's linear algebra in C, so the animation job needs no SciPy: a symmetric positive definite matrix's
 * envelope (skyline) Cholesky factor, its solve for many right-hand sides at once, and a CSR matrix times a dense
 * matrix. Optional like _native (amateur_drawings/animate/native.py decides; without it arap.py uses SciPy's
 * SuperLU and sparse products, and tests/amateur_drawings/animate/test_animate_arap.py compares the two).
 *
 * The envelope of a symmetric n x n matrix: row i is stored from its first nonzero column first[i] to the diagonal,
 * rows one after the other (row i at offsets[i], offsets[i + 1] - offsets[i] = i - first[i] + 1). A Cholesky factor
 * L (A = L L^T) has no nonzero left of a row's first nonzero, so it is computed in place in the same storage. With a
 * reverse Cuthill-McKee ordering (arap.py) a mesh's envelope is a few percent of the dense matrix.
 *
 * Every function checks its buffers' sizes and indices first and releases the GIL while it computes.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include "_buffer.h"
#include <math.h>
#include <stdint.h>
#include <string.h>


/* The envelope's shape: first[i] in [0, i], offsets[0] = 0, offsets[i + 1] - offsets[i] = i - first[i] + 1 and
 * offsets[n] = entries. 0 when it holds, else -1 with a ValueError set. */
static int check_envelope(const int64_t *first, const int64_t *offsets, Py_ssize_t n, Py_ssize_t entries) {
    if (offsets[0] != 0 || offsets[n] != entries) {
        PyErr_SetString(PyExc_ValueError, "envelope: offsets must start at 0 and end at the number of entries");
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++)
        if (first[i] < 0 || first[i] > i || offsets[i + 1] - offsets[i] != i - first[i] + 1) {
            PyErr_Format(PyExc_ValueError, "envelope: row %zd: first column or length out of shape", i);
            return -1;
        }
    return 0;
}

/* Parses (first, offsets, envelope) with n = len(first): the three buffers, checked. */
static int get_envelope(PyObject *first_obj, PyObject *offsets_obj, PyObject *env_obj, int writable, Py_buffer *first,
                        Py_buffer *offsets, Py_buffer *env, Py_ssize_t *n) {
    if (PyObject_GetBuffer(first_obj, first, PyBUF_C_CONTIGUOUS) < 0) return -1;
    *n = first->len / 8;
    if (*n <= 0 || first->len % 8) {
        PyErr_SetString(PyExc_ValueError, "envelope: first must be a non-empty int64 array");
        PyBuffer_Release(first);
        return -1;
    }
    if (get_buffer(offsets_obj, offsets, 0, (*n + 1) * 8, "envelope offsets") < 0) {
        PyBuffer_Release(first);
        return -1;
    }
    const int64_t *off = offsets->buf;
    Py_ssize_t entries = off[*n];
    if (entries < *n || entries > PY_SSIZE_T_MAX / 8 || get_buffer(env_obj, env, writable, entries * 8, "envelope") < 0) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "envelope: bad number of entries");
        PyBuffer_Release(first);
        PyBuffer_Release(offsets);
        return -1;
    }
    if (check_envelope(first->buf, off, *n, entries) < 0) {
        PyBuffer_Release(first);
        PyBuffer_Release(offsets);
        PyBuffer_Release(env);
        return -1;
    }
    return 0;
}

PyDoc_STRVAR(envelope_factor_doc,
             "envelope_factor(first, offsets, envelope) -> None\n\n"
             "The Cholesky factor L of a symmetric positive definite matrix (its lower envelope: first, offsets "
             "int64, envelope float64, see _solve.c), in place. ValueError when the matrix is not positive definite.");

static PyObject *envelope_factor(PyObject *self, PyObject *args) {
    PyObject *first_obj, *offsets_obj, *env_obj;
    if (!PyArg_ParseTuple(args, "OOO", &first_obj, &offsets_obj, &env_obj)) return NULL;
    Py_buffer first_view, offsets_view, env_view;
    Py_ssize_t n, failed = -1;
    if (get_envelope(first_obj, offsets_obj, env_obj, 1, &first_view, &offsets_view, &env_view, &n) < 0) return NULL;
    const int64_t *first = first_view.buf, *offsets = offsets_view.buf;
    double *env = env_view.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n && failed < 0; i++) {
        const int64_t fi = first[i];
        double *row = env + offsets[i] - fi; /* row[k], k in [fi, i] */
        for (int64_t j = fi; j < i; j++) {
            const int64_t fj = first[j];
            const double *other = env + offsets[j] - fj;
            double sum = row[j];
            for (int64_t k = fi > fj ? fi : fj; k < j; k++) sum -= row[k] * other[k];
            row[j] = sum / other[j];
        }
        double diagonal = row[i];
        for (int64_t k = fi; k < i; k++) diagonal -= row[k] * row[k];
        if (!(diagonal > 0.0)) failed = i; /* also NaN */
        else row[i] = sqrt(diagonal);
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&first_view);
    PyBuffer_Release(&offsets_view);
    PyBuffer_Release(&env_view);
    if (failed >= 0) {
        PyErr_Format(PyExc_ValueError, "envelope_factor: the matrix is not positive definite (row %zd)", failed);
        return NULL;
    }
    Py_RETURN_NONE;
}

PyDoc_STRVAR(envelope_solve_doc,
             "envelope_solve(first, offsets, factor, rhs, columns) -> None\n\n"
             "Solves L L^T X = B in place for B (rhs: float64 (n, columns), C order), L from envelope_factor.");

static PyObject *envelope_solve(PyObject *self, PyObject *args) {
    PyObject *first_obj, *offsets_obj, *env_obj, *rhs_obj;
    Py_ssize_t m;
    if (!PyArg_ParseTuple(args, "OOOOn", &first_obj, &offsets_obj, &env_obj, &rhs_obj, &m)) return NULL;
    Py_buffer first_view, offsets_view, env_view, rhs_view;
    Py_ssize_t n;
    if (get_envelope(first_obj, offsets_obj, env_obj, 0, &first_view, &offsets_view, &env_view, &n) < 0) return NULL;
    if (m <= 0 || m > PY_SSIZE_T_MAX / 8 / n || get_buffer(rhs_obj, &rhs_view, 1, n * m * 8, "rhs") < 0) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "envelope_solve: bad number of columns");
        PyBuffer_Release(&first_view);
        PyBuffer_Release(&offsets_view);
        PyBuffer_Release(&env_view);
        return NULL;
    }
    const int64_t *first = first_view.buf, *offsets = offsets_view.buf;
    const double *env = env_view.buf;
    double *x = rhs_view.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) { /* L y = b, row by row */
        const double *row = env + offsets[i] - first[i];
        double *restrict xi = x + i * m;
        for (int64_t k = first[i]; k < i; k++) {
            const double value = row[k];
            const double *restrict xk = x + k * m; /* another row: no overlap */
            for (Py_ssize_t c = 0; c < m; c++) xi[c] -= value * xk[c];
        }
        const double inverse = 1.0 / row[i];
        for (Py_ssize_t c = 0; c < m; c++) xi[c] *= inverse;
    }
    for (Py_ssize_t i = n - 1; i >= 0; i--) { /* L^T x = y: row i of L is column i of L^T */
        const double *row = env + offsets[i] - first[i];
        double *restrict xi = x + i * m;
        const double inverse = 1.0 / row[i];
        for (Py_ssize_t c = 0; c < m; c++) xi[c] *= inverse;
        for (int64_t k = first[i]; k < i; k++) {
            const double value = row[k];
            double *restrict xk = x + k * m;
            for (Py_ssize_t c = 0; c < m; c++) xk[c] -= value * xi[c];
        }
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&first_view);
    PyBuffer_Release(&offsets_view);
    PyBuffer_Release(&env_view);
    PyBuffer_Release(&rhs_view);
    Py_RETURN_NONE;
}

PyDoc_STRVAR(csr_matmul_doc,
             "csr_matmul(indptr, indices, data, dense, columns, out) -> None\n\n"
             "out = A @ dense for the CSR matrix A (indptr int64 (n + 1,), indices int64, data float64) and dense "
             "(float64 (k, columns), C order, k = len(dense) / columns); out: float64 (n, columns), written.");

static PyObject *csr_matmul(PyObject *self, PyObject *args) {
    PyObject *indptr_obj, *indices_obj, *data_obj, *dense_obj, *out_obj;
    Py_ssize_t m;
    if (!PyArg_ParseTuple(args, "OOOOnO", &indptr_obj, &indices_obj, &data_obj, &dense_obj, &m, &out_obj))
        return NULL;
    Py_buffer indptr_view, indices_view, data_view, dense_view, out_view;
    PyObject *result = NULL;
    int held = 0;
    if (m <= 0) {
        PyErr_SetString(PyExc_ValueError, "csr_matmul: columns must be positive");
        return NULL;
    }
    if (PyObject_GetBuffer(indptr_obj, &indptr_view, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    held = 1;
    Py_ssize_t n = indptr_view.len / 8 - 1;
    const int64_t *indptr = indptr_view.buf;
    if (n < 0 || indptr_view.len % 8 || indptr[0] != 0) {
        PyErr_SetString(PyExc_ValueError, "csr_matmul: indptr must be int64, starting at 0");
        goto done;
    }
    Py_ssize_t nnz = indptr[n];
    for (Py_ssize_t i = 0; i < n; i++)
        if (indptr[i + 1] < indptr[i]) {
            PyErr_SetString(PyExc_ValueError, "csr_matmul: indptr must not decrease");
            goto done;
        }
    if (nnz < 0 || nnz > PY_SSIZE_T_MAX / 8 || get_buffer(indices_obj, &indices_view, 0, nnz * 8, "indices") < 0) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "csr_matmul: bad indptr");
        goto done;
    }
    held = 2;
    if (get_buffer(data_obj, &data_view, 0, nnz * 8, "data") < 0) goto done;
    held = 3;
    if (PyObject_GetBuffer(dense_obj, &dense_view, PyBUF_C_CONTIGUOUS) < 0) goto done;
    held = 4;
    if (dense_view.len % (8 * m)) {
        PyErr_SetString(PyExc_ValueError, "csr_matmul: dense is not (k, columns) float64");
        goto done;
    }
    Py_ssize_t k = dense_view.len / 8 / m;
    const int64_t *indices = indices_view.buf;
    for (Py_ssize_t e = 0; e < nnz; e++)
        if (indices[e] < 0 || indices[e] >= k) {
            PyErr_Format(PyExc_ValueError, "csr_matmul: column index %lld outside the %zd rows of dense",
                         (long long)indices[e], k);
            goto done;
        }
    if (n > PY_SSIZE_T_MAX / 8 / m || get_buffer(out_obj, &out_view, 1, n * m * 8, "out") < 0) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "csr_matmul: out too large");
        goto done;
    }
    held = 5;
    const double *data = data_view.buf, *dense = dense_view.buf;
    double *out = out_view.buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        double *restrict row = out + i * m;
        memset(row, 0, (size_t)m * sizeof(double));
        for (int64_t e = indptr[i]; e < indptr[i + 1]; e++) {
            const double value = data[e];
            const double *restrict source = dense + indices[e] * m;
            for (Py_ssize_t c = 0; c < m; c++) row[c] += value * source[c];
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    if (held >= 5) PyBuffer_Release(&out_view);
    if (held >= 4) PyBuffer_Release(&dense_view);
    if (held >= 3) PyBuffer_Release(&data_view);
    if (held >= 2) PyBuffer_Release(&indices_view);
    if (held >= 1) PyBuffer_Release(&indptr_view);
    return result;
}

static PyMethodDef methods[] = {
    {"envelope_factor", envelope_factor, METH_VARARGS, envelope_factor_doc},
    {"envelope_solve", envelope_solve, METH_VARARGS, envelope_solve_doc},
    {"csr_matmul", csr_matmul, METH_VARARGS, csr_matmul_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_solve",
                                    "ARAP's envelope Cholesky and sparse products in C (optional; see native.py).",
                                    -1, methods};

PyMODINIT_FUNC PyInit__solve(void) { return PyModule_Create(&module); }
