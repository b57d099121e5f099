// A runtime model from the trainer's tensors: the GGUF bh07_model_load takes, f32, with hp's
// hyper-parameters; every tensor the runtime runs (model/weights.cpp's list) taken by its
// checkpoint name from the store, the posterior's (future encoder, resampler) left out.
#pragma once

#include <string>

#include "base/status.h"
#include "model/hparams.h"
#include "train/param_store.h"
#include "train/state_file.h"

namespace bh07::train {

// extra: the training data's statistics, the embodiments and the model's tokenizer, written into
// the model's metadata when present (nullptr: none of them).
Status export_model(const std::string &path, const HParams &hp, ParamStore &store,
                    const StateInfo *extra = nullptr);

}  // namespace bh07::train
