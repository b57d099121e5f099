// AVX2 + FMA GEMM tile: the same source as the portable tile, compiled with -mavx2 -mfma
// (CMake sets those flags on this file only); called only when the CPU reports both features.
#include <cstddef>

#include "core/gemm.h"

namespace bh07::gemm_detail {
#if defined(BH07_HAVE_AVX2_TU)
namespace {
#include "core/gemm_tile.inc"
}
void tile_avx2(float *y, const float *x, const float *w, const float *bias, int M, int N, int K,
               int n0, int n1) {
    gemm_tile_impl(y, x, w, bias, M, N, K, n0, n1);
}
#else
void tile_avx2(float *y, const float *x, const float *w, const float *bias, int M, int N, int K,
               int n0, int n1) {
    tile_generic(y, x, w, bias, M, N, K, n0, n1);
}
#endif
}  // namespace bh07::gemm_detail
