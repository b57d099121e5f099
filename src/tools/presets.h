// Built-in model shapes (tiny / wide / full, and each with the paper's V-JEPA 2.1 vision encoder:
// tiny_vjepa / wide_vjepa / full_vjepa) and the random initialiser used by --random.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "model/hparams.h"
#include "model/weights.h"

namespace bh07 {

// nullopt-like: returns false for an unknown preset name.
bool preset_hparams(const std::string &name, HParams *hp);

// Deterministic random values for tensor `index` of a model generated from `seed`:
// uniform with std 1/sqrt(fan_in) for weights, 0.02 for biases and embeddings scaled to 0.5,
// 1 +- 0.1 for norm weights, 0.3 +- 0.1 for layer scales.
void random_tensor(InitKind kind, const std::vector<uint64_t> &shape, uint64_t seed, uint64_t index,
                   float *out);

}  // namespace bh07
