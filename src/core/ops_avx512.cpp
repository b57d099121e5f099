// AVX-512 forms of the element-wise kernels (compiled with -mavx512f and friends, this file only;
// called only when the CPU has AVX-512).
#include "core/ops.h"

#if defined(BH07_HAVE_AVX512_TU)
#include <cstdint>

#include "core/avx512_intrin.h"
#include "core/exp_avx512.h"

namespace bh07 {

namespace {
// silu(g) * u = g * sigmoid(g) * u with e = e^-|g| (so e^x is only ever taken of x <= 0, where it
// cannot overflow): sigmoid(g) is 1 / (1 + e) for g >= 0 and e / (1 + e) below. Lane-wise only,
// so every value's result is the same in a full vector and in the masked tail.
inline __m512 silu_mul16(__m512 g, __m512 u) {
    const __m512 minus_abs = _mm512_or_ps(g, _mm512_set1_ps(-0.0f));
    const __m512 e = exp_nonpositive_avx512(minus_abs);
    const __mmask16 negative = _mm512_cmp_ps_mask(g, _mm512_setzero_ps(), _CMP_LT_OQ);
    const __m512 num = _mm512_mask_blend_ps(negative, _mm512_set1_ps(1.0f), e);
    const __m512 sigmoid = _mm512_div_ps(num, _mm512_add_ps(_mm512_set1_ps(1.0f), e));
    return _mm512_mul_ps(_mm512_mul_ps(g, sigmoid), u);
}
}  // namespace

void ops_detail::silu_mul_avx512(float *gate, const float *up, size_t n) {
    size_t i = 0;
    for (; i + 16 <= n; i += 16)
        _mm512_storeu_ps(gate + i, silu_mul16(_mm512_loadu_ps(gate + i), _mm512_loadu_ps(up + i)));
    if (i == n) return;
    const __mmask16 tail = __mmask16((1u << (n - i)) - 1u);
    _mm512_mask_storeu_ps(
        gate + i, tail,
        silu_mul16(_mm512_maskz_loadu_ps(tail, gate + i), _mm512_maskz_loadu_ps(tail, up + i)));
}

}  // namespace bh07
#endif
