// AVX-512 forms of the attention inner loops (compiled with -mavx512f and friends, this file only;
// called only when the CPU has AVX-512 and head_dim is a multiple of 16). On CPUs with full-width
// zmm units this doubles the FMA rate of the AVX2 form; both keep eight or more independent FMA
// chains so latency never binds. Sums run in a fixed order: results never depend on threads.
#include <cmath>

#include "core/attention.h"

#if defined(BH07_HAVE_AVX512_TU)
#include "core/avx512_intrin.h"
#include "core/exp_avx512.h"

namespace bh07::attention_detail {

namespace {

// out[0 .. 16V) = sum_j p[j] v_j: even and odd keys in separate accumulators (2V chains), added
// at the end.
template <int V>
void weighted_block(float *out, const float *p, const float *v, size_t vs, const int32_t *keys,
                    int n) {
    __m512 a[V], b[V];
    for (int t = 0; t < V; ++t) a[t] = b[t] = _mm512_setzero_ps();
    int j = 0;
    for (; j + 2 <= n; j += 2) {
        const float *v0 = v + size_t(keys[j]) * vs, *v1 = v + size_t(keys[j + 1]) * vs;
        const __m512 p0 = _mm512_set1_ps(p[j]), p1 = _mm512_set1_ps(p[j + 1]);
        for (int t = 0; t < V; ++t) {
            a[t] = _mm512_fmadd_ps(p0, _mm512_loadu_ps(v0 + 16 * t), a[t]);
            b[t] = _mm512_fmadd_ps(p1, _mm512_loadu_ps(v1 + 16 * t), b[t]);
        }
    }
    if (j < n) {
        const float *v0 = v + size_t(keys[j]) * vs;
        const __m512 p0 = _mm512_set1_ps(p[j]);
        for (int t = 0; t < V; ++t) a[t] = _mm512_fmadd_ps(p0, _mm512_loadu_ps(v0 + 16 * t), a[t]);
    }
    for (int t = 0; t < V; ++t) _mm512_storeu_ps(out + 16 * t, _mm512_add_ps(a[t], b[t]));
}

// weighted_block for two queries over the same keys (p0, p1: their weights): each output the
// same two chains as weighted_block's, so the same bits; every V load feeds both queries.
template <int V>
void weighted_block_pair(float *out0, float *out1, const float *p0, const float *p1, const float *v,
                         size_t vs, const int32_t *keys, int n) {
    __m512 a0[V], b0[V], a1[V], b1[V];
    for (int t = 0; t < V; ++t) a0[t] = b0[t] = a1[t] = b1[t] = _mm512_setzero_ps();
    int j = 0;
    for (; j + 2 <= n; j += 2) {
        const float *v0 = v + size_t(keys[j]) * vs, *v1 = v + size_t(keys[j + 1]) * vs;
        const __m512 p00 = _mm512_set1_ps(p0[j]), p01 = _mm512_set1_ps(p0[j + 1]);
        const __m512 p10 = _mm512_set1_ps(p1[j]), p11 = _mm512_set1_ps(p1[j + 1]);
        for (int t = 0; t < V; ++t) {
            const __m512 x0 = _mm512_loadu_ps(v0 + 16 * t), x1 = _mm512_loadu_ps(v1 + 16 * t);
            a0[t] = _mm512_fmadd_ps(p00, x0, a0[t]);
            b0[t] = _mm512_fmadd_ps(p01, x1, b0[t]);
            a1[t] = _mm512_fmadd_ps(p10, x0, a1[t]);
            b1[t] = _mm512_fmadd_ps(p11, x1, b1[t]);
        }
    }
    if (j < n) {
        const float *v0 = v + size_t(keys[j]) * vs;
        const __m512 p00 = _mm512_set1_ps(p0[j]), p10 = _mm512_set1_ps(p1[j]);
        for (int t = 0; t < V; ++t) {
            const __m512 x0 = _mm512_loadu_ps(v0 + 16 * t);
            a0[t] = _mm512_fmadd_ps(p00, x0, a0[t]);
            a1[t] = _mm512_fmadd_ps(p10, x0, a1[t]);
        }
    }
    for (int t = 0; t < V; ++t) {
        _mm512_storeu_ps(out0 + 16 * t, _mm512_add_ps(a0[t], b0[t]));
        _mm512_storeu_ps(out1 + 16 * t, _mm512_add_ps(a1[t], b1[t]));
    }
}

}  // namespace

// Three passes (max, exp and sum, scale), 16 scores at a time and a masked tail; the sum in 16
// lanes, reduced in _mm512_reduce_add_ps's fixed order.
void softmax_avx512(float *s, int n) {
    const int full = n / 16 * 16;
    const __mmask16 tail = __mmask16((1u << (n - full)) - 1u);
    __m512 mx = _mm512_set1_ps(-INFINITY);
    for (int j = 0; j < full; j += 16) mx = _mm512_max_ps(mx, _mm512_loadu_ps(s + j));
    if (tail)
        mx = _mm512_max_ps(mx, _mm512_mask_loadu_ps(_mm512_set1_ps(-INFINITY), tail, s + full));
    const __m512 m = _mm512_set1_ps(_mm512_reduce_max_ps(mx));
    __m512 sum = _mm512_setzero_ps();
    for (int j = 0; j < full; j += 16) {
        const __m512 e = exp_nonpositive_avx512(_mm512_sub_ps(_mm512_loadu_ps(s + j), m));
        _mm512_storeu_ps(s + j, e);
        sum = _mm512_add_ps(sum, e);
    }
    if (tail) {
        const __m512 e =
            exp_nonpositive_avx512(_mm512_sub_ps(_mm512_maskz_loadu_ps(tail, s + full), m));
        _mm512_mask_storeu_ps(s + full, tail, e);
        sum = _mm512_mask_add_ps(sum, tail, sum, e);
    }
    const __m512 inv = _mm512_set1_ps(n > 0 ? 1.0f / _mm512_reduce_add_ps(sum) : 0.0f);
    for (int j = 0; j < full; j += 16)
        _mm512_storeu_ps(s + j, _mm512_mul_ps(_mm512_loadu_ps(s + j), inv));
    if (tail)
        _mm512_mask_storeu_ps(s + full, tail,
                              _mm512_mul_ps(_mm512_maskz_loadu_ps(tail, s + full), inv));
}

// Four keys at a time, two chains each (32 dims per step), then a final 16 if head_dim needs it.
void scores_avx512(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                   int n, int head_dim, float scale) {
    int j = 0;
    for (; j + 4 <= n; j += 4) {
        const float *kr[4];
        for (int t = 0; t < 4; ++t) kr[t] = k + size_t(keys[j + t]) * ks;
        __m512 a[4], b[4];
        for (int t = 0; t < 4; ++t) a[t] = b[t] = _mm512_setzero_ps();
        int i = 0;
        for (; i + 32 <= head_dim; i += 32) {
            const __m512 q0 = _mm512_loadu_ps(q + i), q1 = _mm512_loadu_ps(q + i + 16);
            for (int t = 0; t < 4; ++t) {
                a[t] = _mm512_fmadd_ps(q0, _mm512_loadu_ps(kr[t] + i), a[t]);
                b[t] = _mm512_fmadd_ps(q1, _mm512_loadu_ps(kr[t] + i + 16), b[t]);
            }
        }
        if (i < head_dim) {
            const __m512 q0 = _mm512_loadu_ps(q + i);
            for (int t = 0; t < 4; ++t)
                a[t] = _mm512_fmadd_ps(q0, _mm512_loadu_ps(kr[t] + i), a[t]);
        }
        for (int t = 0; t < 4; ++t)
            scores[j + t] = _mm512_reduce_add_ps(_mm512_add_ps(a[t], b[t])) * scale;
    }
    for (; j < n; ++j) {
        const float *kr = k + size_t(keys[j]) * ks;
        __m512 a = _mm512_setzero_ps();
        for (int i = 0; i < head_dim; i += 16)
            a = _mm512_fmadd_ps(_mm512_loadu_ps(q + i), _mm512_loadu_ps(kr + i), a);
        scores[j] = _mm512_reduce_add_ps(a) * scale;
    }
}

void weighted_sum_avx512(float *out, const float *p, const float *v, size_t vs, const int32_t *keys,
                         int n, int head_dim) {
    int d = 0;
    for (; d + 128 <= head_dim; d += 128) weighted_block<8>(out + d, p, v + d, vs, keys, n);
    if (d + 64 <= head_dim) {
        weighted_block<4>(out + d, p, v + d, vs, keys, n);
        d += 64;
    }
    if (d + 32 <= head_dim) {
        weighted_block<2>(out + d, p, v + d, vs, keys, n);
        d += 32;
    }
    if (d < head_dim) weighted_block<1>(out + d, p, v + d, vs, keys, n);
}

// scores_avx512 for two queries: the same keys in the same 4-key groups and tail, each score the
// same chains, so the same bits; every K load feeds both queries.
void scores_pair_avx512(float *s0, float *s1, const float *q0, const float *q1, const float *k,
                        size_t ks, const int32_t *keys, int n, int head_dim, float scale) {
    int j = 0;
    for (; j + 4 <= n; j += 4) {
        const float *kr[4];
        for (int t = 0; t < 4; ++t) kr[t] = k + size_t(keys[j + t]) * ks;
        __m512 a0[4], b0[4], a1[4], b1[4];
        for (int t = 0; t < 4; ++t) a0[t] = b0[t] = a1[t] = b1[t] = _mm512_setzero_ps();
        int i = 0;
        for (; i + 32 <= head_dim; i += 32) {
            const __m512 q00 = _mm512_loadu_ps(q0 + i), q01 = _mm512_loadu_ps(q0 + i + 16);
            const __m512 q10 = _mm512_loadu_ps(q1 + i), q11 = _mm512_loadu_ps(q1 + i + 16);
            for (int t = 0; t < 4; ++t) {
                const __m512 k0 = _mm512_loadu_ps(kr[t] + i), k1 = _mm512_loadu_ps(kr[t] + i + 16);
                a0[t] = _mm512_fmadd_ps(q00, k0, a0[t]);
                b0[t] = _mm512_fmadd_ps(q01, k1, b0[t]);
                a1[t] = _mm512_fmadd_ps(q10, k0, a1[t]);
                b1[t] = _mm512_fmadd_ps(q11, k1, b1[t]);
            }
        }
        if (i < head_dim) {
            const __m512 q00 = _mm512_loadu_ps(q0 + i), q10 = _mm512_loadu_ps(q1 + i);
            for (int t = 0; t < 4; ++t) {
                const __m512 k0 = _mm512_loadu_ps(kr[t] + i);
                a0[t] = _mm512_fmadd_ps(q00, k0, a0[t]);
                a1[t] = _mm512_fmadd_ps(q10, k0, a1[t]);
            }
        }
        for (int t = 0; t < 4; ++t) {
            s0[j + t] = _mm512_reduce_add_ps(_mm512_add_ps(a0[t], b0[t])) * scale;
            s1[j + t] = _mm512_reduce_add_ps(_mm512_add_ps(a1[t], b1[t])) * scale;
        }
    }
    for (; j < n; ++j) {
        const float *kr = k + size_t(keys[j]) * ks;
        __m512 a0 = _mm512_setzero_ps(), a1 = _mm512_setzero_ps();
        for (int i = 0; i < head_dim; i += 16) {
            const __m512 k0 = _mm512_loadu_ps(kr + i);
            a0 = _mm512_fmadd_ps(_mm512_loadu_ps(q0 + i), k0, a0);
            a1 = _mm512_fmadd_ps(_mm512_loadu_ps(q1 + i), k0, a1);
        }
        s0[j] = _mm512_reduce_add_ps(a0) * scale;
        s1[j] = _mm512_reduce_add_ps(a1) * scale;
    }
}

// 64 dims per pass (two queries' four chains of four vectors in 16 registers), then 32 and 16.
void weighted_sum_pair_avx512(float *out0, float *out1, const float *p0, const float *p1,
                              const float *v, size_t vs, const int32_t *keys, int n, int head_dim) {
    int d = 0;
    for (; d + 64 <= head_dim; d += 64)
        weighted_block_pair<4>(out0 + d, out1 + d, p0, p1, v + d, vs, keys, n);
    if (d + 32 <= head_dim) {
        weighted_block_pair<2>(out0 + d, out1 + d, p0, p1, v + d, vs, keys, n);
        d += 32;
    }
    if (d < head_dim) weighted_block_pair<1>(out0 + d, out1 + d, p0, p1, v + d, vs, keys, n);
}

}  // namespace bh07::attention_detail
#endif  // BH07_HAVE_AVX512_TU (kernels_absent.cpp stands in without it)
