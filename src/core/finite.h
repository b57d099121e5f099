// The control loop's output check: are all of n floats finite? Branch-free over the exponent
// bits (a max reduction the compiler vectorises), since it runs over every hidden state of every
// forward; its cost is reported by bh07_e2e_bench.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace bh07 {

inline bool all_finite(const float *x, size_t n) {
    uint32_t worst = 0;  // largest |x| as bits: inf and NaN sort above every finite float
    for (size_t i = 0; i < n; ++i) {
        uint32_t b;
        std::memcpy(&b, x + i, sizeof(b));
        b &= 0x7fffffffu;
        worst = b > worst ? b : worst;
    }
    return worst < 0x7f800000u;
}

// The first of n floats that is NaN or Inf, or n (for inputs in a caller's own units, which
// have no magnitude bound).
inline size_t first_non_finite(const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i) {
        uint32_t b;
        std::memcpy(&b, x + i, sizeof(b));
        if ((b & 0x7fffffffu) >= 0x7f800000u) return i;
    }
    return n;
}

}  // namespace bh07
