// Counter-based normal noise: element j of a stream depends only on (seed, j), so noise is the
// same for any thread count and can be regenerated for any element without replaying a state.
//   h1 = mix64(seed + 0x9E3779B97F4A7C15 * (pair + 1)), h2 = mix64(h1 ^ 0xD1B54A32D192ED03)
//   u1 = ((h1 >> 11) + 0.5) / 2^53, u2 = (h2 >> 11) / 2^53, pair = j / 2
//   z = sqrt(-2 ln u1) * (j even ? cos(2 pi u2) : sin(2 pi u2))     (Box-Muller, in double)
// mix64 is the SplitMix64 finaliser.
#pragma once

#include <cstddef>
#include <cstdint>

namespace bh07 {

// SplitMix64's finaliser: a bijective 64-bit mix (also seeds the random-model generator).
inline uint64_t mix64(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

// Elements first .. first+n-1 of the stream of `seed`.
void normal_noise(uint64_t seed, float *out, size_t n, uint64_t first = 0);

}  // namespace bh07
