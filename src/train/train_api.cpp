// The extern "C" layer of bh07_train.h over train::Trainer.
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <new>
#include <string>

#include "api/struct_io.h"
#include "base/half.h"
#include "bh07_train.h"
#include "core/arena.h"
#include "core/rng.h"
#include "core/thread_pool.h"
#include "format/gguf.h"
#include "model/image_preprocess.h"
#include "model/tensor_names.h"
#include "train/checkpoint_dir.h"
#include "train/export.h"
#include "train/losses.h"
#include "train/state_file.h"
#include "train/trainer.h"

using namespace bh07;
using api::read_struct;
using api::write_struct;

struct bh07_trainer {
    HParams hp;
    train::ParamStore store;
    std::unique_ptr<train::Trainer> trainer;
    std::unique_ptr<ThreadPool> pool;
    train::LossConfig loss;
    train::OptimConfig opt;
    train::StateInfo info;
    uint64_t seed = 0;
    uint32_t rtc_max_delay = 0, rtc_uniform = 0;
    uint32_t micro = 0;  // micro-batches whose gradients are held (compute: 1; accumulate: +1)
    // The batch's converted inputs, carved for max_batch samples (plan_inputs).
    struct Inputs {
        train::Buf images, future, state, actions, eps, mask, projection;
        train::Span<int32_t> text;
        train::Span<double> basis;  // the projection's Gram-Schmidt, in double
        std::vector<train::ImageSample> samples;
    } in;
    uint32_t max_batch = 0, max_text = 0, max_future = 0;
    VitParams future_vit;  // the future encoder's preprocessing: the model's at its own side
    Arena input_arena;
    Arena resize_arena;
    ResizeScratch resize, future_resize;
    char last_error[256] = {0};
};

namespace {

thread_local char t_last_error[256] = {0};

bh07_status fail(const Status &st, bh07_trainer *t = nullptr) {
    std::memcpy(t_last_error, st.message, sizeof(t_last_error));
    t_last_error[sizeof(t_last_error) - 1] = 0;
    if (t) std::memcpy(t->last_error, t_last_error, sizeof(t->last_error));
    return st.code;
}

template <class F>
bh07_status guarded(bh07_trainer *t, F &&f) {
    try {
        Status st = f();
        return st.ok() ? BH07_OK : fail(st, t);
    } catch (const std::bad_alloc &) {
        return fail(make_error(BH07_ERR_OUT_OF_MEMORY, "out of memory"), t);
    } catch (const std::exception &e) {
        return fail(make_error(BH07_ERR_INTERNAL, "internal error: %s", e.what()), t);
    }
}

Status null_arg(const char *what) {
    return make_error(BH07_ERR_INVALID_ARGUMENT, "%s is NULL", what);
}

bool finite_bounded(const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i)
        if (!(std::fabs(x[i]) <= BH07_MAX_INPUT_MAGNITUDE)) return false;
    return true;
}

// The resolved parameters: defaults for zeros, bounds checked.
Status resolve(const bh07_train_params *in, const HParams &hp, bh07_train_params *p) {
    bh07_train_params_init(p);
    if (in) BH07_TRY(read_struct(in, BH07_TRAIN_PARAMS_MIN_SIZE, "bh07_train_params", p));
    const uint32_t Hu = hp.llm.und_dim;
    if (p->tau == 0) p->tau = std::sqrt(float(Hu));
    if (p->align_layers == 0) p->align_layers = std::max(1u, (hp.llm.n_layers * 9 + 14) / 28);
    if (p->rank_dim == 0) p->rank_dim = std::min(16u, Hu);
    if (p->resampler_blocks == 0) p->resampler_blocks = 2;
    if (p->resampler_heads == 0) p->resampler_heads = hp.llm.n_heads;
    if (p->resampler_mlp == 0) p->resampler_mlp = 4 * Hu;
    auto bad = [](const char *what) {
        return make_error(BH07_ERR_INVALID_ARGUMENT, "bh07_train_params: %s", what);
    };
    if (p->n_threads < 0 || p->n_threads > BH07_MAX_THREADS) return bad("n_threads out of range");
    if (p->total_steps < 1 || p->total_steps > 0xffffffffull) return bad("total_steps 1 .. 2^32-1");
    for (float f : {p->lr, p->beta1, p->beta2, p->adam_eps, p->weight_decay, p->max_grad_norm,
                    p->min_lr, p->warmup_ratio, p->w_align, p->w_norm, p->w_rank, p->tau})
        if (!(f >= 0 && f <= 1e6f)) return bad("a rate, weight or bound is negative, NaN or huge");
    if (p->beta1 >= 1 || p->beta2 >= 1) return bad("betas must lie below 1");
    if (p->align_layers > hp.llm.n_layers) return bad("align_layers exceeds the model's layers");
    if (p->rank_dim > Hu) return bad("rank_dim exceeds the latent width");
    if (p->rtc_max_delay > hp.chunk_len || p->rtc_uniform > 1)
        return bad("rtc_max_delay exceeds the chunk length, or rtc_uniform is not 0 or 1");
    if (p->resampler_blocks > 64 || p->resampler_mlp > BH07_MAX_MLP || p->resampler_heads == 0 ||
        Hu % p->resampler_heads != 0)
        return bad("resampler sizes (blocks <= 64, heads dividing the width, mlp bounded)");
    if (p->rank_dim > uint32_t(train::kMaxRankDim)) return bad("rank_dim exceeds 64");
    if (p->max_batch == 0) p->max_batch = 4;
    if (p->max_text == 0) p->max_text = hp.max_text_tokens;
    const uint32_t tubelet = hp.vit.tubelet;
    if (p->max_future == 0) p->max_future = std::max(1u, hp.n_views) * tubelet;
    if (hp.n_latents == 0) p->max_future = 0, p->rank_dim = 0;  // a plain VLA: no posterior
    if (p->max_batch > 64 || p->max_text > BH07_MAX_TEXT_TOKENS || p->max_future > 64)
        return bad("max_batch 1 .. 64, max_text up to BH07_MAX_TEXT_TOKENS, max_future 1 .. 64");
    if (tubelet > 1 && p->max_future % (hp.n_views * tubelet) != 0)
        return bad("max_future must be whole tubelets of every view (n_views * tubelet frames)");
    const bool vjepa = hp.vit.layout == VitLayout::kVjepa21;
    uint32_t &side = p->future_image_size;
    if (side == 0) side = vjepa ? 256 : hp.vit.image_size;
    if (!vjepa && side != hp.vit.image_size)
        return bad(
            "future_image_size: an InternViT model's learned positions fix it to its "
            "image_size");
    const uint32_t patch = hp.vit.patch_size;
    if (side > BH07_MAX_IMAGE_SIZE || side % patch != 0 || (side / patch) % 2 != 0 ||
        side / patch < 2 || uint64_t(side / patch) * (side / patch) > BH07_MAX_FRAME_PATCHES)
        return bad(
            "future_image_size must be a multiple of the patch with an even patch grid "
            "of at least 2 and at most BH07_MAX_FRAME_PATCHES patches");
    return Status::Ok();
}

// What the trainer computes: the paper's layout (a model without latent queries: the same
// without them, a plain VLA), CLS and layer scale, pixel shuffle 2; anything else is refused by
// name.
Status check_trainable(const HParams &hp) {
    const std::vector<Segment> paper = {Segment::kText, Segment::kObs, Segment::kState,
                                        Segment::kLatents, Segment::kActions};
    const std::vector<Segment> plain = {Segment::kText, Segment::kObs, Segment::kState,
                                        Segment::kActions};
    if (hp.sequence != paper && !(hp.n_latents == 0 && hp.sequence == plain))
        return make_error(BH07_ERR_UNSUPPORTED,
                          "the trainer runs the paper's sequence (text, "
                          "obs, state, latents, actions); this model has another template");
    const bool internvit = hp.vit.layout == VitLayout::kInternVit;
    if ((internvit && (!hp.vit.use_cls || !hp.vit.layer_scale)) || hp.vit.shuffle != 2 ||
        hp.action_bidirectional)
        return make_error(BH07_ERR_UNSUPPORTED,
                          "the trainer needs pixel shuffle 2, causal actions and, for InternViT, "
                          "a CLS token and layer scale");
    return Status::Ok();
}

train::TrainDims dims_of(const HParams &hp, const bh07_train_params &p) {
    train::TrainDims d;
    train::PolicyDims &q = d.policy;
    const LlmParams &l = hp.llm;
    q.Hu = int(l.und_dim), q.Ha = int(l.act_dim), q.Fu = int(l.und_mlp), q.Fa = int(l.act_mlp);
    q.H = int(l.n_heads), q.Hk = int(l.n_kv_heads), q.D = int(l.head_dim), q.L = int(l.n_layers);
    q.K = int(hp.n_latents), q.T = int(hp.chunk_len), q.A = int(hp.action_dim);
    q.Sd = int(hp.state_dim), q.vocab = int(l.vocab_size), q.eps = l.rms_eps,
    q.theta = l.rope_theta;
    q.resampler.K = q.K, q.resampler.Hu = q.Hu, q.resampler.heads = int(p.resampler_heads);
    q.resampler.Fr = int(p.resampler_mlp), q.resampler.blocks = int(p.resampler_blocks);
    const VitParams &v = hp.vit;
    d.vision.S = int(v.image_size), d.vision.p = int(v.patch_size), d.vision.D = int(v.dim);
    d.vision.F = int(v.mlp_dim), d.vision.heads = int(v.n_heads), d.vision.layers = int(v.n_layers);
    d.vision.Hu = q.Hu, d.vision.ln_eps = v.ln_eps, d.vision.conn_eps = l.connector_ln_eps;
    d.vision.vjepa = v.layout == VitLayout::kVjepa21, d.vision.t = int(v.tubelet);
    d.vision.modality = v.modality_embedding;
    d.vision.rope_grid = int(v.rope_grid), d.vision.rope_theta = v.rope_theta;
    d.future = d.vision;
    d.future.S = int(p.future_image_size);
    return d;
}

// The input buffers of max_batch samples.
void plan_inputs(bh07_trainer *t, Arena &a) {
    const HParams &hp = t->hp;
    const size_t B = t->max_batch, img = size_t(3) * hp.vit.image_size * hp.vit.image_size;
    const size_t n = size_t(hp.chunk_len) * hp.action_dim, Hu = hp.llm.und_dim;
    bh07_trainer::Inputs &in = t->in;
    in.images = train::carve_f(a, B * hp.n_views * hp.n_frames * img);
    const size_t fimg = size_t(3) * t->future_vit.image_size * t->future_vit.image_size;
    in.future = train::carve_f(a, B * t->max_future * fimg);
    in.state = train::carve_f(a, B * hp.state_dim);
    in.actions = train::carve_f(a, B * n), in.eps = train::carve_f(a, B * n);
    in.mask = train::carve_f(a, B * n);
    in.text = train::carve<int32_t>(a, B * t->max_text);
    in.projection = train::carve_f(a, Hu * size_t(t->loss.n));
    in.basis = train::carve<double>(a, Hu * size_t(t->loss.n));
    in.samples.resize(B);
}

// Everything but the tensors: pool, losses, optimiser, the preprocessing scratch, the plans.
Status finish_setup(bh07_trainer *t, const bh07_train_params &p) {
    const int threads = p.n_threads ? p.n_threads : ThreadPool::usable_cores();
    t->pool.reset(new ThreadPool(std::min(threads, BH07_MAX_THREADS)));
    t->seed = p.seed;
    t->rtc_max_delay = p.rtc_max_delay, t->rtc_uniform = p.rtc_uniform;
    // The model then knows it was trained to be inpainted (its exports tell the chunker).
    t->hp.rtc_max_delay = std::max(t->hp.rtc_max_delay, p.rtc_max_delay);
    t->loss.w_align = p.w_align, t->loss.w_norm = p.w_norm, t->loss.w_rank = p.w_rank;
    t->loss.tau = p.tau, t->loss.align_layers = int(p.align_layers), t->loss.n = int(p.rank_dim);
    t->opt.lr = p.lr, t->opt.beta1 = p.beta1, t->opt.beta2 = p.beta2, t->opt.eps = p.adam_eps;
    t->opt.weight_decay = p.weight_decay, t->opt.max_grad_norm = p.max_grad_norm;
    t->opt.min_lr = p.min_lr, t->opt.warmup_ratio = p.warmup_ratio;
    t->opt.warmup_steps = p.warmup_steps, t->opt.total_steps = p.total_steps;
    t->info.resampler_blocks = p.resampler_blocks, t->info.resampler_heads = p.resampler_heads;
    t->info.resampler_mlp = p.resampler_mlp;
    t->max_batch = p.max_batch, t->max_text = p.max_text, t->max_future = p.max_future;
    t->future_vit = t->hp.vit;
    t->future_vit.image_size = p.future_image_size;
    if (!train::plan_arena(t->resize_arena, [&](Arena &a) {
            t->resize.plan(a, t->hp.vit), t->future_resize.plan(a, t->future_vit);
        }))
        return make_error(BH07_ERR_OUT_OF_MEMORY, "preprocessing scratch");
    if (!train::plan_arena(t->input_arena, [&](Arena &a) { plan_inputs(t, a); }))
        return make_error(BH07_ERR_OUT_OF_MEMORY, "the batch's input buffers");
    train::TrainLimits lim;
    lim.batch = int(p.max_batch), lim.text = int(p.max_text);
    lim.images = int(t->hp.n_views * t->hp.n_frames), lim.future = int(p.max_future);
    lim.views = int(t->hp.n_views);
    t->trainer.reset(
        new train::Trainer(t->store, dims_of(t->hp, p), t->loss, t->opt, lim, *t->pool));
    if (!t->trainer->ok())
        return make_error(BH07_ERR_OUT_OF_MEMORY,
                          "the step arena (%zu MiB for max_batch %u, max_text %u, max_future %u)",
                          t->trainer->memory().activations >> 20, p.max_batch, p.max_text,
                          p.max_future);
    t->trainer->set_steps_done(t->info.steps_done);
    return Status::Ok();
}

// A model tensor as f32 (f32, f16, bf16 files; quantised ones are refused).
Status read_f32(const gguf::File &f, const std::string &official, train::Param &p) {
    const std::string name = gguf_tensor_name(official);
    const gguf::TensorInfo *t = f.tensor(name);
    if (!t || t->n_elems != p.size())
        return make_error(BH07_ERR_FORMAT, "the model has no tensor %s of %zu values", name.c_str(),
                          p.size());
    if (t->type == gguf::GGML_F32) {
        std::memcpy(p.value.data(), t->data, p.size() * sizeof(float));
    } else if (t->type == gguf::GGML_F16 || t->type == gguf::GGML_BF16) {
        const uint16_t *h = reinterpret_cast<const uint16_t *>(t->data);
        for (size_t i = 0; i < p.size(); ++i)
            p.value[i] = t->type == gguf::GGML_F16 ? f16_to_f32(h[i]) : bf16_to_f32(h[i]);
    } else {
        return make_error(BH07_ERR_UNSUPPORTED,
                          "%s is quantised: train from an f32, f16 or bf16 "
                          "model",
                          name.c_str());
    }
    return Status::Ok();
}

// The resampler's start: its queries the model's latent queries (Z starts where Q is), its
// LayerNorms identity, its matrices N(0, 1/fan_in) from the seed, its biases zero.
void init_resampler(bh07_trainer *t) {
    train::ParamStore &s = t->store;
    uint64_t stream = 0;
    for (train::Param &p : s.all()) {
        if (!train::has_prefix(p.name, train::kResamplerPrefix)) continue;
        const bool norm_weight =
            p.name.find(".ln_") != std::string::npos && p.name.find(".weight") != std::string::npos;
        if (p.name == std::string(train::kResamplerPrefix) + "queries") {
            const train::Buf &q = s.find("latent_queries")->value;
            std::copy(q.begin(), q.end(), p.value.begin());
        } else if (p.shape.size() == 2) {
            normal_noise(mix64(t->seed ^ 0x5245534D504C5231ull), p.value.data(), p.size(), stream);
            stream += p.size();
            const float scale = 1.0f / std::sqrt(float(p.shape[1]));
            for (float &x : p.value) x *= scale;
        } else {
            std::fill(p.value.begin(), p.value.end(), norm_weight ? 1.0f : 0.0f);
        }
    }
}

Status convert_sample(bh07_trainer *t, const bh07_train_sample *in, uint32_t index,
                      train::ImageSample *out) {
    const HParams &hp = t->hp;
    bh07_train_sample x;
    std::memset(&x, 0, sizeof(x));
    BH07_TRY(read_struct(in, BH07_TRAIN_SAMPLE_MIN_SIZE, "bh07_train_sample", &x));
    auto bad = [index](const char *what) {
        return make_error(BH07_ERR_INVALID_ARGUMENT, "sample %u: %s", index, what);
    };
    if (x.n_text > t->max_text) return bad("more ids than the trainer's max_text");
    if (x.n_text && !x.text_ids) return bad("text_ids is NULL");
    for (uint32_t i = 0; i < x.n_text; ++i)
        if (x.text_ids[i] < 0 || uint32_t(x.text_ids[i]) >= hp.llm.vocab_size)
            return bad("a token id lies outside the vocabulary");
    if (x.n_images != hp.n_views * hp.n_frames) return bad("n_images must be n_views * n_frames");
    if (t->max_future == 0) {  // a plain VLA: the future frames have no branch to go to
        x.n_future = 0;
    } else {
        const uint32_t tub = hp.vit.tubelet;
        if (x.n_future < 1 || x.n_future > t->max_future ||
            (tub > 1 && x.n_future % (hp.n_views * tub) != 0))
            return bad(
                "n_future must lie in 1 .. the trainer's max_future, in whole tubelets "
                "of every view");
        if (!x.future_images) return bad("future_images is NULL");
    }
    if (!x.images || !x.state || !x.actions) return bad("images, state or actions is NULL");
    const size_t n = size_t(hp.chunk_len) * hp.action_dim;
    if (!finite_bounded(x.state, hp.state_dim) || !finite_bounded(x.actions, n))
        return bad("state or actions hold NaN/Inf or values over BH07_MAX_INPUT_MAGNITUDE");
    if (x.action_mask)
        for (size_t i = 0; i < n; ++i)
            if (x.action_mask[i] != 0.0f && x.action_mask[i] != 1.0f)
                return bad("action_mask holds values other than 0 and 1");
    const size_t side = hp.vit.image_size, img = 3 * side * side;
    const size_t fside = t->future_vit.image_size, fimg = 3 * fside * fside;
    auto image = [&](const bh07_image &im, const VitParams &vit, ResizeScratch &rs,
                     float *dst) -> Status {
        bh07_image m;
        std::memset(&m, 0, sizeof(m));
        BH07_TRY(read_struct(&im, BH07_IMAGE_MIN_SIZE, "bh07_image", &m));
        if (!m.rgb || m.width == 0 || m.height == 0 || m.width > BH07_MAX_IMAGE_SIDE ||
            m.height > BH07_MAX_IMAGE_SIDE)
            return bad("an image is NULL or of a size outside 1 .. BH07_MAX_IMAGE_SIDE");
        const uint64_t stride = m.stride_bytes ? m.stride_bytes : uint64_t(m.width) * 3;
        if (stride < uint64_t(m.width) * 3) return bad("an image's stride is below width * 3");
        preprocess_image(m.rgb, m.width, m.height, size_t(stride), vit, rs, dst);
        return Status::Ok();
    };
    // Into this sample's share of the input buffers.
    bh07_trainer::Inputs &buf = t->in;
    const size_t n_img = size_t(hp.n_views) * hp.n_frames;
    float *images = &buf.images[index * n_img * img],
          *future = &buf.future[index * t->max_future * fimg];
    for (uint32_t i = 0; i < x.n_images; ++i)
        BH07_TRY(image(x.images[i], hp.vit, t->resize, images + i * img));
    for (uint32_t i = 0; i < x.n_future; ++i)
        BH07_TRY(image(x.future_images[i], t->future_vit, t->future_resize, future + i * fimg));
    out->images = images, out->n_images = int(x.n_images);
    out->future_images = future, out->n_future = int(x.n_future);
    train::TrainSample &s = out->s;
    int32_t *text = &buf.text[size_t(index) * t->max_text];
    float *state = &buf.state[size_t(index) * hp.state_dim];
    float *actions = &buf.actions[index * n], *eps = &buf.eps[index * n],
          *mask = &buf.mask[index * n];
    std::copy(x.text_ids, x.text_ids + x.n_text, text);
    std::copy(x.state, x.state + hp.state_dim, state);
    std::copy(x.actions, x.actions + n, actions);
    if (x.action_mask)
        std::copy(x.action_mask, x.action_mask + n, mask);
    else
        std::fill(mask, mask + n, 1.0f);
    s = train::TrainSample();
    s.text = text, s.n_text = int(x.n_text), s.state = state, s.a = actions, s.mask = mask;
    s.eps = eps;
    // Noise and time of this sample at this step, from the seed's counter-based stream:
    // t = (0.999 - x) / 0.999 with x ~ Beta(1.5, 1) = u^(1/1.5) (Being-H0.5's sample_time).
    const uint64_t step_seed =
        mix64(t->seed + 0x9E3779B97F4A7C15ull * (t->trainer->steps_done() + 1));
    // A micro-batch of an accumulated step has streams of its own: sample `index` of the m-th
    // is stream m * 64 + index (64: the largest batch).
    const uint64_t stream = uint64_t(t->micro) * 64 + index;
    normal_noise(step_seed, eps, n, stream * n);
    const uint64_t h = mix64(step_seed ^ (0xC2B2AE3D27D4EB4Full + stream));
    const double u = (double(h >> 11) + 0.5) * 0x1.0p-53;
    s.t = float((0.999 - std::pow(u, 1.0 / 1.5)) / 0.999);
    if (t->rtc_max_delay) {  // the delay: inverse CDF of its weights at another uniform
        const uint32_t M = t->rtc_max_delay;
        const uint64_t h2 = mix64(step_seed ^ (0x165667B19E3779F9ull + stream));
        const double u2 = (double(h2 >> 11) + 0.5) * 0x1.0p-53;
        double total = 0, acc = 0;
        for (uint32_t d = 0; d < M; ++d)
            total += t->rtc_uniform ? 1.0 : std::exp(double(M - 1 - d));
        s.delay = int(M - 1);
        for (uint32_t d = 0; d < M; ++d) {
            acc += (t->rtc_uniform ? 1.0 : std::exp(double(M - 1 - d))) / total;
            if (u2 < acc) {
                s.delay = int(d);
                break;
            }
        }
    }
    return Status::Ok();
}

// R_rank's projection of this step: an orthonormal basis of a random rank_dim subspace, by
// Gram-Schmidt (twice, for orthogonality to rounding) over Gaussian columns, in double.
void draw_projection(bh07_trainer *t) {
    const int Hu = int(t->hp.llm.und_dim), n = t->loss.n;
    const uint64_t step_seed =
        mix64(t->seed + 0x9E3779B97F4A7C15ull * (t->trainer->steps_done() + 1));
    float *P = t->in.projection.data();
    double *Q = t->in.basis.data();  // [Hu, n], column j = basis vector j
    normal_noise(mix64(step_seed ^ 0x50524F4A45435431ull), P, size_t(Hu) * n);
    for (size_t i = 0; i < size_t(Hu) * n; ++i) Q[i] = P[i];
    for (int j = 0; j < n; ++j) {
        for (int pass = 0; pass < 2; ++pass)
            for (int k = 0; k < j; ++k) {
                double dot = 0;
                for (int i = 0; i < Hu; ++i) dot += Q[size_t(i) * n + k] * Q[size_t(i) * n + j];
                for (int i = 0; i < Hu; ++i) Q[size_t(i) * n + j] -= dot * Q[size_t(i) * n + k];
            }
        double nn = 0;
        for (int i = 0; i < Hu; ++i) nn += Q[size_t(i) * n + j] * Q[size_t(i) * n + j];
        const double inv = nn > 0 ? 1.0 / std::sqrt(nn) : 0.0;
        for (int i = 0; i < Hu; ++i) Q[size_t(i) * n + j] *= inv;
    }
    for (size_t i = 0; i < size_t(Hu) * n; ++i) P[i] = float(Q[i]);
    t->loss.P = P;
}

enum class Call { kCompute, kAccumulate, kStep };

// compute: gradients of the batch; accumulate: added to those held; step: compute, then apply.
bh07_status compute_or_step(bh07_trainer *t, const bh07_train_sample *batch, uint32_t n,
                            bh07_train_losses *out, Call call) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!batch) return null_arg("batch");
        if (!out) return null_arg("out_losses");
        if (n < 1 || n > t->max_batch)
            return make_error(BH07_ERR_INVALID_ARGUMENT,
                              "n is %u: the trainer is planned for 1 .. %u samples "
                              "(bh07_train_params.max_batch)",
                              n, t->max_batch);
        BH07_TRY(api::check_struct_size(out->struct_size, BH07_TRAIN_LOSSES_MIN_SIZE,
                                        "bh07_train_losses"));
        const bool add = call == Call::kAccumulate && t->micro > 0;
        if (add && t->micro >= 0xffffffffu / 64)
            return make_error(BH07_ERR_INVALID_ARGUMENT, "too many micro-batches in one step");
        if (!add) t->micro = 0;  // its sample streams: the step's first micro-batch's
        train::ImageSample *samples = t->in.samples.data();
        for (uint32_t i = 0; i < n; ++i) BH07_TRY(convert_sample(t, &batch[i], i, &samples[i]));
        if (!t->trainer->fits(samples, int(n)))  // convert_sample checked each bound already
            return make_error(BH07_ERR_INTERNAL, "the batch does not fit the trainer's plan");
        if (!add) draw_projection(t);  // the step's; its micro-batches share it
        t->trainer->set_loss(t->loss);
        const train::LossTerms lt = t->trainer->compute(samples, int(n), *t->pool, add);
        t->micro += 1;
        const bool finite = std::isfinite(t->trainer->last_grad_norm()) && std::isfinite(lt.total);
        if (!finite) t->micro = 0;  // what was held is lost: the next call starts afresh
        if (!std::isfinite(t->trainer->last_grad_norm()))  // some gradient is NaN or Inf: which
            for (train::Param &p : t->store.all())
                for (float g : p.grad)
                    if (!std::isfinite(g))
                        return make_error(BH07_ERR_NUMERIC,
                                          "the gradient of %s is not finite; nothing was updated",
                                          p.name.c_str());
        if (!std::isfinite(lt.total))
            return make_error(BH07_ERR_NUMERIC, "the loss is not finite; nothing was updated");
        bh07_train_losses l;
        std::memset(&l, 0, sizeof(l));
        l.total = lt.total, l.fm_prior = lt.fm_prior, l.fm_post = lt.fm_post;
        l.align = lt.align, l.norm = lt.norm, l.rank = lt.rank;
        l.lr = float(train::lr_at(t->opt, t->trainer->steps_done()));
        if (call == Call::kStep) {
            l.grad_norm = float(t->trainer->apply(*t->pool));
            t->micro = 0;
        }
        l.step = t->trainer->steps_done();
        return write_struct(l, BH07_TRAIN_LOSSES_MIN_SIZE, "bh07_train_losses", out);
    });
}

Status find_param(bh07_trainer *t, const char *name, size_t n, train::Param **out) {
    if (!name) return null_arg("name");
    train::Param *p = t->store.find(name);
    if (!p) return make_error(BH07_ERR_INVALID_ARGUMENT, "no tensor named '%.120s'", name);
    if (n != p->size())
        return make_error(BH07_ERR_INVALID_ARGUMENT, "%s has %zu values, n is %zu", name, p->size(),
                          n);
    *out = p;
    return Status::Ok();
}

// A tensor's values or gradient into the caller's n floats.
bh07_status copy_out(bh07_trainer *t, const char *name, float *out, size_t n,
                     train::Buf train::Param::*field) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        train::Param *p = nullptr;
        BH07_TRY(find_param(t, name, n, &p));
        if (!out) return null_arg("out");
        std::memcpy(out, (p->*field).data(), n * sizeof(float));
        return Status::Ok();
    });
}

}  // namespace

extern "C" {

void bh07_train_params_init(bh07_train_params *p) {
    if (!p) return;
    std::memset(p, 0, sizeof(*p));
    p->struct_size = sizeof(*p);
    p->total_steps = 1000;
    p->lr = 1e-4f, p->beta1 = 0.9f, p->beta2 = 0.999f, p->adam_eps = 1e-8f;
    p->weight_decay = 1e-5f, p->max_grad_norm = 1.0f, p->min_lr = 1e-7f, p->warmup_ratio = 0.05f;
    p->warmup_steps = 2000;
    p->w_align = 1e-3f, p->w_norm = 1e-4f, p->w_rank = 1e-4f;
}

bh07_status bh07_trainer_create(const char *model_path, const bh07_train_params *params,
                                bh07_trainer **out) {
    return guarded(nullptr, [&]() -> Status {
        if (!model_path) return null_arg("model_path");
        if (!out) return null_arg("out_trainer");
        std::unique_ptr<bh07_trainer> t(new bh07_trainer());
        struct stat sb;
        const bool is_dir = ::stat(model_path, &sb) == 0 && S_ISDIR(sb.st_mode);
        std::unique_ptr<gguf::File> f;
        train::CheckpointDir ck;
        if (is_dir) {
            BH07_TRY(train::read_checkpoint_dir(model_path, &ck));
            t->hp = ck.hp;
        } else {
            BH07_TRY(gguf::File::open(model_path, true, &f));
            BH07_TRY(with_context(t->hp.read(*f), model_path));
            BH07_TRY(with_context(t->info.tokenizer.read(*f, &t->info.has_tokenizer), model_path));
            BH07_TRY(with_context(
                read_embodiments(*f, t->hp.state_dim, t->hp.action_dim, &t->info.embodiments),
                model_path));
        }
        BH07_TRY(check_trainable(t->hp));
        bh07_train_params p;
        BH07_TRY(resolve(params, t->hp, &p));
        if (is_dir && ck.sizes.resampler_blocks) {  // a directory's posterior keeps its sizes
            p.resampler_blocks = ck.sizes.resampler_blocks;
            p.resampler_heads = ck.sizes.resampler_heads;
            p.resampler_mlp = ck.sizes.resampler_mlp;
        }
        if (!train::declare_params(t->store, dims_of(t->hp, p)))
            return make_error(BH07_ERR_OUT_OF_MEMORY, "the model's tensors");
        bool posterior_given = true;
        for (train::Param &prm : t->store.all()) {
            const bool posterior = train::has_prefix(prm.name, train::kPosteriorPrefix);
            if (!is_dir) {
                if (!posterior) BH07_TRY(read_f32(*f, prm.name, prm));
                continue;
            }
            auto it = ck.tensors.find(prm.name);
            if (it == ck.tensors.end()) {
                if (!posterior)
                    return make_error(BH07_ERR_FORMAT, "%s has no tensor %s", model_path,
                                      prm.name.c_str());
                posterior_given = false;
                continue;
            }
            if (it->second.size() != prm.size())
                return make_error(BH07_ERR_FORMAT, "%s: %s has %zu values, expected %zu",
                                  model_path, prm.name.c_str(), it->second.size(), prm.size());
            std::copy(it->second.begin(), it->second.end(), prm.value.begin());
        }
        if (!is_dir || !posterior_given) {
            for (train::Param &prm : t->store.all())  // the future encoder: the context one
                if (train::has_prefix(prm.name, train::kFutureEncoderPrefix)) {
                    const train::Buf &src =
                        t->store.find(prm.name.substr(std::strlen(train::kFutureEncoderPrefix)))
                            ->value;
                    std::copy(src.begin(), src.end(), prm.value.begin());
                }
            init_resampler(t.get());
        }
        BH07_TRY(finish_setup(t.get(), p));
        *out = t.release();
        return Status::Ok();
    });
}

bh07_status bh07_trainer_resume(const char *state_path, const bh07_train_params *params,
                                bh07_trainer **out) {
    return guarded(nullptr, [&]() -> Status {
        if (!state_path) return null_arg("state_path");
        if (!out) return null_arg("out_trainer");
        std::unique_ptr<bh07_trainer> t(new bh07_trainer());
        train::StateInfo info;
        BH07_TRY(train::read_state_info(state_path, &t->hp, &info));
        BH07_TRY(check_trainable(t->hp));
        bh07_train_params p;
        BH07_TRY(resolve(params, t->hp, &p));
        p.resampler_blocks = info.resampler_blocks, p.resampler_heads = info.resampler_heads;
        p.resampler_mlp = info.resampler_mlp;
        if (!train::declare_params(t->store, dims_of(t->hp, p)))
            return make_error(BH07_ERR_OUT_OF_MEMORY, "the model's tensors");
        BH07_TRY(train::load_state(state_path, t->store, &info));
        t->info = info;
        BH07_TRY(finish_setup(t.get(), p));
        *out = t.release();
        return Status::Ok();
    });
}

void bh07_trainer_free(bh07_trainer *t) {
    delete t;
}

uint64_t bh07_trainer_steps_done(const bh07_trainer *t) {
    return t ? t->trainer->steps_done() : 0;
}

bh07_status bh07_trainer_model_info(bh07_trainer *t, bh07_model_info *out) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!out) return null_arg("out_info");
        const HParams &hp = t->hp;
        bh07_model_info info;
        std::memset(&info, 0, sizeof(info));
        info.action_dim = hp.action_dim, info.state_dim = hp.state_dim;
        info.chunk_len = hp.chunk_len, info.n_latents = hp.n_latents;
        info.latent_dim = hp.llm.und_dim, info.n_views = hp.n_views, info.n_frames = hp.n_frames;
        info.image_size = hp.vit.image_size, info.default_steps = hp.default_steps;
        info.n_layers = hp.llm.n_layers, info.vocab_size = hp.llm.vocab_size;
        info.max_text_tokens = hp.max_text_tokens, info.rtc_max_delay = hp.rtc_max_delay;
        info.tubelet = hp.vit.tubelet;
        for (const train::Param &p : t->store.all())
            if (!train::has_prefix(p.name, train::kPosteriorPrefix)) info.n_params += p.size();
        return write_struct(info, BH07_MODEL_INFO_MIN_SIZE, "bh07_model_info", out);
    });
}

bh07_status bh07_trainer_memory(bh07_trainer *t, bh07_train_memory *out) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!out) return null_arg("out_memory");
        const train::TrainMemory m = t->trainer->memory();
        bh07_train_memory r;
        std::memset(&r, 0, sizeof(r));
        r.values = m.values, r.grads = m.grads, r.moments = m.moments;
        r.activations = m.activations, r.gemm_scratch = m.gemm_scratch;
        r.inputs = t->input_arena.capacity() + t->resize_arena.capacity();
        r.total = m.total() + r.inputs;
        return write_struct(r, BH07_TRAIN_MEMORY_MIN_SIZE, "bh07_train_memory", out);
    });
}

const char *bh07_trainer_last_error(const bh07_trainer *t) {
    return t ? t->last_error : "";
}

const char *bh07_train_last_error(void) {
    return t_last_error;
}

bh07_status bh07_trainer_compute(bh07_trainer *t, const bh07_train_sample *batch, uint32_t n,
                                 bh07_train_losses *out) {
    return compute_or_step(t, batch, n, out, Call::kCompute);
}

bh07_status bh07_trainer_step(bh07_trainer *t, const bh07_train_sample *batch, uint32_t n,
                              bh07_train_losses *out) {
    return compute_or_step(t, batch, n, out, Call::kStep);
}

bh07_status bh07_trainer_accumulate(bh07_trainer *t, const bh07_train_sample *batch, uint32_t n,
                                    bh07_train_losses *out) {
    return compute_or_step(t, batch, n, out, Call::kAccumulate);
}

bh07_status bh07_trainer_apply(bh07_trainer *t, bh07_train_losses *out) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!out) return null_arg("out_losses");
        BH07_TRY(api::check_struct_size(out->struct_size, BH07_TRAIN_LOSSES_MIN_SIZE,
                                        "bh07_train_losses"));
        if (t->micro == 0)
            return make_error(BH07_ERR_INVALID_ARGUMENT,
                              "no gradients to apply: call bh07_trainer_compute or "
                              "bh07_trainer_accumulate first");
        bh07_train_losses l;
        std::memset(&l, 0, sizeof(l));
        l.lr = float(train::lr_at(t->opt, t->trainer->steps_done()));
        l.grad_norm = float(t->trainer->apply(*t->pool, 1.0f / float(t->micro)));
        t->micro = 0;
        l.step = t->trainer->steps_done();
        return write_struct(l, BH07_TRAIN_LOSSES_MIN_SIZE, "bh07_train_losses", out);
    });
}

bh07_status bh07_trainer_param_size(bh07_trainer *t, const char *name, size_t *n) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!name) return null_arg("name");
        if (!n) return null_arg("n");
        train::Param *p = t->store.find(name);
        if (!p) return make_error(BH07_ERR_INVALID_ARGUMENT, "no tensor named '%.120s'", name);
        *n = p->size();
        return Status::Ok();
    });
}

bh07_status bh07_trainer_get_param(bh07_trainer *t, const char *name, float *out, size_t n) {
    return copy_out(t, name, out, n, &train::Param::value);
}

bh07_status bh07_trainer_get_grad(bh07_trainer *t, const char *name, float *out, size_t n) {
    return copy_out(t, name, out, n, &train::Param::grad);
}

bh07_status bh07_trainer_set_param(bh07_trainer *t, const char *name, const float *values,
                                   size_t n) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        train::Param *p = nullptr;
        BH07_TRY(find_param(t, name, n, &p));
        if (!values) return null_arg("values");
        for (size_t i = 0; i < n; ++i)
            if (!std::isfinite(values[i]))
                return make_error(BH07_ERR_INVALID_ARGUMENT, "values[%zu] is not finite", i);
        std::memcpy(p->value.data(), values, n * sizeof(float));
        return Status::Ok();
    });
}

bh07_status bh07_trainer_set_trainable(bh07_trainer *t, const char *pattern, int trainable,
                                       uint32_t *n_matched) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!pattern) return null_arg("pattern");
        std::vector<train::Param *> matches;  // the future encoder stays frozen, always
        for (train::Param &p : t->store.all())
            if (p.name.find(pattern) != std::string::npos &&
                !train::has_prefix(p.name, train::kFutureEncoderPrefix))
                matches.push_back(&p);
        if (matches.empty())
            return make_error(BH07_ERR_INVALID_ARGUMENT, "no trainable tensor matches '%.120s'",
                              pattern);
        for (train::Param *p : matches) p->trainable = trainable != 0;
        const uint32_t matched = uint32_t(matches.size());
        t->trainer->rebind();  // gradients of frozen tensors are not computed
        if (n_matched) *n_matched = matched;
        return Status::Ok();
    });
}

bh07_status bh07_trainer_set_norm_stats(bh07_trainer *t, const bh07_train_norm_stats *in) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!in) return null_arg("stats");
        bh07_train_norm_stats x;
        std::memset(&x, 0, sizeof(x));
        BH07_TRY(read_struct(in, BH07_TRAIN_NORM_STATS_MIN_SIZE, "bh07_train_norm_stats", &x));
        train::NormStats n;
        for (int part = 0; part < 2; ++part) {
            const size_t dim = part ? t->hp.action_dim : t->hp.state_dim;
            const char *name = part ? "action" : "state";
            const float *v[4] = {
                part ? x.action_mean : x.state_mean, part ? x.action_std : x.state_std,
                part ? x.action_p01 : x.state_p01, part ? x.action_p99 : x.state_p99};
            const uint8_t *used = part ? x.action_used : x.state_used;
            if (!v[0] || !v[1] || !v[2] || !v[3] || !used)
                return make_error(BH07_ERR_INVALID_ARGUMENT, "the %s statistics have a NULL array",
                                  name);
            for (size_t i = 0; i < dim; ++i) {
                for (int k = 0; k < 4; ++k)
                    if (!std::isfinite(v[k][i]))
                        return make_error(BH07_ERR_INVALID_ARGUMENT,
                                          "%s slot %zu: a statistic is not finite", name, i);
                if (v[1][i] < 0 || v[2][i] > v[3][i] || used[i] > 1)
                    return make_error(BH07_ERR_INVALID_ARGUMENT,
                                      "%s slot %zu: std below 0, p01 above p99 or used not 0/1",
                                      name, i);
            }
            for (int k = 0; k < 4; ++k) (part ? n.action[k] : n.state[k]).assign(v[k], v[k] + dim);
            (part ? n.action_used : n.state_used).assign(used, used + dim);
        }
        t->info.norm = std::move(n);
        return Status::Ok();
    });
}

bh07_status bh07_trainer_set_embodiment(bh07_trainer *t, const bh07_embodiment_info *in) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!in) return null_arg("embodiment");
        bh07_embodiment_info x;
        std::memset(&x, 0, sizeof(x));
        BH07_TRY(read_struct(in, BH07_EMBODIMENT_INFO_MIN_SIZE, "bh07_embodiment_info", &x));
        if (!x.name) return null_arg("name");
        Embodiment e;
        e.name.assign(x.name, strnlen(x.name, kMaxEmbodimentName + 1));
        if (!valid_embodiment_name(e.name))
            return make_error(BH07_ERR_INVALID_ARGUMENT,
                              "the name must be 1 .. 64 printable ASCII bytes without spaces");
        for (int side = 0; side < 2; ++side) {
            NativeMap &m = side ? e.action : e.state;
            const uint32_t n = side ? x.action_dim : x.state_dim;
            const uint32_t unified = side ? t->hp.action_dim : t->hp.state_dim;
            const uint32_t *slots = side ? x.action_slots : x.state_slots;
            const uint8_t *modes = side ? x.action_modes : x.state_modes;
            const float *lo = side ? x.action_lo : x.state_lo,
                        *hi = side ? x.action_hi : x.state_hi;
            if (n == 0 || n > unified)
                return make_error(BH07_ERR_INVALID_ARGUMENT, "%s_dim %u (1 .. %u)",
                                  side ? "action" : "state", n, unified);
            if (!slots || !modes || !lo || !hi)
                return make_error(BH07_ERR_INVALID_ARGUMENT, "a %s array is NULL",
                                  side ? "action" : "state");
            m.slot.assign(slots, slots + n);
            m.mode.assign(modes, modes + n);
            m.lo.assign(lo, lo + n);
            m.hi.assign(hi, hi + n);
            Status st = m.validate(unified, side ? "action" : "state");
            if (!st.ok()) {
                st.code = BH07_ERR_INVALID_ARGUMENT;
                return st;
            }
        }
        std::vector<Embodiment> list = t->info.embodiments;
        bool replaced = false;
        for (Embodiment &o : list)
            if (o.name == e.name) o = e, replaced = true;
        if (!replaced) list.push_back(e);
        if (list.size() > kMaxEmbodiments)
            return make_error(BH07_ERR_CAPACITY, "a model holds at most %u embodiments",
                              kMaxEmbodiments);
        t->info.embodiments = std::move(list);
        return Status::Ok();
    });
}

bh07_status bh07_trainer_save_state(bh07_trainer *t, const char *path) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!path) return null_arg("path");
        t->info.steps_done = t->trainer->steps_done();
        return train::save_state(path, t->store, t->info, &t->hp);
    });
}

bh07_status bh07_trainer_export_checkpoint(bh07_trainer *t, const char *dir) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!dir) return null_arg("dir");
        return train::write_checkpoint_dir(dir, t->hp, t->info, t->store);
    });
}

bh07_status bh07_trainer_export(bh07_trainer *t, const char *path) {
    if (!t) return fail(null_arg("trainer"));
    return guarded(t, [&]() -> Status {
        if (!path) return null_arg("path");
        return train::export_model(path, t->hp, t->store, &t->info);
    });
}

}  // extern "C"
