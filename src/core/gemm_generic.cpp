// Portable GEMM tile: whatever vector width the baseline target gives (SSE2 on x86-64, NEON on
// AArch64).
#include <cstddef>

#include "core/gemm.h"

namespace bh07::gemm_detail {
namespace {
#include "core/gemm_tile.inc"
}
void tile_generic(float *y, const float *x, const float *w, const float *bias, int M, int N, int K,
                  int n0, int n1) {
    gemm_tile_impl(y, x, w, bias, M, N, K, n0, n1);
}
}  // namespace bh07::gemm_detail
