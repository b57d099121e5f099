// The trainer's GEMM for AVX-512 CPUs (compiled with -mavx512f/dq/vl/bw; called only when
// use_avx512()). The namespace is renamed for the reason gemm_avx2.cpp gives.
#include "train/gemm.h"

#define Eigen bh07_eigen_avx512
#define GEMM_NAME gemm_avx512
#include "train/gemm_impl.inc"
