// Shared by the libFuzzer harnesses: a copy of the input in an aligned buffer (libFuzzer's own
// data pointer may be anywhere), and the tiny model the image harness pushes frames into.
#pragma once

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

namespace bh07::fuzz {

// 64-byte aligned copy: what a caller of bh07_model_load_from_memory must provide.
struct AlignedCopy {
    std::vector<uint64_t> words;
    const uint8_t *data;
    size_t size;
    AlignedCopy(const uint8_t *d, size_t n) : words(n / 8 + 1), size(n) {
        if (n) std::memcpy(words.data(), d, n);
        data = reinterpret_cast<const uint8_t *>(words.data());
    }
};

}  // namespace bh07::fuzz
