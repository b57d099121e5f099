// AVX2 + FMA forms of the attention inner loops (compiled with -mavx2 -mfma, this file only;
// called only when the CPU has both and head_dim is a multiple of 8).
#include "core/attention.h"

#if defined(BH07_HAVE_AVX2_TU)
#include <immintrin.h>

namespace bh07::attention_detail {

void scores_avx2(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                 int n, int head_dim, float scale) {
    for (int j = 0; j < n; ++j) {
        const float *kr = k + size_t(keys[j]) * ks;
        __m256 a = _mm256_setzero_ps(), b = _mm256_setzero_ps();
        int i = 0;
        for (; i + 16 <= head_dim; i += 16) {
            a = _mm256_fmadd_ps(_mm256_loadu_ps(q + i), _mm256_loadu_ps(kr + i), a);
            b = _mm256_fmadd_ps(_mm256_loadu_ps(q + i + 8), _mm256_loadu_ps(kr + i + 8), b);
        }
        if (i < head_dim) a = _mm256_fmadd_ps(_mm256_loadu_ps(q + i), _mm256_loadu_ps(kr + i), a);
        a = _mm256_add_ps(a, b);
        __m128 lo = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
        lo = _mm_add_ps(lo, _mm_movehl_ps(lo, lo));
        lo = _mm_add_ss(lo, _mm_movehdup_ps(lo));
        scores[j] = _mm_cvtss_f32(lo) * scale;
    }
}

void weighted_sum_avx2(float *out, const float *p, const float *v, size_t vs, const int32_t *keys,
                       int n, int head_dim) {
    // 32 output dims at a time stay in 4 registers while every key is added.
    int d = 0;
    for (; d + 32 <= head_dim; d += 32) {
        __m256 a0 = _mm256_setzero_ps(), a1 = a0, a2 = a0, a3 = a0;
        for (int j = 0; j < n; ++j) {
            const float *vr = v + size_t(keys[j]) * vs + d;
            const __m256 pj = _mm256_set1_ps(p[j]);
            a0 = _mm256_fmadd_ps(pj, _mm256_loadu_ps(vr), a0);
            a1 = _mm256_fmadd_ps(pj, _mm256_loadu_ps(vr + 8), a1);
            a2 = _mm256_fmadd_ps(pj, _mm256_loadu_ps(vr + 16), a2);
            a3 = _mm256_fmadd_ps(pj, _mm256_loadu_ps(vr + 24), a3);
        }
        _mm256_storeu_ps(out + d, a0);
        _mm256_storeu_ps(out + d + 8, a1);
        _mm256_storeu_ps(out + d + 16, a2);
        _mm256_storeu_ps(out + d + 24, a3);
    }
    for (; d < head_dim; d += 8) {
        __m256 a = _mm256_setzero_ps();
        for (int j = 0; j < n; ++j)
            a = _mm256_fmadd_ps(_mm256_set1_ps(p[j]), _mm256_loadu_ps(v + size_t(keys[j]) * vs + d),
                                a);
        _mm256_storeu_ps(out + d, a);
    }
}

}  // namespace bh07::attention_detail
#else
#include <cstdlib>
namespace bh07::attention_detail {
// Never called: row_kernels() picks these only on the AVX2 path.
void scores_avx2(float *, const float *, const float *, size_t, const int32_t *, int, int, float) {
    std::abort();
}
void weighted_sum_avx2(float *, const float *, const float *, size_t, const int32_t *, int, int) {
    std::abort();
}
}  // namespace bh07::attention_detail
#endif
