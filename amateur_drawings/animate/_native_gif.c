/*
 * The GIF half of the _native extension (included by _native.c, one translation unit): a frame's palette indices
 * (GifPalette's one-lookup quantiser) LZW-encoded as a GIF image, exactly, or lossily (near: a string may take, in
 * place of a pixel's own index, one of the few indices whose colours are nearest its own, when the string table
 * has that longer string: the decoded pixel is then that colour, never farther than the tolerance the table was
 * built for; gifsicle's --lossy is the same idea).
 */

/* GIF LZW with the usual string table (a hash table), except for runs of transparent pixels (the box around a
 * figure is half transparent), which skip it: LZW's dictionary holds every prefix of its strings, so the strings of
 * n transparent indices in it are exactly n = 1..K, and a run of r more is matched by one array lookup, or by one
 * new code for each string it outgrows. The table is cleared when it reaches LZW_MAX_CODES codes. */
#define LZW_MAX_CODES 4096
/* Alpha >= 128: the top bit of an RGBA pixel read as a little-endian 32-bit word. */
#define OPAQUE_BIT 0x80000000u
#define HASH_BITS 14
#define HASH_SIZE (1 << HASH_BITS)
#define CLEAR_CODE 256
#define END_CODE 257
/* Candidates per index in a lossy table (GifPalette.near: 256 rows of NEAR_CANDIDATES indices, 255 ends a row). */
#define NEAR_CANDIDATES 8

typedef struct {
    const uint8_t *frame; /* RGBA */
    const uint8_t *lookup; /* 65536 */
    Py_ssize_t stride;     /* bytes per frame row */
    int x, y, w, h;
    int clear;             /* the index of every transparent pixel (alpha < 128), or -1 if the lookup has none */
    const uint8_t *near;   /* lossy: per index, the indices it may be written as, nearest first; NULL: exact */
} Crop;

typedef struct {
    uint8_t *out; /* at least 2 bytes per pixel + 16 */
    size_t length;
    uint64_t bits;
    int count, width;
    unsigned next, prefix;
    unsigned run, longest; /* the prefix is `run` transparent indices (0: it is not); the dictionary has 1..longest */
    const Crop *crop;
    uint16_t run_code[LZW_MAX_CODES + 1]; /* run_code[n]: the code of n transparent indices */
    /* (prefix << 8 | byte) << 12 | code in one word (codes are >= 258, so 0 is empty), at most a quarter full
     * (64 KB: of 12- to 15-bit tables, the fastest on the bench's frames). */
    uint32_t table[HASH_SIZE];
} Lzw;

/* Codes are packed from the low bits up; whole 32-bit words are stored (little-endian), the rest kept in `bits`. */
static inline void put_code(Lzw *z, unsigned code, int width) {
    z->bits |= (uint64_t)code << z->count;
    z->count += width;
    if (z->count >= 32) {
        uint32_t word = (uint32_t)z->bits;
        uint8_t bytes[4] = {(uint8_t)word, (uint8_t)(word >> 8), (uint8_t)(word >> 16), (uint8_t)(word >> 24)};
        memcpy(z->out + z->length, bytes, 4);
        z->length += 4;
        z->bits >>= 32;
        z->count -= 32;
    }
}

/* The bits still held, as whole bytes (the last one padded with zeros). */
static inline void flush_bits(Lzw *z) {
    while (z->count > 0) {
        z->out[z->length++] = (uint8_t)z->bits;
        z->bits >>= 8;
        z->count -= 8;
    }
    z->bits = 0, z->count = 0;
}

static inline void lzw_reset(Lzw *z) {
    memset(z->table, 0, sizeof z->table);
    z->width = 9;
    z->next = END_CODE + 1;
    z->longest = 1;
    z->run_code[1] = (uint16_t)(z->crop->clear < 0 ? 0 : z->crop->clear);
}

/* GifPalette's 16-bit key of an RGBA pixel (read as a little-endian word): opaque << 15 | r5 << 10 | g5 << 5 | b5. */
static inline unsigned key_of(uint32_t pixel) {
    return (pixel >> 16 & 0x8000u) | (pixel << 7 & 0x7C00u) | (pixel >> 6 & 0x3E0u) | (pixel >> 19 & 0x1Fu);
}

static inline const uint32_t *row_of(const Crop *c, int row) {
    return (const uint32_t *)(c->frame + (Py_ssize_t)(c->y + row) * c->stride + (Py_ssize_t)c->x * 4);
}

/* After a new code: the width the decoder will read the next code with, and a clear when the table is full. */
static inline void lzw_added(Lzw *z) {
    if (z->next > (1u << z->width)) z->width++;
    if (z->next == LZW_MAX_CODES) { /* table full: start again */
        put_code(z, CLEAR_CODE, z->width);
        lzw_reset(z);
    }
}

/* The stream, starting with its clear code, at the crop's first pixel. */
static void lzw_start(Lzw *z, const Crop *c, uint8_t *out) {
    z->out = out, z->length = 0, z->bits = 0, z->count = 0;
    z->crop = c;
    lzw_reset(z);
    put_code(z, CLEAR_CODE, 9);
    z->prefix = c->lookup[key_of(row_of(c, 0)[0])];
    z->run = (int)z->prefix == c->clear;
}

/* The code of the string prefix + byte, or 0 (then *empty is its free slot). */
static inline uint32_t lzw_find(const Lzw *z, unsigned byte, uint32_t *empty) {
    uint32_t string = z->prefix << 8 | byte, key = string << 12;
    uint32_t slot = (string * 2654435761u) >> (32 - HASH_BITS);
    uint32_t entry;
    while ((entry = z->table[slot]) != 0 && (entry & ~0xFFFu) != key) slot = (slot + 1) & (HASH_SIZE - 1);
    *empty = slot;
    return entry & 0xFFFu;
}

/* One pixel through the string table: the longer string when the table has it, or (lossy) the longer string of
 * the nearest candidate index it has; else the prefix's code goes out and the pixel starts the next string. */
static inline void lzw_push(Lzw *z, unsigned byte) {
    uint32_t slot, code = lzw_find(z, byte, &slot);
    if (!code && z->crop->near && (int)byte != z->crop->clear) {
        const uint8_t *candidates = z->crop->near + byte * NEAR_CANDIDATES;
        uint32_t unused;
        for (int k = 0; k < NEAR_CANDIDATES && candidates[k] != 255 && !code; k++)
            code = lzw_find(z, candidates[k], &unused);
    }
    if (code) {
        z->prefix = code;
        z->run = 0; /* a run growing by a transparent index goes through lzw_run */
        return;
    }
    uint32_t key = (z->prefix << 8 | byte) << 12;
    put_code(z, z->prefix, z->width);
    z->table[slot] = key | z->next++;
    lzw_added(z);
    z->prefix = byte;
    z->run = (int)byte == z->crop->clear;
}

/* `more` transparent pixels after a prefix that is `run` of them. */
static inline void lzw_run(Lzw *z, unsigned more) {
    while (more > 0) {
        unsigned k = z->run;
        if (k + more <= z->longest) { /* all in the dictionary */
            z->run = k + more;
            z->prefix = z->run_code[z->run];
            return;
        }
        more -= z->longest - k + 1; /* the longest run in the dictionary, and the pixel it cannot take */
        put_code(z, z->run_code[z->longest], z->width);
        z->run_code[++z->longest] = (uint16_t)z->next++;
        lzw_added(z);
        z->prefix = (unsigned)z->crop->clear;
        z->run = 1;
    }
}

/* The stream's last string, then `code` (the clear code before another stream, or the end code). */
static void lzw_finish(Lzw *z, unsigned code) {
    put_code(z, z->prefix, z->width);
    /* The decoder adds an entry for that last code too, and may widen before reading the next. */
    if (++z->next > (1u << z->width) && z->width < 12) z->width++;
    put_code(z, code, z->width);
}

/* The crop's LZW data (clear code first, end code last) into `out`; its length. */
static size_t lzw_encode(Lzw *z, const Crop *c, uint8_t *out) {
    const uint8_t *lookup = c->lookup;
    lzw_start(z, c, out);
    for (int r = 0; r < c->h; r++) {
        const uint32_t *row = row_of(c, r);
        int col = r == 0;
        while (col < c->w) {
            uint32_t pixel = row[col];
            if (z->run && !(pixel & OPAQUE_BIT)) { /* the rest of a transparent run, to the end of the row */
                int end = col + 1;
                while (end < c->w && !(row[end] & OPAQUE_BIT)) end++;
                lzw_run(z, (unsigned)(end - col));
                col = end;
            } else {
                lzw_push(z, lookup[key_of(pixel)]);
                col++;
            }
        }
    }
    lzw_finish(z, END_CODE);
    flush_bits(z);
    return z->length;
}

/* The box of the pixels with alpha >= 128, or none (x1 < x0). Each row is or-ed together first (a loop the
 * compiler vectorises); only rows with such a pixel are searched, and only outside the box found so far. */
static void opaque_box(const uint8_t *pixels, int width, int height, int *x0, int *y0, int *x1, int *y1) {
    *x0 = width, *x1 = -1, *y0 = height, *y1 = -1;
    for (int row = 0; row < height; row++) {
        const uint32_t *p = (const uint32_t *)(pixels + (size_t)row * width * 4);
        uint32_t any = 0;
        int col = 0;
#ifdef __SSE2__
        __m128i lanes = _mm_setzero_si128();
        for (; col + 4 <= width; col += 4) lanes = _mm_or_si128(lanes, _mm_loadu_si128((const __m128i *)(p + col)));
        any = _mm_movemask_ps(_mm_castsi128_ps(lanes)) ? OPAQUE_BIT : 0; /* each lane's top bit: alpha >= 128 */
#endif
        for (; col < width; col++) any |= p[col];
        if (!(any & OPAQUE_BIT)) continue;
        if (row < *y0) *y0 = row;
        *y1 = row;
        for (int col = 0; col < *x0; col++)
            if (p[col] & OPAQUE_BIT) {
                *x0 = col;
                break;
            }
        for (int col = width - 1; col > *x1; col--)
            if (p[col] & OPAQUE_BIT) {
                *x1 = col;
                break;
            }
    }
}

PyDoc_STRVAR(gif_frame_doc,
             "gif_frame(frame, width, height, lookup, near=None) -> (x, y, w, h, data)\n\n"
             "One RGBA frame (bytes-like, height x width x 4) as a GIF image: its opaque pixels' (alpha >= 128) "
             "bounding box, and the box's palette indices (lookup: 65536 bytes, indexed by opaque << 15 | r5 << 10 | "
             "g5 << 5 | b5) LZW-encoded as a GIF image's data: the minimum code size byte (8), 255-byte sub-blocks "
             "and the terminator. A frame with no opaque pixel is one transparent pixel at (0, 0). near (lossy; 2048 "
             "bytes): per index, up to 8 indices a pixel of that index may be written as, nearest first, 255 ending "
             "a row; where the string table has the string continued by one of them, it is taken.");

static PyObject *gif_frame(PyObject *self, PyObject *args) {
    PyObject *frame_obj, *lookup_obj, *near_obj = Py_None;
    Py_ssize_t width, height;
    if (!PyArg_ParseTuple(args, "OnnO|O", &frame_obj, &width, &height, &lookup_obj, &near_obj)) return NULL;
    if (width <= 0 || height <= 0 || width > 65535 || height > 65535) {
        PyErr_SetString(PyExc_ValueError, "gif_frame: a GIF frame is 1 to 65535 pixels a side");
        return NULL;
    }
    Py_buffer frame, lookup;
    if (get_buffer(frame_obj, &frame, 0, width * height * 4, "frame") < 0) return NULL;
    if (get_buffer(lookup_obj, &lookup, 0, 65536, "lookup") < 0) {
        PyBuffer_Release(&frame);
        return NULL;
    }
    Py_buffer near;
    int lossy = near_obj != Py_None;
    if (lossy && get_buffer(near_obj, &near, 0, 256 * NEAR_CANDIDATES, "near") < 0) {
        PyBuffer_Release(&frame);
        PyBuffer_Release(&lookup);
        return NULL;
    }
    Lzw *z = malloc(sizeof(Lzw));
    uint8_t *raw = NULL;
    PyObject *result = NULL;
    Crop crop = {frame.buf, lookup.buf, width * 4, 0, 0, 1, 1, -1, lossy ? near.buf : NULL};
    size_t length = 0;
    if (!z) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    int x0, y0, x1, y1;
    opaque_box(frame.buf, (int)width, (int)height, &x0, &y0, &x1, &y1);
    if (x1 >= 0) crop.x = x0, crop.y = y0, crop.w = x1 - x0 + 1, crop.h = y1 - y0 + 1;
    /* Codes are at most 12 bits a pixel (plus clear and end codes): 2 bytes a pixel. */
    size_t capacity = (size_t)crop.w * crop.h * 2 + 64;
    raw = malloc(capacity);
    /* Transparent pixels' runs are taken whole where the lookup gives all of them one index (GifPalette's 255). */
    const uint8_t *table = lookup.buf;
    crop.clear = memcmp(table, table + 1, 4095) == 0 ? table[0] : -1; /* the first 4096 keys alike */
    for (int key = 4096; key < 1 << 15 && crop.clear >= 0; key += 4096)
        if (memcmp(table + key, table, 4096) != 0) crop.clear = -1;
    if (raw) length = lzw_encode(z, &crop, raw);
    Py_END_ALLOW_THREADS
    if (!raw) {
        PyErr_NoMemory();
        goto done;
    }
    size_t blocks = (length + 254) / 255;
    PyObject *data = PyBytes_FromStringAndSize(NULL, (Py_ssize_t)(1 + length + blocks + 1));
    if (!data) goto done;
    uint8_t *out = (uint8_t *)PyBytes_AS_STRING(data);
    *out++ = 8;
    for (size_t at = 0; at < length; at += 255) {
        size_t size = length - at < 255 ? length - at : 255;
        *out++ = (uint8_t)size;
        memcpy(out, raw + at, size);
        out += size;
    }
    *out = 0;
    result = Py_BuildValue("iiiiN", crop.x, crop.y, crop.w, crop.h, data);
done:
    free(raw);
    free(z);
    PyBuffer_Release(&frame);
    PyBuffer_Release(&lookup);
    if (lossy) PyBuffer_Release(&near);
    return result;
}

