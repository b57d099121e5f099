// Portable GEMM panel kernel: whatever vector width the baseline target gives (SSE2 on x86-64, NEON
// on AArch64).
#include <cstddef>

#include "core/gemm.h"

namespace bh07::gemm_detail {
namespace {
#include "core/gemm_tile.inc"
}
void panel_generic(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                   int K, int p, int np) {
    for (int q = p; q < p + np; ++q) gemm_panel_impl(y, x, packed, bias, M, N, K, q);
}
}  // namespace bh07::gemm_detail
