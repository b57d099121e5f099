// One training step's forward and backward for a packed batch, both branches at once
// (tests/reference/train_ref.py is its PyTorch statement; the layout and loss are written there
// and in DESIGN.md): shared context [text; frames; state], prior tokens [Q; a_prior], posterior
// tokens [Z; a_post] with Z from the resampler over the future tokens, one mask and one MoT pass.
// Frames and future tokens come in as encoder outputs: the vision backward (train/vision.h)
// takes dframes; the future encoder is frozen.
#pragma once

#include <cstdint>
#include <vector>

#include "train/heads.h"
#include "train/mot_block.h"
#include "train/resampler.h"

namespace bh07 {
class ThreadPool;
namespace train {

struct PolicyParams {
    const float *embed;    // [vocab, Hu]
    const float *latents;  // [K, Hu] prior queries Q
    std::vector<ExpertParams> layers[2];
    const float *final_norm[2];
    LinearParams state1, state2, enc1, enc2, enc3, dec1, dec2;
    ResamplerParams resampler;
};
struct PolicyGrads {  // accumulated; nullptr members are frozen
    float *embed, *latents;
    std::vector<ExpertGrads> layers[2];
    float *final_norm[2];
    LinearGrads state1, state2, enc1, enc2, enc3, dec1, dec2;
    ResamplerGrads resampler;
};
struct PolicyDims {
    int Hu, Ha, Fu, Fa, H, Hk, D, L, K, T, A, Sd;
    int vocab = 0;  // token embedding rows
    float eps, theta;
    ResamplerDims resampler;  // K, Hu as above; Nf per sample below
};
struct LossConfig {
    float w_align = 1e-3f, w_norm = 1e-4f, w_rank = 1e-4f, tau = 1.0f;
    int align_layers = 1;
    const float *P = nullptr;  // [Hu, n] projection of R_rank
    int n = 0;
};
struct TrainSample {
    std::vector<int32_t> text;
    std::vector<float> frames;        // [n_obs, Hu]
    std::vector<float> future;        // [Nf, Hu]
    std::vector<float> state;         // [Sd]
    std::vector<float> a, eps, mask;  // [T, A]
    float t = 0.5f;
    // Training-time RTC (Being-H0.5's): the first `delay` rows are a known prefix at t = 1
    // (x_t = a there) and take no loss; the rest sit at t. 0: none.
    int delay = 0;
};
// The prior branch's outputs, as the runtime computes them at inference: its latents after the
// understanding stream's final RMSNorm, and its velocity at the batch's x_t and bucket.
struct PolicyOutputs {
    std::vector<float> latents;   // [B*K, Hu]
    std::vector<float> velocity;  // [B*T, A]
};
struct LossTerms {
    float fm_prior, fm_post, align, norm, rank, total;
};

// Returns the loss terms; gradients accumulate into g; dframes[s] (per sample, [n_obs, Hu]) are
// written when dframes is not nullptr.
LossTerms policy_step(const std::vector<TrainSample> &batch, const PolicyParams &p,
                      const PolicyGrads &g, const PolicyDims &d, const LossConfig &c,
                      std::vector<std::vector<float>> *dframes, ThreadPool &pool,
                      PolicyOutputs *outputs = nullptr);

}  // namespace train
}  // namespace bh07
