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

// How a tensor no file gives starts, counter-based from the seed and the tensor's index (the same
// seed gives the same file), uniform:
//   kTest      random presets, every value away from the trivial one so tests see each tensor:
//              std 1/sqrt(fan_in) for weights, 0.02 for biases, 0.5 for embeddings, norms
//              1 +- 0.1, layer scales 0.3 +- 0.1;
//   kTraining  bh07-convert assemble, to be trained: weights in +-1/sqrt(fan_in) (PyTorch's
//              nn.Linear default), biases 0, norm weights and layer scales 1, embeddings (latent
//              queries) std 0.02.
enum class InitScheme { kTest, kTraining };
void init_tensor(InitScheme scheme, InitKind kind, const std::vector<uint64_t> &shape,
                 uint64_t seed, uint64_t index, float *out);

// init_tensor(kTest): deterministic random values for tensor `index` of a model from `seed`:
// uniform with std 1/sqrt(fan_in) for weights, 0.02 for biases and embeddings scaled to 0.5,
// 1 +- 0.1 for norm weights, 0.3 +- 0.1 for layer scales.
void random_tensor(InitKind kind, const std::vector<uint64_t> &shape, uint64_t seed, uint64_t index,
                   float *out);

}  // namespace bh07
