/* The software retina's image -> samples / cortical image on the CPU, one thread.
 *
 * Built by the install step as the optional extension retinakit.retina._fastretina (setup.py);
 * retinakit/retina/fast.py plans the work and calls it, and falls back to the torch sparse
 * products when the module is missing. No Python objects are touched between the argument
 * parsing and the return: the GIL is released while it runs.
 *
 * Every receptive field is a dense kh x kw rectangle of the image (a Gaussian square clipped
 * to the image), so a node is (v0, u0, kh, kw) in the lens box and kh * kw weights, row-major.
 * Nodes run in image raster order (neighbours read overlapping pixels while they are cached).
 * One image row of a kernel is kw * C contiguous values: the uint8 (or float32) pixels are
 * read straight from the frame (no crop, no float copy), converted in registers and
 * multiplied by the row's weights, each expanded to the C channels by a lane permutation
 * (C = 3: 16 weights cover 48 lanes, three AVX-512 registers whose lanes keep a fixed channel
 * phase; the channels are separated once per node). Up to four frames run together and share
 * the weight loads and permutations. A node's values go either to the samples (B, N, C) at
 * its node-order index, or (the fused path) to a small raster-order buffer (~3 MB for 50k
 * nodes and four frames, cache-resident) that the cortical matrix, CSR by cortical pixel,
 * reads right after: each cortical pixel sums its nodes in ascending raster order, as the
 * torch product over raster-ordered columns does, and is written once to (B, Hc * Wc, C).
 *
 * A portable scalar version runs where AVX-512 is missing (or when asked, for the tests).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define RK_X86 1
#endif

typedef struct {
    int64_t n;              /* nodes, raster order */
    const int32_t *v0, *u0, *kh, *kw;   /* kernel rectangle in lens-box pixels */
    const int64_t *woff;    /* offset of each kernel's weights */
    const float *weights;   /* kh * kw per node, row-major */
    const int32_t *node_id; /* where raster node i's values go: its node-table index
                               (samples), its slot in the values buffer (cortical) */
    int64_t pixels;         /* cortical pixels P (0: samples only) */
    const int64_t *cptr;    /* P + 1: CSR rows of the cortical matrix over raster nodes */
    const int32_t *cidx;    /* values slot of each entry (ascending in a row) */
    const float *cw;        /* its weight */
} Plan;

typedef struct {
    const void *origin;     /* pixel (0, 0) of the lens box in frame 0 */
    int64_t batch;          /* frames */
    int64_t channels;
    int64_t frame_stride;   /* elements between frames */
    int64_t row_stride;     /* elements between image rows */
    int is_float;           /* float32 pixels, else uint8 */
    float *out;             /* samples (B, N, C) or cortical (B, P, C) */
    int64_t out_frame;      /* elements per output frame */
} Job;

/* Where a frame's node values go: the samples (node order, stride C), or the raster-order
 * buffer the cortical product reads (stride vs: 4 for C = 3, one aligned 16-byte load). */
typedef struct {
    float *dst;
    const int32_t *index;   /* where raster node i's values go (Plan.node_id) */
    int64_t stride;
} Sink;

/* ------------------------------------------------------------------ sinks */

static inline float *slot(const Sink *k, int64_t i) {
    return k->dst + (int64_t)k->index[i] * k->stride;
}

/* The cortical image of one frame from its raster-order node values (stride vs). */
static void cortex_scalar(const Plan *p, int64_t c, int64_t vs, const float *vals, float *out) {
    float acc[64];
    for (int64_t q = 0; q < p->pixels; q++) {
        for (int64_t k = 0; k < c; k++) acc[k] = 0.0f;
        for (int64_t s = p->cptr[q]; s < p->cptr[q + 1]; s++) {
            const float *v = vals + (int64_t)p->cidx[s] * vs;
            const float w = p->cw[s];
            for (int64_t k = 0; k < c; k++) acc[k] += w * v[k];
        }
        for (int64_t k = 0; k < c; k++) out[q * c + k] = acc[k];
    }
}

/* ------------------------------------------------------------------ scalar */

#define SCALAR_FRAME(T)                                                                     \
    static void frame_scalar_##T(const Plan *p, const Job *j, const T *img, const Sink *o) { \
        const int64_t c = j->channels;                                                      \
        float v[64];                                                                        \
        for (int64_t i = 0; i < p->n; i++) {                                                \
            const int64_t kh = p->kh[i], kw = p->kw[i];                                     \
            const float *w = p->weights + p->woff[i];                                       \
            const T *row = img + (int64_t)p->v0[i] * j->row_stride + (int64_t)p->u0[i] * c; \
            for (int64_t k = 0; k < c; k++) v[k] = 0.0f;                                    \
            for (int64_t r = 0; r < kh; r++, row += j->row_stride, w += kw)                 \
                for (int64_t x = 0; x < kw; x++)                                            \
                    for (int64_t k = 0; k < c; k++) v[k] += w[x] * (float)row[x * c + k];   \
            float *dst = slot(o, i);                                                        \
            for (int64_t k = 0; k < c; k++) dst[k] = v[k];                                  \
        }                                                                                   \
    }
SCALAR_FRAME(uint8_t)
SCALAR_FRAME(float)

/* ------------------------------------------------------------------ AVX-512 */

#ifdef RK_X86
#define RK_AVX512 __attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,fma,bmi2")))

RK_AVX512 static inline __m512 load16_u8(__mmask16 m, const uint8_t *src) {
    return _mm512_cvtepi32_ps(_mm512_cvtepu8_epi32(_mm_maskz_loadu_epi8(m, src)));
}

RK_AVX512 static inline __m512 load16_f32(__mmask16 m, const float *src) {
    return _mm512_maskz_loadu_ps(m, src);
}

RK_AVX512 static inline __mmask16 lanes(int64_t n) {
    return n >= 16 ? (__mmask16)0xFFFF : n <= 0 ? (__mmask16)0 : (__mmask16)((1u << n) - 1u);
}

#define RK_INLINE inline __attribute__((always_inline))

/* 16 pixel values from uint8 (converted in registers) or float32 pixels. */
RK_AVX512 static RK_INLINE __m512 ld16(int fl, __mmask16 m, const void *base, int64_t off) {
    if (fl) return _mm512_maskz_loadu_ps(m, (const float *)base + off);
    return _mm512_cvtepi32_ps(
        _mm512_cvtepu8_epi32(_mm_maskz_loadu_epi8(m, (const uint8_t *)base + off)));
}

/* C = 3, G frames at once (they share the weight loads and permutations). Lane l of
 * register q (q = 0, 1, 2) of a 48-lane block holds channel (16q + l) % 3 of pixel
 * (16q + l) / 3 of the block; the weights are permuted to match. */

/* The rows of one field of NV pixel vectors (NV = ceil(3 kw / 16) <= 4: kw <= 21), with no
 * branch inside a row: vector k of a row adds into accumulator k % 3. */
RK_AVX512 static RK_INLINE void rows3_short(int fl, int G, int NV, const void *const *img,
                                            int64_t off, int64_t rs, const float *w,
                                            int64_t kh, int64_t kw, const __m512i *pm,
                                            __m512 a[4][3]) {
    const __mmask16 wm0 = lanes(kw), wm1 = lanes(kw - 16);
    const __mmask16 last = lanes(3 * kw - 16 * (NV - 1));
    for (int64_t r = 0; r < kh; r++, off += rs, w += kw) {
        const __m512 wv = _mm512_maskz_loadu_ps(wm0, w);
        __m512 q[4];
        q[0] = _mm512_permutexvar_ps(pm[0], wv);
        if (NV > 1) q[1] = _mm512_permutexvar_ps(pm[1], wv);
        if (NV > 2) q[2] = _mm512_permutexvar_ps(pm[2], wv);
        if (NV > 3) q[3] = _mm512_permutexvar_ps(pm[0], _mm512_maskz_loadu_ps(wm1, w + 16));
        for (int g = 0; g < G; g++)
            for (int k = 0; k < NV; k++)
                a[g][k % 3] = _mm512_fmadd_ps(
                    ld16(fl, k == NV - 1 ? last : (__mmask16)0xFFFF, img[g], off + 16 * k),
                    q[k], a[g][k % 3]);
    }
}

/* Any width: full blocks of 16 weights (48 lanes), then a masked tail. */
RK_AVX512 static RK_INLINE void rows3_any(int fl, int G, const void *const *img, int64_t off,
                                          int64_t rs, const float *w, int64_t kh, int64_t kw,
                                          const __m512i *pm, __m512 a[4][3]) {
    const int64_t full = kw >> 4, tail = kw & 15;
    const __mmask16 wt = lanes(tail);
    const __mmask16 t[3] = {lanes(3 * tail), lanes(3 * tail - 16), lanes(3 * tail - 32)};
    for (int64_t r = 0; r < kh; r++, off += rs, w += kw) {
        int64_t px = off;
        const float *wr = w;
        for (int64_t f = 0; f <= full; f++, px += 48, wr += 16) {
            const int partial = f == full;
            if (partial && !tail) break;
            const __m512 wv = partial ? _mm512_maskz_loadu_ps(wt, wr) : _mm512_loadu_ps(wr);
            for (int k = 0; k < 3; k++) {
                const __mmask16 m = partial ? t[k] : (__mmask16)0xFFFF;
                if (!m) break;
                const __m512 q = _mm512_permutexvar_ps(pm[k], wv);
                for (int g = 0; g < G; g++)
                    a[g][k] = _mm512_fmadd_ps(ld16(fl, m, img[g], px + 16 * k), q, a[g][k]);
            }
        }
    }
}

/* Frame g's values of raster node i go to dst[g] + index[i] * stride; pad: as four floats,
 * the fourth 0 (the cortical product's 16-byte loads; else three). */
RK_AVX512 static RK_INLINE void nodes3(const Plan *p, int fl, int G, const void *const *img,
                                       int64_t rs, float *const *dst, const int32_t *index,
                                       int64_t stride, int pad) {
    static const int32_t perm[3][16] = {{0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4, 5},
                                        {5, 5, 6, 6, 6, 7, 7, 7, 8, 8, 8, 9, 9, 9, 10, 10},
                                        {10, 11, 11, 11, 12, 12, 12, 13, 13, 13, 14, 14, 14, 15,
                                         15, 15}};
    const __m512i pm[3] = {_mm512_loadu_si512(perm[0]), _mm512_loadu_si512(perm[1]),
                           _mm512_loadu_si512(perm[2])};
    const __mmask16 m0 = 0x9249, m1 = 0x2492, m2 = 0x4924; /* lanes with l % 3 = 0, 1, 2 */
    for (int64_t i = 0; i < p->n; i++) {
        const int64_t kh = p->kh[i], kw = p->kw[i];
        const float *w = p->weights + p->woff[i];
        const int64_t off = (int64_t)p->v0[i] * rs + (int64_t)p->u0[i] * 3;
        __m512 a[4][3];
        for (int g = 0; g < G; g++) a[g][0] = a[g][1] = a[g][2] = _mm512_setzero_ps();
        switch ((3 * kw + 15) >> 4) {
        case 0: break;
        case 1: rows3_short(fl, G, 1, img, off, rs, w, kh, kw, pm, a); break;
        case 2: rows3_short(fl, G, 2, img, off, rs, w, kh, kw, pm, a); break;
        case 3: rows3_short(fl, G, 3, img, off, rs, w, kh, kw, pm, a); break;
        case 4: rows3_short(fl, G, 4, img, off, rs, w, kh, kw, pm, a); break;
        default: rows3_any(fl, G, img, off, rs, w, kh, kw, pm, a);
        }
        const int64_t at = (int64_t)index[i] * stride;
        for (int g = 0; g < G; g++) {
            /* channel k of lane l of register q: (16q + l) % 3 = (l + q) % 3 */
            const __m512 c0 =
                _mm512_mask_blend_ps(m1, _mm512_mask_blend_ps(m2, a[g][0], a[g][1]), a[g][2]);
            const __m512 c1 =
                _mm512_mask_blend_ps(m2, _mm512_mask_blend_ps(m0, a[g][0], a[g][1]), a[g][2]);
            const __m512 c2 =
                _mm512_mask_blend_ps(m0, _mm512_mask_blend_ps(m1, a[g][0], a[g][1]), a[g][2]);
            float *d = dst[g] + at;
            const float s0 = _mm512_reduce_add_ps(c0), s1 = _mm512_reduce_add_ps(c1),
                        s2 = _mm512_reduce_add_ps(c2);
            if (pad) {
                _mm_storeu_ps(d, _mm_setr_ps(s0, s1, s2, 0.0f));
            } else {
                d[0] = s0;
                d[1] = s1;
                d[2] = s2;
            }
        }
    }
}

/* The cortical images of G frames (C = 3) from their node values, interleaved at stride 4G
 * (frame g's channels at 4g .. 4g + 2). Four partial sums per pixel (entries s % 4) keep
 * four FMA chains in flight instead of one latency-bound chain. */
#define CORTEX3(NAME, VEC, ZERO, FMA, SET1, LOAD, ADD, VS)                                  \
    RK_AVX512 static RK_INLINE VEC NAME(const Plan *p, const float *vals, int64_t q) {      \
        const int64_t s0 = p->cptr[q], s1 = p->cptr[q + 1];                                 \
        VEC a0 = ZERO(), a1 = ZERO(), a2 = ZERO(), a3 = ZERO();                             \
        int64_t s = s0;                                                                     \
        for (; s + 4 <= s1; s += 4) {                                                       \
            a0 = FMA(SET1(p->cw[s]), LOAD(vals + VS * (int64_t)p->cidx[s]), a0);            \
            a1 = FMA(SET1(p->cw[s + 1]), LOAD(vals + VS * (int64_t)p->cidx[s + 1]), a1);    \
            a2 = FMA(SET1(p->cw[s + 2]), LOAD(vals + VS * (int64_t)p->cidx[s + 2]), a2);    \
            a3 = FMA(SET1(p->cw[s + 3]), LOAD(vals + VS * (int64_t)p->cidx[s + 3]), a3);    \
        }                                                                                   \
        if (s < s1) a0 = FMA(SET1(p->cw[s]), LOAD(vals + VS * (int64_t)p->cidx[s]), a0);    \
        if (s + 1 < s1)                                                                     \
            a1 = FMA(SET1(p->cw[s + 1]), LOAD(vals + VS * (int64_t)p->cidx[s + 1]), a1);    \
        if (s + 2 < s1)                                                                     \
            a2 = FMA(SET1(p->cw[s + 2]), LOAD(vals + VS * (int64_t)p->cidx[s + 2]), a2);    \
        return ADD(ADD(a0, a1), ADD(a2, a3));                                               \
    }
CORTEX3(pixel3_g4, __m512, _mm512_setzero_ps, _mm512_fmadd_ps, _mm512_set1_ps, _mm512_load_ps,
        _mm512_add_ps, 16)
CORTEX3(pixel3_g2, __m256, _mm256_setzero_ps, _mm256_fmadd_ps, _mm256_set1_ps, _mm256_load_ps,
        _mm256_add_ps, 8)
CORTEX3(pixel3_g1, __m128, _mm_setzero_ps, _mm_fmadd_ps, _mm_set1_ps, _mm_load_ps, _mm_add_ps,
        4)

RK_AVX512 static RK_INLINE void cortex3(const Plan *p, int G, const float *vals,
                                        float *const *out) {
    for (int64_t q = 0; q < p->pixels; q++) {
        if (G == 4) {
            const __m512 acc = pixel3_g4(p, vals, q);
            _mm_mask_storeu_ps(out[0] + 3 * q, 0x7, _mm512_extractf32x4_ps(acc, 0));
            _mm_mask_storeu_ps(out[1] + 3 * q, 0x7, _mm512_extractf32x4_ps(acc, 1));
            _mm_mask_storeu_ps(out[2] + 3 * q, 0x7, _mm512_extractf32x4_ps(acc, 2));
            _mm_mask_storeu_ps(out[3] + 3 * q, 0x7, _mm512_extractf32x4_ps(acc, 3));
        } else if (G == 2) {
            const __m256 acc = pixel3_g2(p, vals, q);
            _mm_mask_storeu_ps(out[0] + 3 * q, 0x7, _mm256_castps256_ps128(acc));
            _mm_mask_storeu_ps(out[1] + 3 * q, 0x7, _mm256_extractf32x4_ps(acc, 1));
        } else {
            _mm_mask_storeu_ps(out[0] + 3 * q, 0x7, pixel3_g1(p, vals, q));
        }
    }
}

/* G (1, 2, 4) frames of C = 3: samples (vals NULL) or cortical images. */
#define GROUP3(FL, G)                                                                         \
    RK_AVX512 static void group3_##FL##_##G(const Plan *p, const void *const *img, int64_t rs, \
                                            float *const *out, float *vals) {                 \
        if (vals == NULL) {                                                                   \
            nodes3(p, FL, G, img, rs, out, p->node_id, 3, 0);                                 \
            return;                                                                           \
        }                                                                                     \
        float *dst[4];                                                                        \
        for (int g = 0; g < G; g++) dst[g] = vals + 4 * g;                                    \
        nodes3(p, FL, G, img, rs, dst, p->node_id, 4 * G, 1);                                 \
        cortex3(p, G, vals, out);                                                             \
    }
GROUP3(0, 1)
GROUP3(0, 2)
GROUP3(0, 4)
GROUP3(1, 1)
GROUP3(1, 2)
GROUP3(1, 4)

typedef void (*group3_fn)(const Plan *, const void *const *, int64_t, float *const *, float *);
static const group3_fn group3[2][5] = {{NULL, group3_0_1, group3_0_2, NULL, group3_0_4},
                                       {NULL, group3_1_1, group3_1_2, NULL, group3_1_4}};

/* C = 1 (grey): 16 weights, 16 lanes. */
#define AVX512_FRAME1(T, LOAD)                                                                \
    RK_AVX512 static void frame1_avx512_##T(const Plan *p, const Job *j, const T *img,        \
                                            const Sink *o) {                                  \
        const int64_t rs = j->row_stride;                                                     \
        for (int64_t i = 0; i < p->n; i++) {                                                  \
            const int64_t kh = p->kh[i], kw = p->kw[i];                                       \
            const int64_t full = kw >> 4;                                                     \
            const __mmask16 wt = lanes(kw & 15);                                              \
            const float *w = p->weights + p->woff[i];                                         \
            const T *row = img + (int64_t)p->v0[i] * rs + (int64_t)p->u0[i];                  \
            __m512 a = _mm512_setzero_ps();                                                   \
            for (int64_t r = 0; r < kh; r++, row += rs, w += kw) {                            \
                int64_t f = 0;                                                                \
                for (; f < full; f++)                                                         \
                    a = _mm512_fmadd_ps(LOAD(0xFFFF, row + 16 * f),                           \
                                        _mm512_loadu_ps(w + 16 * f), a);                      \
                if (wt)                                                                       \
                    a = _mm512_fmadd_ps(LOAD(wt, row + 16 * f),                               \
                                        _mm512_maskz_loadu_ps(wt, w + 16 * f), a);            \
            }                                                                                 \
            *slot(o, i) = _mm512_reduce_add_ps(a);                                            \
        }                                                                                     \
    }

AVX512_FRAME1(uint8_t, load16_u8)
AVX512_FRAME1(float, load16_f32)

static int have_avx512(void) {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
           __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512dq") &&
           __builtin_cpu_supports("bmi2") && __builtin_cpu_supports("fma");
}
#else
static int have_avx512(void) { return 0; }
#endif

/* Node values for the cortical product: floats per node of a pass (C = 3 vector kernels: four
 * frames of four lanes, the fourth unused; else C). */
static int64_t values_stride(int64_t channels, int simd) {
    return simd && channels == 3 ? 16 : channels;
}

/* vals: n * values_stride floats, 64-byte aligned, any contents (every slot, padding lanes
 * included, is written before it is read); unused for samples. */
static void run(const Plan *p, const Job *j, int simd, float *vals) {
    const size_t esize = j->is_float ? sizeof(float) : sizeof(uint8_t);
    const int64_t c = j->channels;
    const int vector3 = simd && c == 3;
    const int64_t vs = values_stride(c, simd);
    if (p->pixels == 0) vals = NULL;
    for (int64_t b = 0; b < j->batch;) {
        const char *img = (const char *)j->origin + (size_t)(b * j->frame_stride) * esize;
        float *out = j->out + b * j->out_frame;
#ifdef RK_X86
        if (vector3) {
            const int64_t left = j->batch - b;
            const int G = left >= 4 ? 4 : left >= 2 ? 2 : 1;
            const void *imgs[4];
            float *outs[4];
            for (int g = 0; g < G; g++) {
                imgs[g] = img + (size_t)(g * j->frame_stride) * esize;
                outs[g] = out + g * j->out_frame;
            }
            group3[j->is_float][G](p, imgs, j->row_stride, outs, vals);
            b += G;
            continue;
        }
#endif
        const Sink sink = {vals ? vals : out, p->node_id, vals ? vs : c};
        int done = 0;
#ifdef RK_X86
        if (simd && c == 1) {
            if (j->is_float) frame1_avx512_float(p, j, (const float *)img, &sink);
            else frame1_avx512_uint8_t(p, j, (const uint8_t *)img, &sink);
            done = 1;
        }
#endif
        (void)simd;
        if (!done) {
            if (j->is_float) frame_scalar_float(p, j, (const float *)img, &sink);
            else frame_scalar_uint8_t(p, j, (const uint8_t *)img, &sink);
        }
        if (vals) cortex_scalar(p, c, vs, vals, out);
        b += 1;
    }
}

/* ------------------------------------------------------------------ Python */

#define PTR(x) ((void *)(uintptr_t)(x))

static PyObject *py_run(PyObject *self, PyObject *args) {
    (void)self;
    unsigned long long v0, u0, kh, kw, woff, weights, node_id, cptr, cidx, cw, origin, out, vals;
    long long n, pixels, batch, channels, frame_stride, row_stride, out_frame, vals_bytes;
    int is_float, simd;
    if (!PyArg_ParseTuple(args, "LKKKKKKKLKKKKLLLLiKLpKL", &n, &v0, &u0, &kh, &kw, &woff,
                          &weights, &node_id, &pixels, &cptr, &cidx, &cw, &origin, &batch,
                          &channels, &frame_stride, &row_stride, &is_float, &out, &out_frame,
                          &simd, &vals, &vals_bytes))
        return NULL;
    if (channels < 1 || channels > 64) {
        PyErr_SetString(PyExc_ValueError, "channels must be 1..64");
        return NULL;
    }
    Plan p = {n, PTR(v0), PTR(u0), PTR(kh), PTR(kw), PTR(woff), PTR(weights), PTR(node_id),
              pixels, PTR(cptr), PTR(cidx), PTR(cw)};
    Job j = {PTR(origin), batch, channels, frame_stride, row_stride, is_float, PTR(out),
             out_frame};
    simd = simd && have_avx512();
    if (pixels > 0 && (vals_bytes < (long long)(n * values_stride(channels, simd) * 4) ||
                       (vals & 63) != 0)) {
        PyErr_SetString(PyExc_ValueError, "values buffer too small or not 64-byte aligned");
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    run(&p, &j, simd, PTR(vals));
    Py_END_ALLOW_THREADS
    Py_RETURN_NONE;
}

static PyObject *py_isa(PyObject *self, PyObject *noargs) {
    (void)self;
    (void)noargs;
    return PyUnicode_FromString(have_avx512() ? "avx512" : "scalar");
}

static PyMethodDef methods[] = {
    {"run", py_run, METH_VARARGS,
     "run(n, v0, u0, kh, kw, woff, weights, node_id, pixels, cptr, cidx, cw, origin, batch, "
     "channels, frame_stride, row_stride, is_float, out, out_frame, simd, vals, vals_bytes): "
     "addresses as ints; see "
     "retinakit/retina/fast.py."},
    {"isa", py_isa, METH_NOARGS, "'avx512' where the vector kernels run here, else 'scalar'."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_fastretina",
                                    "The retina's CPU kernels (see _fastretina.c).", -1, methods};

PyMODINIT_FUNC PyInit__fastretina(void) { return PyModule_Create(&module); }
