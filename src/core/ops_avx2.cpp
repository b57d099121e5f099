// AVX2 + FMA forms of the element-wise kernels (compiled with -mavx2 -mfma, this file only; called
// only when the CPU has both).
#include "core/ops.h"

#if defined(BH07_HAVE_AVX2_TU)
#include <immintrin.h>

#include <cstdint>

#include "core/exp_avx2.h"

namespace bh07 {

namespace {
// silu(g) * u as silu_mul16 in ops_avx512.cpp: e = e^-|g|, sigmoid(g) = 1 / (1 + e) for g >= 0 and
// e / (1 + e) below; lane-wise only, so a value's result is the same in the masked tail.
inline __m256 silu_mul8(__m256 g, __m256 u) {
    const __m256 e = exp_nonpositive_avx2(_mm256_or_ps(g, _mm256_set1_ps(-0.0f)));
    const __m256 negative = _mm256_cmp_ps(g, _mm256_setzero_ps(), _CMP_LT_OQ);
    const __m256 num = _mm256_blendv_ps(_mm256_set1_ps(1.0f), e, negative);
    const __m256 sigmoid = _mm256_div_ps(num, _mm256_add_ps(_mm256_set1_ps(1.0f), e));
    return _mm256_mul_ps(_mm256_mul_ps(g, sigmoid), u);
}
}  // namespace

void ops_detail::silu_mul_avx2(float *gate, const float *up, size_t n) {
    size_t i = 0;
    for (; i + 8 <= n; i += 8)
        _mm256_storeu_ps(gate + i, silu_mul8(_mm256_loadu_ps(gate + i), _mm256_loadu_ps(up + i)));
    if (i == n) return;
    alignas(32) int32_t lanes[8];
    for (int j = 0; j < 8; ++j) lanes[j] = size_t(j) < n - i ? -1 : 0;
    const __m256i tail = _mm256_load_si256(reinterpret_cast<const __m256i *>(lanes));
    _mm256_maskstore_ps(
        gate + i, tail,
        silu_mul8(_mm256_maskload_ps(gate + i, tail), _mm256_maskload_ps(up + i, tail)));
}

}  // namespace bh07
#endif
