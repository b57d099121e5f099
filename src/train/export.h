// A runtime model from the trainer's tensors: the GGUF bh07_model_load takes, f32, with hp's
// hyper-parameters; every tensor the runtime runs (model/weights.cpp's list) taken by its
// checkpoint name from the store, the posterior's (future encoder, resampler) left out.
#pragma once

#include <string>

#include "base/status.h"
#include "model/hparams.h"
#include "train/norm_stats.h"
#include "train/param_store.h"

namespace bh07::train {

// norm: the training data's statistics, written into the model's metadata (nullptr: none).
Status export_model(const std::string &path, const HParams &hp, ParamStore &store,
                    const NormStats *norm = nullptr);

}  // namespace bh07::train
