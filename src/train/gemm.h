// The trainer's one matrix product, C (+)= alpha op(A) op(B), through Eigen, compiled twice:
// for the portable baseline and for AVX2+FMA (train/gemm_avx2.cpp), chosen once per process by
// the runtime's kernel path (core/cpu.h: BH07_KERNEL narrows it too). Row-major, leading
// dimensions in elements; op(X) = X or X^T.
#pragma once

namespace bh07::train {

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

void gemm(const Gemm &g);
void gemm_generic(const Gemm &g);
void gemm_avx2(const Gemm &g);  // only when the CPU has AVX2 and FMA

}  // namespace bh07::train
