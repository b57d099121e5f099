// Matrix products against weight matrices stored as PyTorch Linear weights.
//
// Shapes: x [M, K] row-major (one token per row), w [N, K] row-major (out_features x
// in_features), bias [N] or NULL, y [M, N]:   y = x w^T + bias.
// Work is split into fixed tiles of output columns, so the sum order of every output element is
// the same for any thread count. The kernel path (portable or AVX2+FMA) is picked once at run
// time from the CPU; BH07_KERNEL=generic forces the portable path.
#pragma once

#include <cstddef>

namespace bh07 {

class ThreadPool;

void matmul(float *y, const float *x, const float *w, const float *bias, int M, int N, int K,
            ThreadPool &pool);

// Name of the path in use ("generic" or "avx2").
const char *gemm_path_name();

namespace gemm_detail {
// Computes columns [n0, n1) of y for all M rows.
using TileFn = void (*)(float *y, const float *x, const float *w, const float *bias, int M, int N,
                        int K, int n0, int n1);
void tile_generic(float *y, const float *x, const float *w, const float *bias, int M, int N, int K,
                  int n0, int n1);
void tile_avx2(float *y, const float *x, const float *w, const float *bias, int M, int N, int K,
               int n0, int n1);
}  // namespace gemm_detail

}  // namespace bh07
