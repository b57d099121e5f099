// Throughput probes for one core: 12 independent accumulator chains of one instruction each,
// long enough that latency is hidden, so the rate is what the execution ports sustain. Every
// chain feeds its accumulator back in, so nothing can be hoisted out of the loop. The file is
// compiled with -mavx2 -mfma; the AVX-512 probes carry their own target attribute and are called
// only on CPUs that have it (the caller checks).
#include "ceiling_probe.h"

#include <immintrin.h>

#include <cstdint>

namespace bh07_bench {

namespace {
constexpr int kChains = 12;
}

// vfmadd231ps ymm: 8 lanes x 2 flops.
double fma256_loop(int64_t iters) {
    __m256 a[kChains];
    for (int i = 0; i < kChains; ++i) a[i] = _mm256_set1_ps(1.0f + 1e-7f * float(i));
    const __m256 m = _mm256_set1_ps(0.999999f), c = _mm256_set1_ps(1e-7f);
    for (int64_t it = 0; it < iters; ++it)
        for (int i = 0; i < kChains; ++i) a[i] = _mm256_fmadd_ps(a[i], m, c);
    __m256 s = a[0];
    for (int i = 1; i < kChains; ++i) s = _mm256_add_ps(s, a[i]);
    return double(_mm256_cvtss_f32(s));
}

// The AVX2 int8 dot (what the maddubs tile uses): vpmaddubsw + vpmaddwd + vpaddd, 32 MACs. The
// unsigned operand is the accumulator itself, so each step depends on the last.
double maddubs_loop(int64_t iters) {
    __m256i acc[kChains];
    const __m256i y = _mm256_set1_epi8(1), ones = _mm256_set1_epi16(1);
    for (int i = 0; i < kChains; ++i) acc[i] = _mm256_set1_epi32(i);
    for (int64_t it = 0; it < iters; ++it)
        for (int i = 0; i < kChains; ++i)
            acc[i] =
                _mm256_add_epi32(acc[i], _mm256_madd_epi16(_mm256_maddubs_epi16(acc[i], y), ones));
    __m256i s = acc[0];
    for (int i = 1; i < kChains; ++i) s = _mm256_add_epi32(s, acc[i]);
    return double(_mm256_extract_epi32(s, 0));
}

// vpdpbusd ymm (AVX-VNNI): 32 MACs.
__attribute__((target("avxvnni"))) double vnni256_loop(int64_t iters) {
    __m256i acc[kChains];
    const __m256i x = _mm256_set1_epi8(3), y = _mm256_set1_epi8(-2);
    for (int i = 0; i < kChains; ++i) acc[i] = _mm256_set1_epi32(i);
    for (int64_t it = 0; it < iters; ++it)
        for (int i = 0; i < kChains; ++i) acc[i] = _mm256_dpbusd_avx_epi32(acc[i], x, y);
    __m256i s = acc[0];
    for (int i = 1; i < kChains; ++i) s = _mm256_add_epi32(s, acc[i]);
    return double(_mm256_extract_epi32(s, 0));
}

// vfmadd231ps zmm: 16 lanes x 2 flops.
__attribute__((target("avx512f"))) double fma512_loop(int64_t iters) {
    __m512 a[kChains];
    for (int i = 0; i < kChains; ++i) a[i] = _mm512_set1_ps(1.0f + 1e-7f * float(i));
    const __m512 m = _mm512_set1_ps(0.999999f), c = _mm512_set1_ps(1e-7f);
    for (int64_t it = 0; it < iters; ++it)
        for (int i = 0; i < kChains; ++i) a[i] = _mm512_fmadd_ps(a[i], m, c);
    __m512 s = a[0];
    for (int i = 1; i < kChains; ++i) s = _mm512_add_ps(s, a[i]);
    return double(_mm512_reduce_add_ps(s));
}

// vpdpbusd zmm (AVX-512 VNNI): 64 MACs.
__attribute__((target("avx512f,avx512vnni"))) double vnni512_loop(int64_t iters) {
    __m512i acc[kChains];
    const __m512i x = _mm512_set1_epi8(3), y = _mm512_set1_epi8(-2);
    for (int i = 0; i < kChains; ++i) acc[i] = _mm512_set1_epi32(i);
    for (int64_t it = 0; it < iters; ++it)
        for (int i = 0; i < kChains; ++i) acc[i] = _mm512_dpbusd_epi32(acc[i], x, y);
    __m512i s = acc[0];
    for (int i = 1; i < kChains; ++i) s = _mm512_add_epi32(s, acc[i]);
    return double(_mm512_reduce_add_epi32(s));
}

// vdpbf16ps zmm (AVX-512 BF16): 16 lanes x 2 bf16 pairs x 2 flops.
__attribute__((target("avx512f,avx512bf16"))) double bf16_512_loop(int64_t iters) {
    __m512 acc[kChains];
    const __m512bh x = _mm512_cvtne2ps_pbh(_mm512_set1_ps(0.5f), _mm512_set1_ps(0.25f));
    const __m512bh y = _mm512_cvtne2ps_pbh(_mm512_set1_ps(1e-3f), _mm512_set1_ps(-1e-3f));
    for (int i = 0; i < kChains; ++i) acc[i] = _mm512_set1_ps(float(i));
    for (int64_t it = 0; it < iters; ++it)
        for (int i = 0; i < kChains; ++i) acc[i] = _mm512_dpbf16_ps(acc[i], x, y);
    __m512 s = acc[0];
    for (int i = 1; i < kChains; ++i) s = _mm512_add_ps(s, acc[i]);
    return double(_mm512_reduce_add_ps(s));
}

}  // namespace bh07_bench
