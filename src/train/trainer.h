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
// A model without latent queries trains as a plain VLA: no latent_queries, no posterior.*
// tensors, no future frames (PolicyDims::posterior()).
#pragma once

#include <string>
#include <vector>

#include "core/arena.h"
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
    // The posterior's frozen future encoder: the context encoder's architecture at its own image
    // size (the paper's 256 px for V-JEPA, whose rotary positions take any grid; InternViT's
    // learned positions fix it to the context's).
    VisionDims future;
};

// One sample with its images (views of the caller's arrays).
struct ImageSample {
    // [n_images, 3, S, S] context frames, preprocessed: oldest first, then by view. Each view's
    // consecutive `tubelet` frames are one tubelet, encoded together.
    const float *images = nullptr;
    int n_images = 0;
    // [n_future, 3, Sf, Sf] future frames for the posterior (Sf: TrainDims::future's side), in
    // the same order (with tubelets of t > 1: n_future a multiple of views * t).
    const float *future_images = nullptr;
    int n_future = 0;
    TrainSample s;  // text, state, a, eps, mask, t (frames and future are filled by the step)
};

// The largest batch the trainer is planned for.
struct TrainLimits {
    int batch = 1, text = 0, images = 0, future = 1;  // samples; per sample: ids, images, future
                                                      // (future 0: a plain VLA's)
    int views = 1;                                    // cameras among the images
};

// What the trainer holds, in bytes (printed before step 1).
struct TrainMemory {
    size_t values = 0, grads = 0, moments = 0;  // the parameter arenas (param_store.h)
    size_t activations = 0;                     // the step arena: tapes, scratch, streams
    size_t gemm_scratch = 0;                    // the threads' GEMM packing (train/gemm.h)
    size_t total() const { return values + grads + moments + activations + gemm_scratch; }
};

// Adds every tensor of the architecture to the store and plans its arenas (zeros; the caller
// loads values); the policy's alone (no vision) for callers that encode frames themselves.
// false: out of memory.
bool declare_params(ParamStore &store, const TrainDims &d);
bool declare_policy_params(ParamStore &store, const PolicyDims &d);
// Points p (values) and g (gradients of trainable tensors, else nullptr) into the store.
void bind_policy(ParamStore &store, const PolicyDims &d, PolicyParams *p, PolicyGrads *g);
// The same for a vision encoder and connector whose names start with prefix ("" or
// "posterior.future_encoder.").
void bind_vision_params(ParamStore &store, const std::string &prefix, const VisionDims &v, int Hu,
                        VisionParams *p, VisionGrads *g);

class Trainer {
  public:
    // The store must hold every tensor (declare_params, planned) and not change its list
    // afterwards. The step arena is planned here for `limits` and pool's thread count; ok()
    // tells whether it could be allocated.
    Trainer(ParamStore &store, const TrainDims &d, const LossConfig &loss, const OptimConfig &opt,
            const TrainLimits &limits, ThreadPool &pool);
    bool ok() const { return ok_; }
    const TrainLimits &limits() const { return limits_; }
    TrainMemory memory() const;
    // Whether a batch fits the limits.
    bool fits(const ImageSample *batch, int n) const;
    // Forward, backward and one optimiser step; returns the loss terms (before the update).
    // Allocates nothing. The batch must fit().
    LossTerms step(ImageSample *batch, int n, ThreadPool &pool);
    // The two halves: gradients of the batch (overwritten, or with add, added to those held:
    // gradient accumulation) and their global norm (not finite: some gradient is NaN or Inf);
    // then the gradients scaled by `scale` (1 / the micro-batches accumulated: their mean),
    // clipping and the AdamW update (returns the norm before clipping, after scaling).
    LossTerms compute(ImageSample *batch, int n, ThreadPool &pool, bool add = false);
    double apply(ThreadPool &pool, float scale = 1.0f);
    double last_grad_norm() const { return last_grad_norm_; }
    double last_lr() const { return last_lr_; }
    const TrainDims &dims() const { return d_; }
    // The same align_layers and n as at construction (the plan depends on them); P may change.
    void set_loss(const LossConfig &c) { loss_ = c; }
    // Binds the tensors again (after trainable flags change: frozen ones get no gradient).
    void rebind();
    ParamStore &store() { return store_; }
    uint64_t steps_done() const { return steps_; }
    void set_steps_done(uint64_t k) { steps_ = k; }  // a resumed state's count

  private:
    void carve(Arena &a, int threads);

    ParamStore &store_;
    TrainDims d_;
    LossConfig loss_;
    OptimConfig opt_;
    TrainLimits limits_;
    bool ok_ = false;
    int threads_ = 1;
    Arena arena_;                        // the step's memory
    std::vector<VisionTape> vtapes_;     // [batch * images]
    VisionTape frozen_;                  // the future encoder's (forward only, reused)
    VisionScratch vscratch_, fscratch_;  // the context encoder's; the future encoder's
    Buf frames_, future_, dframes_;      // [batch][images * T * Hu], [batch][future * T * Hu]
    std::vector<TrainSample> samples_;
    std::vector<float *> dframe_ptrs_;
    PolicyWork work_;
    // The trainable tensors cut into fixed chunks (rebind): the norm's partial sums and the
    // update run one chunk per task, so neither depends on the thread count.
    struct Chunk {
        Param *p;
        size_t begin, end;
    };
    std::vector<Chunk> chunks_;
    std::vector<double> partial_;
    double gradient_norm(ThreadPool &pool);
    PolicyParams pp_;
    PolicyGrads pg_;
    VisionParams vp_, fp_;
    VisionGrads vg_, fg_;
    uint64_t steps_ = 0;
    double last_grad_norm_ = 0, last_lr_ = 0;
};

}  // namespace train
}  // namespace bh07
