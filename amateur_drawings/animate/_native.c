/*
 * The animation's two per-frame inner loops in C: rasterising a textured mesh and LZW-encoding a GIF frame.
 *
 * Optional: when this extension is not built (no C compiler at install time) the package falls back to its numpy +
 * OpenCV renderer and to ffmpeg's GIF encoder (amateur_drawings/animate/native.py decides). Both functions follow
 * the numpy code's arithmetic step by step, in float32 and in the same order, so a frame is the same either way
 * (tests/amateur_drawings/animate/test_animate_native.py compares them):
 *
 *   render_mesh  = MeshRenderer.render's screen placement and box + render._affines + render._spans +
 *                  render._span_coordinates + cv2.remap (INTER_LINEAR as OpenCV 5 computes it for float maps: in
 *                  float32, rounded to nearest; constant zero border) + the draw-order write (done last-first here,
 *                  each pixel by the first triangle that covers it).
 *   gif_frame    = GifPalette.indices (5-5-5 key, one table lookup) + GIF LZW (8-bit minimum code size, variable
 *                  code width, a clear code when the table is full) in 255-byte sub-blocks, cropped to the frame's
 *                  opaque pixels.
 *
 * Both release the GIL, so a thread can encode one frame while another renders the next.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include "_buffer.h"
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#ifdef __SSE2__
#include <emmintrin.h>
#define HAVE_SAMPLE_INSIDE 1
#else
#define HAVE_SAMPLE_INSIDE 0
#endif

/* ------------------------------------------------------------------------------------------------ rendering */

typedef struct {
    const uint8_t *pixels; /* RGBA rows */
    int width, height;
} Texture;

/* cv2.remap's INTER_LINEAR for 8-bit RGBA with float maps, as OpenCV 5 computes it: in float32, each row's
 * neighbours mixed by the x fraction, then the two rows by the y fraction, rounded to nearest (even); neighbours
 * outside the texture are 0 (BORDER_CONSTANT). */
static inline uint32_t sample(const Texture *t, float u, float v) {
    if (!(u > -1e6f && u < 1e6f && v > -1e6f && v < 1e6f)) return 0;
    int ix = (int)u, iy = (int)v; /* floor: truncation, one less below zero (|u| < 2^23: exact) */
    ix -= u < (float)ix;
    iy -= v < (float)iy;
    float fu = (float)ix, fv = (float)iy;
    if (ix < -1 || iy < -1 || ix >= t->width || iy >= t->height) return 0;
    float ax = u - fu, ay = v - fv, bx = 1.0f - ax, by = 1.0f - ay;
    static const uint8_t zero[4] = {0, 0, 0, 0};
    const uint8_t *p00, *p01, *p10, *p11;
    size_t stride = (size_t)t->width * 4;
    if (ix >= 0 && iy >= 0 && ix + 1 < t->width && iy + 1 < t->height) {
        p00 = t->pixels + (size_t)iy * stride + (size_t)ix * 4;
        p01 = p00 + 4;
        p10 = p00 + stride;
        p11 = p10 + 4;
    } else {
        int x1 = ix + 1, y1 = iy + 1;
        int in_x0 = ix >= 0 && ix < t->width, in_x1 = x1 >= 0 && x1 < t->width;
        int in_y0 = iy >= 0 && iy < t->height, in_y1 = y1 >= 0 && y1 < t->height;
        p00 = in_x0 && in_y0 ? t->pixels + (size_t)iy * stride + (size_t)ix * 4 : zero;
        p01 = in_x1 && in_y0 ? t->pixels + (size_t)iy * stride + (size_t)x1 * 4 : zero;
        p10 = in_x0 && in_y1 ? t->pixels + (size_t)y1 * stride + (size_t)ix * 4 : zero;
        p11 = in_x1 && in_y1 ? t->pixels + (size_t)y1 * stride + (size_t)x1 * 4 : zero;
    }
#ifdef __SSE2__
    /* The four channels at once: the same float32 products and sums per lane, rounded to nearest even. */
    const __m128i nothing = _mm_setzero_si128();
#define LANES(p) _mm_cvtepi32_ps(_mm_unpacklo_epi16(_mm_unpacklo_epi8(_mm_cvtsi32_si128(*(const int *)(p)), nothing), \
                                                  nothing))
    __m128 top = _mm_add_ps(_mm_mul_ps(LANES(p00), _mm_set1_ps(bx)), _mm_mul_ps(LANES(p01), _mm_set1_ps(ax)));
    __m128 low = _mm_add_ps(_mm_mul_ps(LANES(p10), _mm_set1_ps(bx)), _mm_mul_ps(LANES(p11), _mm_set1_ps(ax)));
#undef LANES
    __m128i value = _mm_cvtps_epi32(_mm_add_ps(_mm_mul_ps(top, _mm_set1_ps(by)), _mm_mul_ps(low, _mm_set1_ps(ay))));
    value = _mm_packs_epi32(value, value);
    return (uint32_t)_mm_cvtsi128_si32(_mm_packus_epi16(value, value));
#else
    uint32_t out = 0;
    for (int c = 0; c < 4; c++) {
        float top = (float)p00[c] * bx + (float)p01[c] * ax, low = (float)p10[c] * bx + (float)p11[c] * ax;
        int value = (int)lrintf(top * by + low * ay);
        out |= (uint32_t)(value < 0 ? 0 : value > 255 ? 255 : value) << (8 * c);
    }
    return out;
#endif
}

#ifdef __SSE2__
/* sample() where the 2 x 2 neighbourhood lies inside the texture (0 <= u < width - 1, 0 <= v < height - 1):
 * the same float32 steps, each row's two neighbours read as one 8-byte load. */
static inline uint32_t sample_inside(const uint8_t *pixels, size_t stride, float u, float v) {
    int ix = (int)u, iy = (int)v;
    float ax = u - (float)ix, ay = v - (float)iy, bx = 1.0f - ax, by = 1.0f - ay;
    const uint8_t *p = pixels + (size_t)iy * stride + (size_t)ix * 4;
    const __m128i nothing = _mm_setzero_si128();
    __m128i row0 = _mm_unpacklo_epi8(_mm_loadl_epi64((const __m128i *)p), nothing);
    __m128i row1 = _mm_unpacklo_epi8(_mm_loadl_epi64((const __m128i *)(p + stride)), nothing);
    __m128 p00 = _mm_cvtepi32_ps(_mm_unpacklo_epi16(row0, nothing));
    __m128 p01 = _mm_cvtepi32_ps(_mm_unpackhi_epi16(row0, nothing));
    __m128 p10 = _mm_cvtepi32_ps(_mm_unpacklo_epi16(row1, nothing));
    __m128 p11 = _mm_cvtepi32_ps(_mm_unpackhi_epi16(row1, nothing));
    __m128 wbx = _mm_set1_ps(bx), wax = _mm_set1_ps(ax);
    __m128 top = _mm_add_ps(_mm_mul_ps(p00, wbx), _mm_mul_ps(p01, wax));
    __m128 low = _mm_add_ps(_mm_mul_ps(p10, wbx), _mm_mul_ps(p11, wax));
    __m128i value = _mm_cvtps_epi32(_mm_add_ps(_mm_mul_ps(top, _mm_set1_ps(by)), _mm_mul_ps(low, _mm_set1_ps(ay))));
    value = _mm_packs_epi32(value, value);
    return (uint32_t)_mm_cvtsi128_si32(_mm_packus_epi16(value, value));
}
#else /* never called without SSE2 (HAVE_SAMPLE_INSIDE is 0): sample() does every pixel */
static inline uint32_t sample_inside(const uint8_t *pixels, size_t stride, float u, float v) {
    (void)pixels, (void)stride, (void)u, (void)v;
    return 0;
}
#endif

/* numpy's minimum and maximum of two finite numbers (libm's fminf / fmaxf are calls). */
static inline float smaller(float a, float b) { return b < a ? b : a; }
static inline float larger(float a, float b) { return b > a ? b : a; }

static inline float slope(float x0, float y0, float x1, float y1) {
    float dy = y1 - y0;
    return dy <= 1e-6f ? 0.0f : (x1 - x0) / dy;
}

/* |coordinates| beyond this (in pixels) are clamped to it before they are rounded to pixel indices. */
#define COORDINATE_LIMIT 1073741824.0f

/* One row's span of a triangle: `last + 1` pixels from `out` (and their `done` flags), the texture coordinate
 * (first_u, first_v) + place * (a00, a10); pixels a triangle drawn before covers are left as they are. */
static inline void draw_span(uint32_t *out, uint8_t *done, int last, float a00, float a10, float first_u,
                             float first_v, float end_u, float end_v, const Texture *texture, float inside_u,
                             float inside_v) {
    /* The coordinate is linear along the span: both ends inside means every pixel's neighbourhood is. */
    if (HAVE_SAMPLE_INSIDE && first_u >= 0.0f && end_u >= 0.0f && first_v >= 0.0f && end_v >= 0.0f &&
        first_u < inside_u && end_u < inside_u && first_v < inside_v && end_v < inside_v) {
        const size_t stride = (size_t)texture->width * 4;
        for (int place = 0; place <= last; place++) {
            if (done[place]) continue;
            float along = (float)place;
            done[place] = 1;
            out[place] = sample_inside(texture->pixels, stride, a00 * along + first_u, a10 * along + first_v);
        }
    } else {
        for (int place = 0; place <= last; place++) {
            if (done[place]) continue;
            float along = (float)place;
            done[place] = 1;
            out[place] = sample(texture, a00 * along + first_u, a10 * along + first_v);
        }
    }
}

/* x86-64's baseline (SSE2) has no rounding instruction: floorf and ceilf per pixel row take a dozen instructions
 * there, one with SSE4.1, which nearly every x86-64 CPU has; a copy for each, picked at load time. */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define PER_CPU __attribute__((target_clones("sse4.1", "default")))
#else
#define PER_CPU
#endif

/* One triangle: its affine (render._affines), its spans (render._edge_table / _table_spans) and its pixels
 * (render._span_coordinates), each sampled and written over what earlier triangles wrote. */
PER_CPU static Py_ssize_t draw_triangle(const float X[3], const float Y[3], const float U[3], const float V[3], float expand,
                                int box_w, int box_h, uint32_t *frame, Py_ssize_t frame_width, int x0, int y0,
                                const Texture *texture, uint8_t *drawn) {
    for (int k = 0; k < 3; k++)
        if (!isfinite(X[k]) || !isfinite(Y[k])) return 0;
    float sx0 = X[0], sy0 = Y[0];
    float e1x = X[1] - sx0, e1y = Y[1] - sy0, e2x = X[2] - sx0, e2y = Y[2] - sy0;
    float det = e1x * e2y - e2x * e1y;
    if (!(fabsf(det) > 1e-6f)) return 0; /* collapsed: no map */
    float inv = 1.0f / det;
    float i00 = e2y * inv, i01 = -e2x * inv, i10 = -e1y * inv, i11 = e1x * inv;
    float tx0 = U[0], ty0 = V[0];
    float t1x = U[1] - tx0, t1y = V[1] - ty0, t2x = U[2] - tx0, t2y = V[2] - ty0;
    float a00 = t1x * i00 + t2x * i10, a01 = t1x * i01 + t2x * i11;
    float a10 = t1y * i00 + t2y * i10, a11 = t1y * i01 + t2y * i11;
    float b0 = tx0 - a00 * sx0 - a01 * sy0, b1 = ty0 - a10 * sx0 - a11 * sy0;

    /* Corners by y: top a, middle b, bottom c (the numpy code's three-swap network). */
    float x0_ = X[0], y0_ = Y[0], x1_ = X[1], y1_ = Y[1], x2_ = X[2], y2_ = Y[2];
    /* Each swap as selects, not a branch: which way it goes is a coin toss per triangle. */
#define SWAP_IF_BELOW(xa, ya, xb, yb)                                                                                \
    do {                                                                                                           \
        int swap = yb < ya;                                                                                        \
        float nxa = swap ? xb : xa, nya = swap ? yb : ya, nxb = swap ? xa : xb, nyb = swap ? ya : yb;             \
        xa = nxa, ya = nya, xb = nxb, yb = nyb;                                                                    \
    } while (0)
    SWAP_IF_BELOW(x0_, y0_, x1_, y1_);
    SWAP_IF_BELOW(x1_, y1_, x2_, y2_);
    SWAP_IF_BELOW(x0_, y0_, x1_, y1_);
#undef SWAP_IF_BELOW
    float ax = x0_, ay = y0_, bx = x1_, by = y1_, cx = x2_, cy = y2_;
    if (cy - ay <= 1e-6f) { /* all on one row: from the leftmost to the rightmost */
        float lo = smaller(smaller(X[0], X[1]), X[2]), hi = larger(larger(X[0], X[1]), X[2]);
        ax = lo, bx = hi, cx = hi;
    }
    float ac = slope(ax, ay, cx, cy), ab = slope(ax, ay, bx, by), bc = slope(bx, by, cx, cy);
    /* Rows and columns are clamped to the box (and coordinates to +-2^30) before they become integers: a vertex
     * far outside the frame must not overflow a conversion into an index. */
    float top = smaller(ceilf(ay - expand), (float)box_h);
    float bottom = larger(smaller(floorf(cy + expand), (float)(box_h - 1)), -1.0f);
    int row0 = top > 0.0f ? (int)top : 0, row1 = (int)bottom;
    Py_ssize_t covered = 0;
    /* Largest coordinates (exclusive) whose 2 x 2 neighbourhood is inside the texture, a margin short of it. */
    const float inside_u = (float)(texture->width - 1) - 1e-3f, inside_v = (float)(texture->height - 1) - 1e-3f;
#ifdef __SSE2__
    /* Four rows at a time: the scalar loop's float32 steps per lane (its ceil and floor as truncation and a
     * correction: the same integers for coordinates of this size), then each row's span. */
    const __m128 one = _mm_set1_ps(1.0f), zero = _mm_setzero_ps();
    const __m128 v_ay = _mm_set1_ps(ay), v_by = _mm_set1_ps(by), v_cy = _mm_set1_ps(cy), v_ax = _mm_set1_ps(ax);
    const __m128 v_bx = _mm_set1_ps(bx), v_ac = _mm_set1_ps(ac), v_ab = _mm_set1_ps(ab), v_bc = _mm_set1_ps(bc);
    const __m128 v_expand = _mm_set1_ps(expand), v_last_col = _mm_set1_ps((float)(box_w - 1));
    const __m128 v_limit_low = _mm_set1_ps(-COORDINATE_LIMIT), v_limit_high = _mm_set1_ps(COORDINATE_LIMIT);
    const __m128 v_a00 = _mm_set1_ps(a00), v_a01 = _mm_set1_ps(a01), v_b0 = _mm_set1_ps(b0);
    const __m128 v_a10 = _mm_set1_ps(a10), v_a11 = _mm_set1_ps(a11), v_b1 = _mm_set1_ps(b1);
    for (int block = row0; block <= row1; block += 4) {
        __m128 rows = _mm_setr_ps((float)block, (float)(block + 1), (float)(block + 2), (float)(block + 3));
        __m128 y = _mm_min_ps(_mm_max_ps(rows, v_ay), v_cy);
        __m128 below = _mm_sub_ps(y, v_ay);
        __m128 x_long = _mm_add_ps(v_ax, _mm_mul_ps(below, v_ac));
        __m128 upper = _mm_add_ps(v_ax, _mm_mul_ps(below, v_ab));
        __m128 lower = _mm_add_ps(v_bx, _mm_mul_ps(_mm_sub_ps(y, v_by), v_bc));
        __m128 above_b = _mm_cmplt_ps(y, v_by);
        __m128 x_short = _mm_or_ps(_mm_and_ps(above_b, upper), _mm_andnot_ps(above_b, lower));
        __m128 low = _mm_max_ps(_mm_sub_ps(_mm_min_ps(x_long, x_short), v_expand), v_limit_low);
        __m128 high = _mm_min_ps(_mm_add_ps(_mm_max_ps(x_long, x_short), v_expand), v_limit_high);
        __m128 t_low = _mm_cvtepi32_ps(_mm_cvttps_epi32(low)), t_high = _mm_cvtepi32_ps(_mm_cvttps_epi32(high));
        __m128 left = _mm_add_ps(t_low, _mm_and_ps(_mm_cmplt_ps(t_low, low), one));      /* ceil */
        __m128 right = _mm_sub_ps(t_high, _mm_and_ps(_mm_cmpgt_ps(t_high, high), one)); /* floor */
        __m128 c0f = _mm_max_ps(left, zero), c1f = _mm_min_ps(right, v_last_col);
        __m128i c0 = _mm_cvttps_epi32(c0f), c1 = _mm_cvttps_epi32(c1f);
        __m128 first_u = _mm_add_ps(_mm_add_ps(_mm_mul_ps(v_a00, c0f), _mm_mul_ps(v_a01, rows)), v_b0);
        __m128 first_v = _mm_add_ps(_mm_add_ps(_mm_mul_ps(v_a10, c0f), _mm_mul_ps(v_a11, rows)), v_b1);
        __m128 last = _mm_cvtepi32_ps(_mm_sub_epi32(c1, c0));
        __m128 end_u = _mm_add_ps(_mm_mul_ps(v_a00, last), first_u), end_v = _mm_add_ps(_mm_mul_ps(v_a10, last), first_v);
        int32_t lane_c0[4], lane_c1[4];
        float lane_fu[4], lane_fv[4], lane_eu[4], lane_ev[4];
        _mm_storeu_si128((__m128i *)lane_c0, c0);
        _mm_storeu_si128((__m128i *)lane_c1, c1);
        _mm_storeu_ps(lane_fu, first_u), _mm_storeu_ps(lane_fv, first_v);
        _mm_storeu_ps(lane_eu, end_u), _mm_storeu_ps(lane_ev, end_v);
        for (int lane = 0; lane < 4 && block + lane <= row1; lane++) {
            int row = block + lane, start = lane_c0[lane], span = lane_c1[lane] - start;
            if (span < 0) continue;
            draw_span(frame + (Py_ssize_t)(row + y0) * frame_width + start + x0, drawn + (Py_ssize_t)row * box_w + start,
                      span, a00, a10, lane_fu[lane], lane_fv[lane], lane_eu[lane], lane_ev[lane], texture, inside_u,
                      inside_v);
            covered += span + 1;
        }
    }
#else
    for (int row = row0; row <= row1; row++) {
        float y = smaller(larger((float)row, ay), cy);
        float below = y - ay;
        float x_long = ax + below * ac;
        float x_short = y < by ? ax + below * ab : bx + (y - by) * bc;
        float low = larger(smaller(x_long, x_short) - expand, -COORDINATE_LIMIT);
        float high = smaller(larger(x_long, x_short) + expand, COORDINATE_LIMIT);
        float left = ceilf(low), right = floorf(high);
        int c0 = left > 0.0f ? (int)left : 0;
        int c1 = right < (float)(box_w - 1) ? (int)right : box_w - 1;
        if (c1 < c0) continue;
        float xf = (float)c0, yf = (float)row;
        float first_u = a00 * xf + a01 * yf + b0, first_v = a10 * xf + a11 * yf + b1;
        int last = c1 - c0;
        float end_u = a00 * (float)last + first_u, end_v = a10 * (float)last + first_v;
        draw_span(frame + (Py_ssize_t)(row + y0) * frame_width + c0 + x0, drawn + (Py_ssize_t)row * box_w + c0, last,
                  a00, a10, first_u, first_v, end_u, end_v, texture, inside_u, inside_v);
        covered += c1 - c0 + 1;
    }
#endif
    return covered;
}


PyDoc_STRVAR(render_mesh_doc,
             "render_mesh(frame, frame_width, frame_height, vertices, origin_x, origin_y, scale, corners, us, vs, "
             "texture, texture_width, texture_height, expand) -> covered pixels\n\n"
             "MeshRenderer.render's work: the mesh's V vertices (float64 (V, 2), texture space) placed on the frame "
             "(screen = (vertex - origin) * scale, in float32), the figure's box, and T triangles (corners: int64 "
             "vertex indices, corner-major (3, T); us, vs: their corners' texture coordinates, float32 (3, T)) "
             "drawn in order into the RGBA frame (bytes-like, writable, zero where nothing is drawn).");

static PyObject *render_mesh(PyObject *self, PyObject *args) {
    PyObject *frame_obj, *vertices_obj, *corners_obj, *us_obj, *vs_obj, *texture_obj;
    Py_ssize_t frame_width, frame_height, texture_width, texture_height;
    double origin_x, origin_y, scale;
    float expand;
    if (!PyArg_ParseTuple(args, "OnnOdddOOOOnnf", &frame_obj, &frame_width, &frame_height, &vertices_obj,
                          &origin_x, &origin_y, &scale, &corners_obj, &us_obj, &vs_obj, &texture_obj, &texture_width,
                          &texture_height, &expand))
        return NULL;
    if (frame_width <= 0 || frame_height <= 0 || texture_width <= 0 || texture_height <= 0 ||
        frame_width > (1 << 24) || frame_height > (1 << 24)) {
        PyErr_SetString(PyExc_ValueError, "render_mesh: frame and texture sides must be positive");
        return NULL;
    }
    Py_buffer frame, vertices, corners, us, vs, texture;
    Py_buffer *views[6] = {&frame, &vertices, &corners, &us, &vs, &texture};
    int got = 0;
    float *screen = NULL;
    if (get_buffer(frame_obj, &frame, 1, frame_width * frame_height * 4, "frame") < 0) goto fail;
    got = 1;
    if (PyObject_GetBuffer(vertices_obj, &vertices, PyBUF_C_CONTIGUOUS) < 0) goto fail;
    got = 2;
    if (PyObject_GetBuffer(corners_obj, &corners, PyBUF_C_CONTIGUOUS) < 0) goto fail;
    got = 3;
    if (vertices.len % (2 * sizeof(double)) || corners.len % (3 * sizeof(int64_t))) {
        PyErr_SetString(PyExc_ValueError, "render_mesh: vertices must be float64 (V, 2) and corners int64 (3, T)");
        goto fail;
    }
    Py_ssize_t count = corners.len / (3 * (Py_ssize_t)sizeof(int64_t)), covered = 0;
    Py_ssize_t vertex_count = vertices.len / (2 * (Py_ssize_t)sizeof(double));
    if (get_buffer(us_obj, &us, 0, count * 3 * (Py_ssize_t)sizeof(float), "us") < 0) goto fail;
    got = 4;
    if (get_buffer(vs_obj, &vs, 0, count * 3 * (Py_ssize_t)sizeof(float), "vs") < 0) goto fail;
    got = 5;
    if (get_buffer(texture_obj, &texture, 0, texture_width * texture_height * 4, "texture") < 0) goto fail;
    got = 6;
    const int64_t *index = corners.buf;
    for (Py_ssize_t k = 0; k < 3 * count; k++) {
        if (index[k] < 0 || index[k] >= vertex_count) {
            PyErr_Format(PyExc_ValueError, "render_mesh: corner %zd names vertex %lld of %zd", k, (long long)index[k],
                         vertex_count);
            goto fail;
        }
    }
    if (vertex_count == 0 || count == 0) goto done;
    screen = malloc(2 * (size_t)vertex_count * sizeof(float));
    if (!screen) {
        PyErr_NoMemory();
        goto fail;
    }
    int out_of_memory = 0;
    Py_BEGIN_ALLOW_THREADS
    /* render(): screen coordinates in float32, the figure's box (a pixel's margin, clipped to the frame), corners
     * relative to it. */
    const double *xy = vertices.buf;
    float low_x = INFINITY, low_y = INFINITY, high_x = -INFINITY, high_y = -INFINITY;
    for (Py_ssize_t v = 0; v < vertex_count; v++) {
        float sx = (float)((xy[2 * v] - origin_x) * scale), sy = (float)((xy[2 * v + 1] - origin_y) * scale);
        screen[2 * v] = sx, screen[2 * v + 1] = sy;
        low_x = smaller(low_x, sx), high_x = larger(high_x, sx), low_y = smaller(low_y, sy), high_y = larger(high_y, sy);
    }
    double bounds[4] = {floor(low_x) - 1.0, floor(low_y) - 1.0, ceil(high_x) + 2.0, ceil(high_y) + 2.0};
    int box[4];
    for (int b = 0; b < 4; b++) {
        double side = b % 2 ? (double)frame_height : (double)frame_width;
        box[b] = bounds[b] != bounds[b] ? 0 : (int)(bounds[b] < 0.0 ? 0.0 : bounds[b] > side ? side : bounds[b]);
    }
    int x0 = box[0], y0 = box[1], box_w = box[2] - box[0], box_h = box[3] - box[1];
    /* Triangles are drawn last first, each pixel by the first that covers it (the one drawn last in draw order:
     * the same frame as painting in order, sampling each pixel once). */
    uint8_t *drawn = box_w > 0 && box_h > 0 ? calloc((size_t)box_w * box_h, 1) : NULL;
    if (drawn) {
        float fx0 = (float)x0, fy0 = (float)y0;
        const float *fu = us.buf, *fv = vs.buf;
        Texture tex = {texture.buf, (int)texture_width, (int)texture_height};
        for (Py_ssize_t t = count - 1; t >= 0; t--) {
            float X[3], Y[3], U[3], V[3];
            for (int k = 0; k < 3; k++) {
                int64_t corner = index[k * count + t];
                X[k] = screen[2 * corner] - fx0, Y[k] = screen[2 * corner + 1] - fy0;
                U[k] = fu[k * count + t], V[k] = fv[k * count + t];
            }
            covered += draw_triangle(X, Y, U, V, expand, box_w, box_h, (uint32_t *)frame.buf, frame_width, x0, y0,
                                     &tex, drawn);
        }
    }
    out_of_memory = box_w > 0 && box_h > 0 && !drawn;
    free(drawn);
    Py_END_ALLOW_THREADS
    if (out_of_memory) {
        PyErr_NoMemory();
        goto fail;
    }
done:
    free(screen);
    for (int i = 0; i < got; i++) PyBuffer_Release(views[i]);
    return PyLong_FromSsize_t(covered);
fail:
    free(screen);
    for (int i = 0; i < got; i++) PyBuffer_Release(views[i]);
    return NULL;
}

/* ------------------------------------------------------------------------------------------------ GIF LZW */
#include "_native_gif.c"

static PyMethodDef methods[] = {
    {"render_mesh", render_mesh, METH_VARARGS, render_mesh_doc},
    {"gif_frame", gif_frame, METH_VARARGS, gif_frame_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_native",
                                    "The animation's per-frame inner loops in C (optional; see native.py).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__native(void) { return PyModule_Create(&module); }
