// The element types of weights bh07 runs, by their ggml type ids (what a GGUF tensor records), so
// the format layer and the kernels name them alike. The kernels for each are chosen in one table
// (core/gemm.h, weight_kernels).
#pragma once

#include <cstdint>

namespace bh07 {

enum class WeightType : uint32_t {
    kF32 = 0,
    kF16 = 1,
    kQ4_0 = 2,
    kQ8_0 = 8,
    kQ4_K = 12,
    kBF16 = 30,
};

}  // namespace bh07
