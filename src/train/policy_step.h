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
    // K = 0: a plain VLA (no latent queries, so no posterior branch to pair with them): one
    // branch [a], the flow-matching loss alone, no resampler or future tokens.
    bool posterior() const { return K > 0; }
    int branches() const { return posterior() ? 2 : 1; }
};
struct LossConfig {
    float w_align = 1e-3f, w_norm = 1e-4f, w_rank = 1e-4f, tau = 1.0f;
    int align_layers = 1;
    const float *P = nullptr;  // [Hu, n] projection of R_rank
    int n = 0;
};
// One sample, as views of the caller's arrays (the step copies nothing it does not change).
struct TrainSample {
    const int32_t *text = nullptr;  // [n_text]
    int n_text = 0;
    const float *frames = nullptr;  // [n_obs, Hu] the context encoder's output
    int n_obs = 0;
    const float *future = nullptr;  // [n_future, Hu] the future encoder's output
    int n_future = 0;
    const float *state = nullptr;                               // [Sd]
    const float *a = nullptr, *eps = nullptr, *mask = nullptr;  // [T, A]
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

// The largest batch a PolicyWork is carved for: samples, and per sample text ids, context tokens
// (n_obs) and future tokens (n_future; 0 for a plain VLA, whose samples then carry none).
struct PolicyLimits {
    int batch, text, obs, future;
};

struct RankWork;
// Everything policy_step writes: the packed layout, the streams, every layer's tape, the heads',
// the losses' and the backward's buffers (carved by carve(), buffers.h).
struct PolicyWork {
    struct Slots {  // where one sample's segments sit (first slot of each), positions per sample
        int text, obs, state, q, ap, z, apost, n_text, n_obs;
    };
    Span<Slots> slots;
    Span<int32_t> pos, branch, und_slot, act_slot, row_of, block, qrows, zrows, buckets;
    Span<uint8_t> mask;  // attention_forward's block layout
    Buf xu, xa, xt, enc, Z, cs, sn;
    std::vector<Buf> und_out, act_out;  // each layer's output streams
    std::vector<MotTape> tapes;
    MotScratch mot;
    std::vector<TwoLayerTape> st_tape;
    std::vector<ActionEncoderTape> enc_tape;
    std::vector<ResamplerTape> rs_tape;
    ResamplerScratch rs;
    Buf ha, rstd_a, h_rows, v[2], dv[2], u, m;
    TwoLayerTape dec_tape[2];
    Buf gq, gz, gdq, gdz;     // latent rows of one layer, and their gradients
    std::vector<Buf> dlayer;  // gradient into the last align layers' outputs
    Buf dha, dh_rows, dcur_u, dcur_a, du, da, denc, dZ, dst, dxt;
    RankWork *rank = nullptr;  // made when carving for real, freed by the destructor
    PolicyWork() = default;
    PolicyWork(const PolicyWork &) = delete;
    PolicyWork &operator=(const PolicyWork &) = delete;
    ~PolicyWork();
    void carve(Arena &a, const PolicyDims &d, const LossConfig &c, const PolicyLimits &lim,
               int threads);
};

// Returns the loss terms; gradients accumulate into g; dframes[s] (per sample, [n_obs, Hu]) are
// written when dframes is not nullptr. The batch must fit the limits w was carved for
// (policy_fits). outputs (tests only) are the one thing that allocates.
LossTerms policy_step(const TrainSample *batch, int B, const PolicyParams &p, const PolicyGrads &g,
                      const PolicyDims &d, const LossConfig &c, float *const *dframes,
                      PolicyWork &w, ThreadPool &pool, PolicyOutputs *outputs = nullptr);
bool policy_fits(const TrainSample *batch, int B, const PolicyLimits &lim);

}  // namespace train
}  // namespace bh07
