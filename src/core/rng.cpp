#include "core/rng.h"

#include <cmath>

namespace bh07 {

void normal_noise(uint64_t seed, float *out, size_t n, uint64_t first) {
    const double two_pi = 6.283185307179586476925286766559;
    for (size_t i = 0; i < n; ++i) {
        const uint64_t j = first + i;
        uint64_t pair = j / 2;
        uint64_t h1 = mix64(seed + 0x9E3779B97F4A7C15ull * (pair + 1));
        uint64_t h2 = mix64(h1 ^ 0xD1B54A32D192ED03ull);
        double u1 = (double(h1 >> 11) + 0.5) * 0x1.0p-53;
        double u2 = double(h2 >> 11) * 0x1.0p-53;
        double r = std::sqrt(-2.0 * std::log(u1));
        double a = two_pi * u2;
        out[i] = float(j % 2 == 0 ? r * std::cos(a) : r * std::sin(a));
    }
}

}  // namespace bh07
