// e^x on 16 floats for the AVX-512 kernel files (include after core/avx512_intrin.h, in a file
// compiled with -mavx512f): softmax's exponentials, and silu's.
#pragma once

#include "core/attention.h"  // the constants the vector kernels' e^x share

namespace bh07 {
namespace {

// e^x for x <= 0, as attention.h's kExpTaylor says (|r| <= ln2 / 2, so the series' truncation is
// below 5e-9 relative), times 2^n by scalef (exact, subnormals and underflow to 0 included).
// Below -120, e^x is 0 in float either way; the clamp keeps n finite. NaN passes through (max
// returns its second operand).
inline __m512 exp_nonpositive_avx512(__m512 x) {
    using namespace attention_detail;
    x = _mm512_max_ps(_mm512_set1_ps(-120.0f), x);
    const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(kLog2e)),
                                          _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(kLn2Hi), x);
    r = _mm512_fnmadd_ps(n, _mm512_set1_ps(kLn2Lo), r);
    __m512 p = _mm512_set1_ps(kExpTaylor[0]);
    for (int i = 1; i < 8; ++i) p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kExpTaylor[i]));
    return _mm512_scalef_ps(p, n);
}

}  // namespace
}  // namespace bh07
