// The trainer's tensors as an official-layout checkpoint directory, and back: config.json (the
// official keys bh07-convert reads, plus bh07's: num_latent_queries, num_views, num_frames,
// sequence_template, image_resize, and "posterior" with the resampler's sizes) and one f32
// model.safetensors holding every tensor under its checkpoint name (the posterior's included),
// so a model can go to a PyTorch cluster and come back bit for bit.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "base/status.h"
#include "model/hparams.h"
#include "train/param_store.h"
#include "train/state_file.h"

namespace bh07::train {

Status write_checkpoint_dir(const std::string &dir, const HParams &hp, const StateInfo &sizes,
                            ParamStore &store);

struct CheckpointDir {
    HParams hp;
    StateInfo sizes;  // resampler sizes (0 where config.json has no "posterior")
    std::map<std::string, std::vector<float>> tensors;
};
Status read_checkpoint_dir(const std::string &dir, CheckpointDir *out);

}  // namespace bh07::train
