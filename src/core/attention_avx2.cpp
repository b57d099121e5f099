// AVX2 + FMA forms of the attention inner loops (compiled with -mavx2 -mfma, this file only;
// called only when the CPU has both and head_dim is a multiple of 8).
#include <cmath>

#include "core/attention.h"

#if defined(BH07_HAVE_AVX2_TU)
#include <immintrin.h>

#include "core/exp_avx2.h"

namespace bh07::attention_detail {

namespace {
inline float hsum(__m256 a) {
    __m128 lo = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
    lo = _mm_add_ps(lo, _mm_movehl_ps(lo, lo));
    lo = _mm_add_ss(lo, _mm_movehdup_ps(lo));
    return _mm_cvtss_f32(lo);
}
}  // namespace

// Four keys at a time, two chains each: eight independent FMA chains keep the FMA units busy
// (one key's two chains alone wait on FMA latency).
void scores_avx2(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                 int n, int head_dim, float scale) {
    int j = 0;
    for (; j + 4 <= n; j += 4) {
        const float *kr[4];
        for (int t = 0; t < 4; ++t) kr[t] = k + size_t(keys[j + t]) * ks;
        __m256 a[4], b[4];
        for (int t = 0; t < 4; ++t) a[t] = b[t] = _mm256_setzero_ps();
        int i = 0;
        for (; i + 16 <= head_dim; i += 16) {
            const __m256 q0 = _mm256_loadu_ps(q + i), q1 = _mm256_loadu_ps(q + i + 8);
            for (int t = 0; t < 4; ++t) {
                a[t] = _mm256_fmadd_ps(q0, _mm256_loadu_ps(kr[t] + i), a[t]);
                b[t] = _mm256_fmadd_ps(q1, _mm256_loadu_ps(kr[t] + i + 8), b[t]);
            }
        }
        if (i < head_dim) {
            const __m256 q0 = _mm256_loadu_ps(q + i);
            for (int t = 0; t < 4; ++t)
                a[t] = _mm256_fmadd_ps(q0, _mm256_loadu_ps(kr[t] + i), a[t]);
        }
        for (int t = 0; t < 4; ++t) scores[j + t] = hsum(_mm256_add_ps(a[t], b[t])) * scale;
    }
    for (; j < n; ++j) {
        const float *kr = k + size_t(keys[j]) * ks;
        __m256 a = _mm256_setzero_ps(), b = _mm256_setzero_ps();
        int i = 0;
        for (; i + 16 <= head_dim; i += 16) {
            a = _mm256_fmadd_ps(_mm256_loadu_ps(q + i), _mm256_loadu_ps(kr + i), a);
            b = _mm256_fmadd_ps(_mm256_loadu_ps(q + i + 8), _mm256_loadu_ps(kr + i + 8), b);
        }
        if (i < head_dim) a = _mm256_fmadd_ps(_mm256_loadu_ps(q + i), _mm256_loadu_ps(kr + i), a);
        scores[j] = hsum(_mm256_add_ps(a, b)) * scale;
    }
}

// scores_avx2 for two queries (two heads of one kv head): two keys at a time, each score the same
// two chains and tail as in scores_avx2, so the same bits; every K load feeds both queries (16
// accumulators would not fit AVX2's 16 registers with four keys).
void scores_pair_avx2(float *s0, float *s1, const float *q0, const float *q1, const float *k,
                      size_t ks, const int32_t *keys, int n, int head_dim, float scale) {
    int j = 0;
    for (; j + 2 <= n; j += 2) {
        const float *kr[2] = {k + size_t(keys[j]) * ks, k + size_t(keys[j + 1]) * ks};
        __m256 a0[2], b0[2], a1[2], b1[2];
        for (int t = 0; t < 2; ++t) a0[t] = b0[t] = a1[t] = b1[t] = _mm256_setzero_ps();
        int i = 0;
        for (; i + 16 <= head_dim; i += 16) {
            const __m256 q00 = _mm256_loadu_ps(q0 + i), q01 = _mm256_loadu_ps(q0 + i + 8);
            const __m256 q10 = _mm256_loadu_ps(q1 + i), q11 = _mm256_loadu_ps(q1 + i + 8);
            for (int t = 0; t < 2; ++t) {
                const __m256 k0 = _mm256_loadu_ps(kr[t] + i), k1 = _mm256_loadu_ps(kr[t] + i + 8);
                a0[t] = _mm256_fmadd_ps(q00, k0, a0[t]);
                b0[t] = _mm256_fmadd_ps(q01, k1, b0[t]);
                a1[t] = _mm256_fmadd_ps(q10, k0, a1[t]);
                b1[t] = _mm256_fmadd_ps(q11, k1, b1[t]);
            }
        }
        if (i < head_dim) {
            const __m256 q00 = _mm256_loadu_ps(q0 + i), q10 = _mm256_loadu_ps(q1 + i);
            for (int t = 0; t < 2; ++t) {
                const __m256 k0 = _mm256_loadu_ps(kr[t] + i);
                a0[t] = _mm256_fmadd_ps(q00, k0, a0[t]);
                a1[t] = _mm256_fmadd_ps(q10, k0, a1[t]);
            }
        }
        for (int t = 0; t < 2; ++t) {
            s0[j + t] = hsum(_mm256_add_ps(a0[t], b0[t])) * scale;
            s1[j + t] = hsum(_mm256_add_ps(a1[t], b1[t])) * scale;
        }
    }
    if (j < n) {
        scores_avx2(s0 + j, q0, k, ks, keys + j, n - j, head_dim, scale);
        scores_avx2(s1 + j, q1, k, ks, keys + j, n - j, head_dim, scale);
    }
}

void weighted_sum_avx2(float *out, const float *p, const float *v, size_t vs, const int32_t *keys,
                       int n, int head_dim) {
    // 64 output dims at a time stay in 8 registers while every key is added: eight independent
    // chains, enough to cover FMA latency.
    int d = 0;
    for (; d + 64 <= head_dim; d += 64) {
        __m256 a[8];
        for (int t = 0; t < 8; ++t) a[t] = _mm256_loadu_ps(out + d + 8 * t);
        for (int j = 0; j < n; ++j) {
            const float *vr = v + size_t(keys[j]) * vs + d;
            const __m256 pj = _mm256_set1_ps(p[j]);
            for (int t = 0; t < 8; ++t)
                a[t] = _mm256_fmadd_ps(pj, _mm256_loadu_ps(vr + 8 * t), a[t]);
        }
        for (int t = 0; t < 8; ++t) _mm256_storeu_ps(out + d + 8 * t, a[t]);
    }
    for (; d < head_dim; d += 8) {
        __m256 a = _mm256_loadu_ps(out + d);
        for (int j = 0; j < n; ++j)
            a = _mm256_fmadd_ps(_mm256_set1_ps(p[j]), _mm256_loadu_ps(v + size_t(keys[j]) * vs + d),
                                a);
        _mm256_storeu_ps(out + d, a);
    }
}

// weighted_sum_avx2 for two queries over the same keys: 32 dims of both at a time (8 chains in 8
// registers), each output the same chain over the keys in order as in weighted_sum_avx2, so the
// same bits; every V load feeds both queries.
void weighted_sum_pair_avx2(float *out0, float *out1, const float *p0, const float *p1,
                            const float *v, size_t vs, const int32_t *keys, int n, int head_dim) {
    int d = 0;
    for (; d + 32 <= head_dim; d += 32) {
        __m256 a0[4], a1[4];
        for (int t = 0; t < 4; ++t) {
            a0[t] = _mm256_loadu_ps(out0 + d + 8 * t);
            a1[t] = _mm256_loadu_ps(out1 + d + 8 * t);
        }
        for (int j = 0; j < n; ++j) {
            const float *vr = v + size_t(keys[j]) * vs + d;
            const __m256 pa = _mm256_set1_ps(p0[j]), pb = _mm256_set1_ps(p1[j]);
            for (int t = 0; t < 4; ++t) {
                const __m256 x = _mm256_loadu_ps(vr + 8 * t);
                a0[t] = _mm256_fmadd_ps(pa, x, a0[t]);
                a1[t] = _mm256_fmadd_ps(pb, x, a1[t]);
            }
        }
        for (int t = 0; t < 4; ++t) {
            _mm256_storeu_ps(out0 + d + 8 * t, a0[t]);
            _mm256_storeu_ps(out1 + d + 8 * t, a1[t]);
        }
    }
    for (; d < head_dim; d += 8) {
        __m256 a0 = _mm256_loadu_ps(out0 + d), a1 = _mm256_loadu_ps(out1 + d);
        for (int j = 0; j < n; ++j) {
            const __m256 x = _mm256_loadu_ps(v + size_t(keys[j]) * vs + d);
            a0 = _mm256_fmadd_ps(_mm256_set1_ps(p0[j]), x, a0);
            a1 = _mm256_fmadd_ps(_mm256_set1_ps(p1[j]), x, a1);
        }
        _mm256_storeu_ps(out0 + d, a0);
        _mm256_storeu_ps(out1 + d, a1);
    }
}

namespace {

inline float hmax(__m256 a) {
    __m128 lo = _mm_max_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
    lo = _mm_max_ps(lo, _mm_movehl_ps(lo, lo));
    lo = _mm_max_ss(lo, _mm_movehdup_ps(lo));
    return _mm_cvtss_f32(lo);
}

}  // namespace

// As softmax_avx512: three passes, 8 scores at a time and a masked tail, the sum in 8 lanes.
void softmax_avx2(float *s, int n) {
    const int full = n / 8 * 8;
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256i tail = _mm256_cmpgt_epi32(_mm256_set1_epi32(n - full), lane);
    const __m256 tailf = _mm256_castsi256_ps(tail);
    __m256 mx = _mm256_set1_ps(-INFINITY);
    for (int j = 0; j < full; j += 8) mx = _mm256_max_ps(mx, _mm256_loadu_ps(s + j));
    if (full < n)
        mx = _mm256_max_ps(mx, _mm256_blendv_ps(_mm256_set1_ps(-INFINITY),
                                                _mm256_maskload_ps(s + full, tail), tailf));
    const __m256 m = _mm256_set1_ps(hmax(mx));
    __m256 sum = _mm256_setzero_ps();
    for (int j = 0; j < full; j += 8) {
        const __m256 e = exp_nonpositive_avx2(_mm256_sub_ps(_mm256_loadu_ps(s + j), m));
        _mm256_storeu_ps(s + j, e);
        sum = _mm256_add_ps(sum, e);
    }
    if (full < n) {
        const __m256 e = exp_nonpositive_avx2(_mm256_sub_ps(_mm256_maskload_ps(s + full, tail), m));
        _mm256_maskstore_ps(s + full, tail, e);
        sum = _mm256_add_ps(sum, _mm256_and_ps(e, tailf));
    }
    const __m256 inv = _mm256_set1_ps(n > 0 ? 1.0f / hsum(sum) : 0.0f);
    for (int j = 0; j < full; j += 8)
        _mm256_storeu_ps(s + j, _mm256_mul_ps(_mm256_loadu_ps(s + j), inv));
    if (full < n)
        _mm256_maskstore_ps(s + full, tail, _mm256_mul_ps(_mm256_maskload_ps(s + full, tail), inv));
}

}  // namespace bh07::attention_detail
#else
#include <cstdlib>
namespace bh07::attention_detail {
void scores_pair_avx2(float *, float *, const float *, const float *, const float *, size_t,
                      const int32_t *, int, int, float) {
    std::abort();
}
void weighted_sum_pair_avx2(float *, float *, const float *, const float *, const float *, size_t,
                            const int32_t *, int, int) {
    std::abort();
}
void softmax_avx2(float *, int) {
    std::abort();
}
// Never called: row_kernels() picks these only on the AVX2 path.
void scores_avx2(float *, const float *, const float *, size_t, const int32_t *, int, int, float) {
    std::abort();
}
void weighted_sum_avx2(float *, const float *, const float *, size_t, const int32_t *, int, int) {
    std::abort();
}
}  // namespace bh07::attention_detail
#endif
