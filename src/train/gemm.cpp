#include "train/gemm.h"

#include "core/cpu.h"

#define GEMM_NAME gemm_generic
#include "train/gemm_impl.inc"

namespace bh07::train {

void gemm(const Gemm &g) {
#if defined(BH07_HAVE_AVX2_TU)
    static const bool avx2 = kernel_path() == KernelPath::kAvx2;
    if (avx2) return gemm_avx2(g);
#endif
    gemm_generic(g);
}

}  // namespace bh07::train
