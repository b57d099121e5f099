// The trainer's one matrix product, C (+)= alpha op(A) op(B), through Eigen's blocked kernel,
// compiled three times: for the portable baseline, for AVX2+FMA (train/gemm_avx2.cpp) and for
// AVX-512 (train/gemm_avx512.cpp), chosen once per process by the runtime's kernel path
// (core/cpu.h: BH07_KERNEL narrows it too). Row-major, leading dimensions in elements;
// op(X) = X or X^T.
//
// Memory: Eigen packs blocks of A and B into the calling thread's GEMM scratch, a fixed
// kGemmScratchFloats buffer made by reserve_gemm_scratch(). The trainer reserves it on every
// pool thread and on the calling thread before a step, so products allocate nothing.
#pragma once

#include <cstddef>

namespace bh07 {
class ThreadPool;
namespace train {

struct Gemm {
    float *C;
    int ldc;
    const float *A;
    int lda;
    bool ta;
    const float *B;
    int ldb;
    bool tb;
    int M, N, K;  // C is M x N, op(A) M x K, op(B) K x N
    float alpha;
    bool accumulate;
};

// Caps on Eigen's cache blocking (its heuristic, clamped): depth, and the two packed widths.
constexpr long kGemmMaxKc = 512, kGemmMaxMc = 1024, kGemmMaxNc = 1024;
constexpr size_t kGemmScratchFloats = size_t(kGemmMaxKc) * (kGemmMaxMc + kGemmMaxNc);

void gemm(const Gemm &g);
void gemm_generic(const Gemm &g);
void gemm_avx2(const Gemm &g);    // only when the CPU has AVX2 and FMA
void gemm_avx512(const Gemm &g);  // only when use_avx512()

// The calling thread's scratch: made on first use (kGemmScratchFloats floats, freed when the
// thread ends). reserve_gemm_scratch makes it for the calling thread and every thread of pool.
float *gemm_thread_scratch();
void reserve_gemm_scratch(ThreadPool &pool);
// Bytes of GEMM scratch a pool of n threads holds (for the memory report).
size_t gemm_scratch_bytes(int n_threads);

}  // namespace train
}  // namespace bh07
