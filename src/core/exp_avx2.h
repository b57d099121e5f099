// e^x on 8 floats for the AVX2 kernel files (include after <immintrin.h>, in a file compiled with
// -mavx2 -mfma): softmax's exponentials, and silu's.
#pragma once

#include "core/attention.h"  // the constants the vector kernels' e^x share

namespace bh07 {
namespace {

// e^x for x <= 0, as exp_nonpositive_avx512 (core/exp_avx512.h: the same reduction and polynomial,
// attention.h's kExpTaylor), with 2^n made in the exponent bits: x below -87.33 (where e^x is
// subnormal in float) gives 0. NaN passes through.
inline __m256 exp_nonpositive_avx2(__m256 x) {
    using namespace attention_detail;
    const __m256 tiny = _mm256_cmp_ps(x, _mm256_set1_ps(-87.33f), _CMP_LT_OQ);
    x = _mm256_max_ps(_mm256_set1_ps(-87.33f), x);
    const __m256 n = _mm256_round_ps(_mm256_mul_ps(x, _mm256_set1_ps(kLog2e)),
                                     _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    __m256 r = _mm256_fnmadd_ps(n, _mm256_set1_ps(kLn2Hi), x);
    r = _mm256_fnmadd_ps(n, _mm256_set1_ps(kLn2Lo), r);
    __m256 p = _mm256_set1_ps(kExpTaylor[0]);
    for (int i = 1; i < 8; ++i) p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kExpTaylor[i]));
    const __m256i bits =
        _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23);
    return _mm256_andnot_ps(tiny, _mm256_mul_ps(p, _mm256_castsi256_ps(bits)));
}

}  // namespace
}  // namespace bh07
