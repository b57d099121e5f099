// One-core throughput probes (ceiling_probe.cpp). Each runs `iters` rounds of 12 independent
// instructions and returns a value the caller must consume, so the loop is kept.
#pragma once

#include <cstdint>

namespace bh07_bench {
double fma256_loop(int64_t iters);    // 16 flops per instruction
double maddubs_loop(int64_t iters);   // 64 int8 ops (32 MACs) per maddubs + madd + add
double vnni256_loop(int64_t iters);   // 64 int8 ops per instruction; needs AVX-VNNI
double fma512_loop(int64_t iters);    // 32 flops; needs AVX-512F
double vnni512_loop(int64_t iters);   // 128 int8 ops; needs AVX-512 VNNI
double bf16_512_loop(int64_t iters);  // 64 flops; needs AVX-512 BF16
}  // namespace bh07_bench
