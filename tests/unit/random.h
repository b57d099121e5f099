// Seeded standard-normal test data for the kernel tests (no model headers, so the kernel tests
// also build for other architectures).
#pragma once

#include <random>
#include <vector>

namespace bh07::test {

inline std::vector<float> randn(size_t n, unsigned seed) {
    std::mt19937 g(seed);
    std::normal_distribution<float> d;
    std::vector<float> v(n);
    for (auto &x : v) x = d(g);
    return v;
}

}  // namespace bh07::test
