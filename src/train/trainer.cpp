#include "train/trainer.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/thread_pool.h"
#include "model/hparams.h"
#include "train/gemm.h"

namespace bh07::train {

const char *const kPosteriorPrefix = "posterior.";
const char *const kFutureEncoderPrefix = "posterior.future_encoder.";
const char *const kResamplerPrefix = "posterior.resampler.";

bool has_prefix(const std::string &name, const char *prefix) {
    return name.rfind(prefix, 0) == 0;
}

namespace {

using Shape = std::vector<uint64_t>;
uint64_t u(int v) {
    return uint64_t(v);
}

// The 11 tensors of one expert in one layer, in ExpertParams order; the action expert's names
// carry _mot_gen after the module (mlp_mot_gen.gate_proj, self_attn.q_proj_mot_gen).
std::vector<std::pair<std::string, Shape>> expert_tensors(int l, int e, const PolicyDims &d) {
    const int W = e ? d.Ha : d.Hu, F = e ? d.Fa : d.Fu, q = d.H * d.D, k = d.Hk * d.D;
    const std::string b = "language_model.model.layers." + std::to_string(l) + ".";
    const std::string sx = e ? "_mot_gen" : "", mlp = e ? "mlp_mot_gen." : "mlp.";
    return {{b + "input_layernorm" + sx + ".weight", {u(W)}},
            {b + "self_attn.q_proj" + sx + ".weight", {u(q), u(W)}},
            {b + "self_attn.k_proj" + sx + ".weight", {u(k), u(W)}},
            {b + "self_attn.v_proj" + sx + ".weight", {u(k), u(W)}},
            {b + "self_attn.o_proj" + sx + ".weight", {u(W), u(q)}},
            {b + "self_attn.q_norm" + sx + ".weight", {u(d.D)}},
            {b + "self_attn.k_norm" + sx + ".weight", {u(d.D)}},
            {b + "post_attention_layernorm" + sx + ".weight", {u(W)}},
            {b + mlp + "gate_proj.weight", {u(F), u(W)}},
            {b + mlp + "up_proj.weight", {u(F), u(W)}},
            {b + mlp + "down_proj.weight", {u(W), u(F)}}};
}

// Every tensor of the vision encoder and connector under `prefix`, with where it binds: the
// runtime's official names of the layout (model/weights.cpp), so exports load there.
struct VisionSlot {
    std::string name;
    Shape shape;
    const float **value;
    float **grad;
};
std::vector<VisionSlot> vision_slots(const std::string &prefix, const VisionDims &v, int Hu,
                                     VisionParams *p, VisionGrads *g) {
    const uint64_t D = u(v.D), F = u(v.F);
    std::vector<VisionSlot> t;
    auto add = [&](const std::string &name, Shape shape, const float **value, float **grad) {
        t.push_back({prefix + name, std::move(shape), value, grad});
    };
    p->layers.resize(size_t(v.layers)), g->layers.resize(size_t(v.layers));
    if (v.vjepa) {
        const std::string patch =
            v.t > 1 ? "vit_model.patch_embed.proj." : "vit_model.patch_embed_img.proj.";
        add(patch + "weight", {D, 3, u(v.t), u(v.p), u(v.p)}, &p->patch_w, &g->patch_w);
        add(patch + "bias", {D}, &p->patch_b, &g->patch_b);
        if (v.modality)
            add(v.t > 1 ? "vit_model.video_mod_embed" : "vit_model.img_mod_embed", {1, 1, D},
                &p->modality, &g->modality);
    } else {
        const std::string e = "vit_model.embeddings.";
        add(e + "class_embedding", {1, 1, D}, &p->cls, &g->cls);
        add(e + "patch_embedding.weight", {D, 3, u(v.p), u(v.p)}, &p->patch_w, &g->patch_w);
        add(e + "patch_embedding.bias", {D}, &p->patch_b, &g->patch_b);
        add(e + "position_embedding", {1, u(v.N()), D}, &p->pos, &g->pos);
    }
    for (int l = 0; l < v.layers; ++l) {
        VitLayerParams &a = p->layers[size_t(l)];
        VitLayerGrads &b = g->layers[size_t(l)];
        a.ls1 = a.ls2 = nullptr, b.ls1 = b.ls2 = nullptr;
        const std::string n =
            (v.vjepa ? "vit_model.blocks." : "vit_model.encoder.layers.") + std::to_string(l) + ".";
        add(n + "norm1.weight", {D}, &a.n1w, &b.n1w);
        add(n + "norm1.bias", {D}, &a.n1b, &b.n1b);
        add(n + "attn.qkv.weight", {3 * D, D}, &a.qkvw, &b.qkvw);
        add(n + "attn.qkv.bias", {3 * D}, &a.qkvb, &b.qkvb);
        add(n + "attn.proj.weight", {D, D}, &a.projw, &b.projw);
        add(n + "attn.proj.bias", {D}, &a.projb, &b.projb);
        if (!v.vjepa) add(n + "ls1", {D}, &a.ls1, &b.ls1);
        add(n + "norm2.weight", {D}, &a.n2w, &b.n2w);
        add(n + "norm2.bias", {D}, &a.n2b, &b.n2b);
        add(n + "mlp.fc1.weight", {F, D}, &a.fc1w, &b.fc1w);
        add(n + "mlp.fc1.bias", {F}, &a.fc1b, &b.fc1b);
        add(n + "mlp.fc2.weight", {D, F}, &a.fc2w, &b.fc2w);
        add(n + "mlp.fc2.bias", {D}, &a.fc2b, &b.fc2b);
        if (!v.vjepa) add(n + "ls2", {D}, &a.ls2, &b.ls2);
    }
    if (v.vjepa) {
        add("vit_model.norms_block.3.weight", {D}, &p->fn_w, &g->fn_w);
        add("vit_model.norms_block.3.bias", {D}, &p->fn_b, &g->fn_b);
    }
    const std::string c = "connector.mlp1.";
    const uint64_t SD = 4 * D;
    add(c + "0.weight", {SD}, &p->cln_w, &g->cln_w);
    add(c + "0.bias", {SD}, &p->cln_b, &g->cln_b);
    add(c + "1.weight", {u(Hu), SD}, &p->c1w, &g->c1w);
    add(c + "1.bias", {u(Hu)}, &p->c1b, &g->c1b);
    add(c + "3.weight", {u(Hu), u(Hu)}, &p->c2w, &g->c2w);
    add(c + "3.bias", {u(Hu)}, &p->c2b, &g->c2b);
    return t;
}

const char *const kResamplerBlock[24] = {
    "ln_q.weight",    "ln_q.bias",      "ln_kv.weight", "ln_kv.bias",     "cross_q.weight",
    "cross_q.bias",   "cross_k.weight", "cross_k.bias", "cross_v.weight", "cross_v.bias",
    "cross_o.weight", "cross_o.bias",   "ln_s.weight",  "ln_s.bias",      "self_qkv.weight",
    "self_qkv.bias",  "self_o.weight",  "self_o.bias",  "ln_m.weight",    "ln_m.bias",
    "fc1.weight",     "fc1.bias",       "fc2.weight",   "fc2.bias"};

std::vector<std::pair<std::string, Shape>> resampler_tensors(const ResamplerDims &r) {
    const std::string p = kResamplerPrefix;
    const uint64_t H = u(r.Hu), F = u(r.Fr);
    std::vector<std::pair<std::string, Shape>> t = {{p + "queries", {u(r.K), H}}};
    for (int b = 0; b < r.blocks; ++b)
        for (const char *n : kResamplerBlock) {
            const std::string s = n;
            Shape sh = {H};
            if (s == "self_qkv.weight")
                sh = {3 * H, H};
            else if (s == "self_qkv.bias")
                sh = {3 * H};
            else if (s == "fc1.weight")
                sh = {F, H};
            else if (s == "fc1.bias")
                sh = {F};
            else if (s == "fc2.weight")
                sh = {H, F};
            else if (s.find(".weight") != std::string::npos && s.rfind("ln_", 0) != 0)
                sh = {H, H};
            t.push_back({p + "blocks." + std::to_string(b) + "." + s, sh});
        }
    t.push_back({p + "ln_out.weight", {H}});
    t.push_back({p + "ln_out.bias", {H}});
    return t;
}

std::vector<std::pair<std::string, Shape>> policy_tensors(const PolicyDims &d, uint32_t vocab) {
    std::vector<std::pair<std::string, Shape>> t = {
        {"language_model.model.embed_tokens.weight", {vocab, u(d.Hu)}}};
    if (d.posterior()) t.push_back({"latent_queries", {u(d.K), u(d.Hu)}});
    for (int l = 0; l < d.L; ++l)
        for (int e = 0; e < 2; ++e)
            for (auto &x : expert_tensors(l, e, d)) t.push_back(x);
    t.push_back({"language_model.model.norm.weight", {u(d.Hu)}});
    t.push_back({"language_model.model.norm_mot_gen.weight", {u(d.Ha)}});
    const int Ha = d.Ha;
    for (auto &x : std::vector<std::pair<std::string, Shape>>{
             {"proprio_encoder_robot.layer1.weight", {u(Ha), u(d.Sd)}},
             {"proprio_encoder_robot.layer1.bias", {u(Ha)}},
             {"proprio_encoder_robot.layer2.weight", {u(Ha), u(Ha)}},
             {"proprio_encoder_robot.layer2.bias", {u(Ha)}},
             {"action_encoder.W1.weight", {u(Ha), u(d.A)}},
             {"action_encoder.W1.bias", {u(Ha)}},
             {"action_encoder.W2.weight", {u(Ha), u(2 * Ha)}},
             {"action_encoder.W2.bias", {u(Ha)}},
             {"action_encoder.W3.weight", {u(Ha), u(Ha)}},
             {"action_encoder.W3.bias", {u(Ha)}},
             {"action_decoder.layer1.weight", {u(Ha), u(Ha)}},
             {"action_decoder.layer1.bias", {u(Ha)}},
             {"action_decoder.layer2.weight", {u(d.A), u(Ha)}},
             {"action_decoder.layer2.bias", {u(d.A)}}})
        t.push_back(x);
    if (d.posterior())
        for (auto &x : resampler_tensors(d.resampler)) t.push_back(x);
    return t;
}

}  // namespace

void bind_vision_params(ParamStore &s, const std::string &prefix, const VisionDims &v, int Hu,
                        VisionParams *p, VisionGrads *g) {
    *p = VisionParams(), *g = VisionGrads();
    for (const VisionSlot &x : vision_slots(prefix, v, Hu, p, g)) {
        *x.value = s.value(x.name);
        *x.grad = s.grad(x.name);
    }
}

bool declare_policy_params(ParamStore &store, const PolicyDims &d) {
    for (auto &x : policy_tensors(d, uint32_t(d.vocab))) store.add(x.first, x.second);
    return store.plan();
}

bool declare_params(ParamStore &store, const TrainDims &d) {
    VisionParams vp;
    VisionGrads vg;
    for (auto &x : vision_slots("", d.vision, d.policy.Hu, &vp, &vg)) store.add(x.name, x.shape);
    for (auto &x : policy_tensors(d.policy, uint32_t(d.policy.vocab))) store.add(x.first, x.second);
    if (!d.policy.posterior()) return store.plan();
    for (auto &x : vision_slots(kFutureEncoderPrefix, d.future, d.policy.Hu, &vp, &vg)) {
        Param &p = store.add(x.name, x.shape);
        p.trainable = false, p.fixed = true;  // frozen, always: no gradient, no moments
    }
    return store.plan();
}

void bind_policy(ParamStore &store, const PolicyDims &d, PolicyParams *p, PolicyGrads *g) {
    auto t = policy_tensors(d, uint32_t(d.vocab));
    size_t i = 0;
    auto next = [&](const float **pv, float **pgr) {
        *pv = store.value(t[i].first);
        *pgr = store.grad(t[i].first);
        ++i;
    };
    next(&(*p).embed, &(*g).embed);
    (*p).latents = nullptr, (*g).latents = nullptr;
    if (d.posterior()) next(&(*p).latents, &(*g).latents);
    for (int e = 0; e < 2; ++e) (*p).layers[e].clear(), (*g).layers[e].clear();
    for (int l = 0; l < d.L; ++l)
        for (int e = 0; e < 2; ++e) {
            ExpertParams a;
            ExpertGrads b;
            next(&a.in_norm, &b.in_norm), next(&a.q, &b.q), next(&a.k, &b.k), next(&a.v, &b.v);
            next(&a.o, &b.o), next(&a.q_norm, &b.q_norm), next(&a.k_norm, &b.k_norm);
            next(&a.post_norm, &b.post_norm), next(&a.gate, &b.gate), next(&a.up, &b.up);
            next(&a.down, &b.down);
            (*p).layers[e].push_back(a), (*g).layers[e].push_back(b);
        }
    next(&(*p).final_norm[0], &(*g).final_norm[0]), next(&(*p).final_norm[1], &(*g).final_norm[1]);
    for (auto pr :
         {std::make_pair(&(*p).state1, &(*g).state1), std::make_pair(&(*p).state2, &(*g).state2),
          std::make_pair(&(*p).enc1, &(*g).enc1), std::make_pair(&(*p).enc2, &(*g).enc2),
          std::make_pair(&(*p).enc3, &(*g).enc3), std::make_pair(&(*p).dec1, &(*g).dec1),
          std::make_pair(&(*p).dec2, &(*g).dec2)}) {
        next(&pr.first->w, &pr.second->w);
        next(&pr.first->b, &pr.second->b);
    }
    if (!d.posterior()) return;
    next(&(*p).resampler.queries, &(*g).resampler.queries);
    (*p).resampler.blocks.resize(size_t(d.resampler.blocks));
    (*g).resampler.blocks.resize(size_t(d.resampler.blocks));
    using BP = ResamplerBlockParams;
    using BG = ResamplerBlockGrads;
    static const float *BP::*const kP[24] = {
        &BP::lnq_w, &BP::lnq_b, &BP::lnkv_w, &BP::lnkv_b, &BP::xq_w,  &BP::xq_b,
        &BP::xk_w,  &BP::xk_b,  &BP::xv_w,   &BP::xv_b,   &BP::xo_w,  &BP::xo_b,
        &BP::lns_w, &BP::lns_b, &BP::sqkv_w, &BP::sqkv_b, &BP::so_w,  &BP::so_b,
        &BP::lnm_w, &BP::lnm_b, &BP::fc1_w,  &BP::fc1_b,  &BP::fc2_w, &BP::fc2_b};
    static float *BG::*const kG[24] = {
        &BG::lnq_w, &BG::lnq_b, &BG::lnkv_w, &BG::lnkv_b, &BG::xq_w,  &BG::xq_b,
        &BG::xk_w,  &BG::xk_b,  &BG::xv_w,   &BG::xv_b,   &BG::xo_w,  &BG::xo_b,
        &BG::lns_w, &BG::lns_b, &BG::sqkv_w, &BG::sqkv_b, &BG::so_w,  &BG::so_b,
        &BG::lnm_w, &BG::lnm_b, &BG::fc1_w,  &BG::fc1_b,  &BG::fc2_w, &BG::fc2_b};
    for (int b = 0; b < d.resampler.blocks; ++b)  // kResamplerBlock's order
        for (int k = 0; k < 24; ++k)
            next(&((*p).resampler.blocks[size_t(b)].*kP[k]),
                 &((*g).resampler.blocks[size_t(b)].*kG[k]));
    next(&(*p).resampler.lno_w, &(*g).resampler.lno_w),
        next(&(*p).resampler.lno_b, &(*g).resampler.lno_b);
}

Trainer::Trainer(ParamStore &store, const TrainDims &d, const LossConfig &loss,
                 const OptimConfig &opt, const TrainLimits &limits, ThreadPool &pool)
    : store_(store), d_(d), loss_(loss), opt_(opt), limits_(limits), threads_(pool.size()) {
    rebind();
    ok_ = plan_arena(arena_, [&](Arena &a) { carve(a, threads_); });
    reserve_gemm_scratch(pool);
}

void Trainer::carve(Arena &a, int threads) {
    const VisionDims &v = d_.vision, &f = d_.future;
    const int B = limits_.batch, T = v.T(), Tf = f.T(), Hu = d_.policy.Hu;
    const int tubelets = limits_.images / v.t, future_tubelets = limits_.future / f.t;
    vtapes_.resize(size_t(B) * size_t(tubelets));
    for (VisionTape &t : vtapes_) t.carve(a, v);
    vscratch_.carve(a, v, threads);
    if (d_.policy.posterior()) frozen_.carve(a, f), fscratch_.carve(a, f, threads);
    frames_ = carve_f(a, size_t(B) * tubelets * T * Hu);
    dframes_ = carve_f(a, frames_.size());
    future_ = carve_f(a, size_t(B) * future_tubelets * Tf * Hu);
    samples_.resize(size_t(B)), dframe_ptrs_.resize(size_t(B));
    const PolicyLimits pl{B, limits_.text, tubelets * T, future_tubelets * Tf};
    work_.carve(a, d_.policy, loss_, pl, threads);
}

TrainMemory Trainer::memory() const {
    TrainMemory m;
    const ParamMemory p = store_.memory();
    m.values = p.values, m.grads = p.grads, m.moments = p.moments;
    m.activations = arena_.capacity();
    m.gemm_scratch = gemm_scratch_bytes(threads_);
    return m;
}

bool Trainer::fits(const ImageSample *batch, int n) const {
    if (n < 1 || n > limits_.batch) return false;
    for (int b = 0; b < n; ++b) {
        const ImageSample &x = batch[b];
        if (x.n_images < 0 || x.n_images > limits_.images || x.n_images % d_.vision.t != 0 ||
            x.n_future < (limits_.future > 0 ? 1 : 0) || x.n_future > limits_.future ||
            (d_.future.t > 1 && x.n_future % (limits_.views * d_.future.t) != 0) ||
            x.s.n_text < 0 || x.s.n_text > limits_.text)
            return false;
    }
    return true;
}

void Trainer::rebind() {
    bind_vision_params(store_, "", d_.vision, d_.policy.Hu, &vp_, &vg_);
    if (d_.policy.posterior())
        bind_vision_params(store_, kFutureEncoderPrefix, d_.future, d_.policy.Hu, &fp_, &fg_);
    bind_policy(store_, d_.policy, &pp_, &pg_);
    constexpr size_t kChunk = size_t(1) << 16;
    chunks_.clear();
    for (Param &p : store_.all())
        if (p.trainable && !p.fixed)
            for (size_t i = 0; i < p.size(); i += kChunk)
                chunks_.push_back({&p, i, std::min(p.size(), i + kChunk)});
    partial_.assign(chunks_.size(), 0.0);
}

LossTerms Trainer::step(ImageSample *batch, int n, ThreadPool &pool) {
    const LossTerms lt = compute(batch, n, pool);
    apply(pool);
    return lt;
}

LossTerms Trainer::compute(ImageSample *batch, int n, ThreadPool &pool, bool add) {
    const VisionDims &v = d_.vision, &f = d_.future;
    const int Hu = d_.policy.Hu, T = v.T(), Tf = f.T(), V = limits_.views;
    const size_t img = size_t(3) * v.S * v.S, fimg = size_t(3) * f.S * f.S;
    const size_t tok = size_t(T) * Hu, ftok = size_t(Tf) * Hu;
    const int tubelets = limits_.images / v.t;
    gemm_thread_scratch();  // the calling thread's, made once (the pool's were at construction)
    if (!add)
        for (Param &p : store_.all()) std::fill(p.grad.begin(), p.grad.end(), 0.0f);
    for (int b = 0; b < n; ++b) {
        const ImageSample &x = batch[b];
        TrainSample &s = samples_[size_t(b)];
        s = x.s;
        float *frames = &frames_[size_t(b) * tubelets * tok];
        float *future = &future_[size_t(b) * (limits_.future / f.t) * ftok];
        // Context tubelet j of view c: that view's frames j*t .. j*t+t-1 (images frame-major),
        // its tokens at j * V + c, as the runtime's window orders them.
        const int n_tub = x.n_images / v.t;
        for (int i = 0; i < n_tub; ++i) {
            const int j = i / V, c = i % V;
            const float *clip[kMaxTubelet];
            for (int k = 0; k < v.t; ++k) clip[k] = x.images + size_t((j * v.t + k) * V + c) * img;
            vision_forward(frames + size_t(i) * tok, clip, vp_, v,
                           vtapes_[size_t(b) * tubelets + size_t(i)], vscratch_, pool);
        }
        for (int i = 0; i < x.n_future / f.t; ++i) {  // the same order (one view: consecutive)
            const int j = f.t > 1 ? i / V : i, c = f.t > 1 ? i % V : 0, stride = f.t > 1 ? V : 1;
            const float *clip[kMaxTubelet];
            for (int k = 0; k < f.t; ++k)
                clip[k] = x.future_images + size_t((j * f.t + k) * stride + c) * fimg;
            vision_forward(future + size_t(i) * ftok, clip, fp_, f, frozen_, fscratch_, pool);
        }
        s.frames = frames, s.n_obs = n_tub * T;
        s.future = future, s.n_future = x.n_future / f.t * Tf;
        dframe_ptrs_[size_t(b)] = &dframes_[size_t(b) * tubelets * tok];
    }
    const LossTerms lt = policy_step(samples_.data(), n, pp_, pg_, d_.policy, loss_,
                                     dframe_ptrs_.data(), work_, pool);
    for (int b = 0; b < n; ++b)
        for (int i = 0; i < batch[b].n_images / v.t; ++i)
            vision_backward(nullptr, dframe_ptrs_[size_t(b)] + size_t(i) * tok, vp_, vg_, v,
                            vtapes_[size_t(b) * tubelets + size_t(i)], vscratch_, pool);
    gradient_norm(pool);
    return lt;
}

// The global norm: per-chunk sums in double, added in chunk order.
double Trainer::gradient_norm(ThreadPool &pool) {
    pool.parallel_for(int(chunks_.size()), [&](int c, int) {
        const Chunk &k = chunks_[size_t(c)];
        partial_[size_t(c)] = sum_of_squares(k.p->grad.data() + k.begin, k.end - k.begin);
    });
    double ss = 0;
    for (double x : partial_) ss += x;
    last_grad_norm_ = std::sqrt(ss);
    return last_grad_norm_;
}

double Trainer::apply(ThreadPool &pool, float scale) {
    // The mean of accumulated micro-batches, clipping over every trainable tensor (the norm is
    // compute's when nothing was scaled), then AdamW, chunk by chunk.
    if (scale != 1.0f) {
        pool.parallel_for(int(chunks_.size()), [&](int c, int) {
            const Chunk &k = chunks_[size_t(c)];
            for (size_t i = k.begin; i < k.end; ++i) k.p->grad[i] *= scale;
        });
        gradient_norm(pool);
    }
    const float f = clip_factor(last_grad_norm_, opt_.max_grad_norm);
    const double lr = lr_at(opt_, steps_);
    last_lr_ = lr;
    ++steps_;
    pool.parallel_for(int(chunks_.size()), [&](int c, int) {
        const Chunk &k = chunks_[size_t(c)];
        Param &p = *k.p;
        const size_t n = k.end - k.begin;
        float *g = p.grad.data() + k.begin;
        if (f < 1.0f)
            for (size_t i = 0; i < n; ++i) g[i] *= f;
        adamw_update(p.value.data() + k.begin, g, p.m.data() + k.begin, p.v.data() + k.begin, n,
                     steps_, lr, opt_, p.decays());
    });
    return last_grad_norm_;
}

}  // namespace bh07::train
