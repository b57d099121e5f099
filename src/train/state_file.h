// The training state in our GGUF container: every tensor's value and AdamW moments, its
// trainable flag, and the number of optimiser steps done, so a resumed run continues bitwise as
// if it had never stopped. Tensor names inside the file are short ("t.<i>.value", ".m", ".v":
// checkpoint names reach past ggml's 64 bytes); bh07train.tensor_names maps i to the full name.
#pragma once

#include <cstdint>
#include <string>

#include "base/status.h"
#include "train/param_store.h"

namespace bh07::train {

Status save_state(const std::string &path, ParamStore &store, uint64_t steps_done);
// Every tensor of the store must be in the file with its shape (FORMAT otherwise); the file's
// values, moments and flags replace the store's.
Status load_state(const std::string &path, ParamStore &store, uint64_t *steps_done);

}  // namespace bh07::train
