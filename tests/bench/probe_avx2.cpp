// Throughput probes for one core: independent chains of FMA and of int8 dot instructions, long
// enough that latency is hidden, so the rate is what the execution ports sustain. Compiled with
// -mavx2 -mfma; run only on CPUs with both.
#include <immintrin.h>

#include <cstdint>

namespace bh07_bench {

// Returns a value the caller must consume (so the loop is kept). 10 chains x 8 lanes x 2 flops.
float fma_loop(int64_t iters) {
    __m256 a[10];
    for (int i = 0; i < 10; ++i) a[i] = _mm256_set1_ps(1.0f + 1e-7f * float(i));
    const __m256 m = _mm256_set1_ps(0.999999f), c = _mm256_set1_ps(1e-7f);
    for (int64_t it = 0; it < iters; ++it)
        for (int i = 0; i < 10; ++i) a[i] = _mm256_fmadd_ps(a[i], m, c);
    __m256 s = a[0];
    for (int i = 1; i < 10; ++i) s = _mm256_add_ps(s, a[i]);
    float out[8];
    _mm256_storeu_ps(out, s);
    return out[0];
}

// 10 chains of maddubs + madd + add: 32 int8 multiply-adds each.
int32_t int8_loop(int64_t iters) {
    __m256i acc[10];
    const __m256i x = _mm256_set1_epi8(3), y = _mm256_set1_epi8(-2), ones = _mm256_set1_epi16(1);
    for (int i = 0; i < 10; ++i) acc[i] = _mm256_set1_epi32(i);
    for (int64_t it = 0; it < iters; ++it)
        for (int i = 0; i < 10; ++i)
            acc[i] = _mm256_add_epi32(acc[i], _mm256_madd_epi16(_mm256_maddubs_epi16(x, y), ones));
    __m256i s = acc[0];
    for (int i = 1; i < 10; ++i) s = _mm256_add_epi32(s, acc[i]);
    return _mm256_extract_epi32(s, 0);
}

}  // namespace bh07_bench
