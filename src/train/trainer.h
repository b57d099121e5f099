// The trainer's step over a batch of samples with images: the context frames through the
// trainable ViT and connector, the future frames through the frozen future encoder (its own copy
// of that architecture), the packed dual-branch step (train/policy_step.h), the vision backward,
// then global-norm clipping and AdamW on every trainable tensor (train/optimizer.h).
//
// Tensor names (the checkpoint's, plus the posterior's):
//   vit_model.*, connector.mlp1.*, language_model.model.*, proprio_encoder_robot.*,
//   action_encoder.*, action_decoder.*, latent_queries     as the runtime's model/weights.cpp
//   posterior.future_encoder.{vit_model,connector}.*      the frozen future encoder
//   posterior.resampler.{queries, blocks.N.*, ln_out.*}   train/resampler.h
#pragma once

#include <string>
#include <vector>

#include "train/optimizer.h"
#include "train/param_store.h"
#include "train/policy_step.h"
#include "train/vision.h"

namespace bh07 {
class ThreadPool;
namespace train {

// Name prefixes of the posterior branch's tensors (training only; never in a runtime model).
extern const char *const kPosteriorPrefix;      // "posterior."
extern const char *const kFutureEncoderPrefix;  // "posterior.future_encoder." (always frozen)
extern const char *const kResamplerPrefix;      // "posterior.resampler."
bool has_prefix(const std::string &name, const char *prefix);

struct TrainDims {
    PolicyDims policy;
    VisionDims vision;
};

struct ImageSample {
    std::vector<std::vector<float>> images;         // context frames, each [3, S, S] preprocessed
    std::vector<std::vector<float>> future_images;  // future frames for the posterior
    TrainSample s;  // text, state, a, eps, mask, t (frames and future are filled by the step)
};

// Adds every tensor of the architecture to the store (zeros; the caller loads values); the
// policy's alone (no vision) for callers that encode frames themselves.
void declare_params(ParamStore &store, const TrainDims &d);
void declare_policy_params(ParamStore &store, const PolicyDims &d);
// Points p (values) and g (gradients of trainable tensors, else nullptr) into the store.
void bind_policy(ParamStore &store, const PolicyDims &d, PolicyParams *p, PolicyGrads *g);
// The same for a vision encoder and connector whose names start with prefix ("" or
// "posterior.future_encoder.").
void bind_vision_params(ParamStore &store, const std::string &prefix, const VisionDims &v, int Hu,
                        VisionParams *p, VisionGrads *g);

class Trainer {
  public:
    // The store must hold every tensor (declare_params) and not change its list afterwards.
    Trainer(ParamStore &store, const TrainDims &d, const LossConfig &loss, const OptimConfig &opt);
    // Forward, backward and one optimiser step; returns the loss terms (before the update).
    LossTerms step(std::vector<ImageSample> &batch, ThreadPool &pool);
    // The two halves: gradients of the batch (every gradient overwritten), then clipping and the
    // AdamW update (returns the gradient norm before clipping).
    LossTerms compute(std::vector<ImageSample> &batch, ThreadPool &pool);
    double apply();
    double last_grad_norm() const { return last_grad_norm_; }
    double last_lr() const { return last_lr_; }
    const TrainDims &dims() const { return d_; }
    void set_loss(const LossConfig &c) { loss_ = c; }
    // Binds the tensors again (after trainable flags change: frozen ones get no gradient).
    void rebind();
    ParamStore &store() { return store_; }
    uint64_t steps_done() const { return steps_; }
    void set_steps_done(uint64_t k) { steps_ = k; }  // a resumed state's count

  private:
    ParamStore &store_;
    TrainDims d_;
    LossConfig loss_;
    OptimConfig opt_;
    PolicyParams pp_;
    PolicyGrads pg_;
    VisionParams vp_, fp_;
    VisionGrads vg_, fg_;
    uint64_t steps_ = 0;
    double last_grad_norm_ = 0, last_lr_ = 0;
};

}  // namespace train
}  // namespace bh07
