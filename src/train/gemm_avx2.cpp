// The trainer's GEMM for AVX2+FMA CPUs (compiled with -mavx2 -mfma; called only on them).
#include "train/gemm.h"

// Eigen's templates, instantiated here for AVX2, must not be merged by the linker with the same
// templates instantiated for the baseline elsewhere (a baseline caller could then run AVX2 code):
// renaming the namespace gives this file's instantiations names of their own.
#define Eigen bh07_eigen_avx2
#define GEMM_NAME gemm_avx2
#include "train/gemm_impl.inc"
