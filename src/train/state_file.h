// The training state in our GGUF container: every tensor's value and AdamW moments, its
// trainable flag, and the number of optimiser steps done, so a resumed run continues bitwise as
// if it had never stopped. Tensor names inside the file are short ("t.<i>.value", ".m", ".v":
// checkpoint names reach past ggml's 64 bytes); bh07train.tensor_names maps i to the full name.
#pragma once

#include <cstdint>
#include <string>

#include "base/status.h"
#include "model/embodiment.h"
#include "model/hparams.h"
#include "text/tokenizer.h"
#include "train/norm_stats.h"
#include "train/param_store.h"

namespace bh07::train {

// The model's hyper-parameters and the resampler's sizes go in too (when hp is given), so a
// state alone can make a trainer again.
struct StateInfo {
    uint64_t steps_done = 0;
    uint32_t resampler_blocks = 0, resampler_heads = 0, resampler_mlp = 0;
    NormStats norm;  // the training data's, when a caller set them
    // Embodiments for the exported model: the starting model's, and the training data's
    // (bh07_trainer_set_embodiment replaces by name).
    std::vector<Embodiment> embodiments;
    // The model's tokenizer (from the file it was created from), carried to states and exports.
    TokenizerData tokenizer;
    bool has_tokenizer = false;
};
Status save_state(const std::string &path, ParamStore &store, const StateInfo &info,
                  const HParams *hp = nullptr);
// Reads the hyper-parameters and sizes only (to declare the store before load_state).
Status read_state_info(const std::string &path, HParams *hp, StateInfo *info);
// Every tensor of the store must be in the file with its shape (FORMAT otherwise); the file's
// values, moments and flags replace the store's.
Status load_state(const std::string &path, ParamStore &store, StateInfo *info);

}  // namespace bh07::train
