#include "model/mot.h"

#include <cstring>

#include "base/half.h"
#include "core/attention.h"
#include "core/block_mask.h"
#include "core/gemm.h"
#include "core/ops.h"
#include "core/thread_pool.h"

namespace bh07 {

void KvCache::plan(Arena &arena, const HParams &hp, int slots, bool bf16) {
    n_slots = slots;
    pair_slots = (slots + 1) / 2 * 2;
    kvd = size_t(hp.llm.n_kv_heads) * hp.llm.head_dim;
    const size_t layers = hp.llm.n_layers;
    if (bf16) {
        k16 = arena.take<uint16_t>(layers * slots * kvd);
        v16 = arena.take<uint16_t>(layers * pair_slots * kvd);
    } else {
        k = arena.take<float>(layers * slots * kvd);
        v = arena.take<float>(layers * slots * kvd);
    }
}

namespace {
// Each buffer's first and last step in a layer (mot.h): out and mlp are the expert's own steps.
void plan_expert(Arena &arena, ExpertScratch &e, int rows, int dim, int mlp, size_t qd, size_t kvd,
                 int first, int out, int mlp_step) {
    const size_t r = size_t(rows);
    const int project = first + kMotProject, attend = first + kMotAttend;
    e.h = arena.take_scratch<float>(r * dim, project, mlp_step);
    e.q = arena.take_scratch<float>(r * qd, project, attend);
    e.k = arena.take_scratch<float>(r * kvd, project, project);  // copied into the cache
    e.v = arena.take_scratch<float>(r * kvd, project, project);
    e.att = arena.take_scratch<float>(r * qd, attend, out);
    e.gate = arena.take_scratch<float>(r * mlp, mlp_step, mlp_step);
    e.up = arena.take_scratch<float>(r * mlp, mlp_step, mlp_step);
}

// Attention-input half of a layer for one expert's rows: norms, q/k/v, QK-norm, RoPE, cache write.
void project_qkv(const ExpertLayer &l, ExpertScratch &e, const float *x, int rows, int dim,
                 const int32_t *slots, const LlmParams &p, const MotContext &ctx, KvCache &kv,
                 int layer, Exec &ex) {
    const int Dh = int(p.head_dim), Hq = int(p.n_heads), Hkv = int(p.n_kv_heads);
    const int qd = Hq * Dh, kvd = Hkv * Dh;
    rms_norm(e.h, x, l.in_norm, rows, dim, p.rms_eps, ex.pool);
    const MatmulOut qkv[] = {
        {e.q, &l.q.w, nullptr}, {e.k, &l.k.w, nullptr}, {e.v, &l.v.w, nullptr}};
    matmul_shared_x(qkv, 3, e.h, rows, ex);  // h quantised once, one region for the three
    // Per row, in one pass while the row is in L1: QK-norm per head, RoPE, K and V into the cache.
    float *kc = kv.bf16() ? nullptr : kv.k_layer(layer),
          *vc = kv.bf16() ? nullptr : kv.v_layer(layer);
    const int half = Dh / 2;
    const size_t head = size_t(kv.n_slots) * Dh;  // one kv head's block of the layer's cache
    const size_t pair_head = size_t(kv.pair_slots) * Dh;  // the same of the bf16 value pairs
    ex.pool.parallel_for(rows, [&](int r, int) {
        float *q = e.q + size_t(r) * qd, *k = e.k + size_t(r) * kvd;
        for (int h = 0; h < Hq; ++h) rms_norm_row(q + h * Dh, q + h * Dh, l.q_norm, Dh, p.rms_eps);
        for (int g = 0; g < Hkv; ++g) rms_norm_row(k + g * Dh, k + g * Dh, l.k_norm, Dh, p.rms_eps);
        const int pos = ctx.positions[slots[r]];
        const float *c = ctx.rope_cos + size_t(pos) * half, *s = ctx.rope_sin + size_t(pos) * half;
        rope_apply(q, Hq, Dh, c, s);
        rope_apply(k, Hkv, Dh, c, s);
        const float *v = e.v + size_t(r) * kvd;
        const int slot = slots[r];
        for (int g = 0; g < Hkv; ++g) {
            if (kv.bf16()) {  // rounded once here; the value goes into its slot pair's lanes
                uint16_t *kr = kv.k16_layer(layer) + size_t(g) * head + size_t(slot) * Dh;
                uint16_t *vp = kv.v16_layer(layer) + size_t(g) * pair_head +
                               size_t(slot / 2) * 2 * Dh + size_t(slot % 2);
                for (int d = 0; d < Dh; ++d) {
                    kr[d] = f32_to_bf16(k[size_t(g) * Dh + d]);
                    vp[2 * d] = f32_to_bf16(v[size_t(g) * Dh + d]);
                }
                continue;
            }
            const size_t at = size_t(g) * head + size_t(slot) * Dh;
            std::memcpy(kc + at, k + size_t(g) * Dh, sizeof(float) * Dh);
            std::memcpy(vc + at, v + size_t(g) * Dh, sizeof(float) * Dh);
        }
    });
}

// Everything after attention for one expert's rows: output projection, MLP, residuals.
void finish_layer(const ExpertLayer &l, ExpertScratch &e, float *x, int rows, int dim,
                  const LlmParams &p, Exec &ex) {
    matmul(e.h, e.att, l.o.w, nullptr, rows, ex);
    add_rms_norm(x, e.h, l.post_norm, rows, dim, p.rms_eps, ex.pool);
    matmul_swiglu(e.gate, e.up, e.h, l.gate.w, l.up.w, rows, ex);
    matmul(e.h, e.gate, l.down.w, nullptr, rows, ex);
    add_inplace(x, e.h, size_t(rows) * dim);
}
}  // namespace

void MotScratch::plan(Arena &arena, const HParams &hp, int max_und_rows, int max_act_rows,
                      int n_slots, int n_threads, int first) {
    const LlmParams &p = hp.llm;
    const size_t qd = size_t(p.n_heads) * p.head_dim, kvd = size_t(p.n_kv_heads) * p.head_dim;
    plan_expert(arena, und, max_und_rows, int(p.und_dim), int(p.und_mlp), qd, kvd, first,
                first + kMotUndOut, first + kMotUndMlp);
    plan_expert(arena, act, max_act_rows, int(p.act_dim), int(p.act_mlp), qd, kvd, first,
                first + kMotActOut, first + kMotActMlp);
    attn_scratch_per_thread = masked_attention_scratch_floats(n_slots, int(p.n_heads),
                                                              int(p.n_kv_heads), int(p.head_dim));
    attn_scratch = arena.take_scratch<float>(attn_scratch_per_thread * size_t(n_threads),
                                             first + kMotAttend, first + kMotAttend);
}

void mot_forward(const Model &m, MotScratch &s, KvCache &kv, const MotContext &ctx,
                 const MotPass &pass, Exec &ex) {
    const HParams &hp = m.hp();
    const LlmParams &p = hp.llm;
    const int Hu = int(p.und_dim), Ha = int(p.act_dim);
    const int Dh = int(p.head_dim), Hq = int(p.n_heads), Hkv = int(p.n_kv_heads);
    for (int l = 0; l < int(p.n_layers); ++l) {
        const MotLayer &L = m.w().layers[size_t(l)];
        // All rows' K/V must be in the cache before any row attends.
        if (pass.n_und)
            project_qkv(L.und, s.und, pass.x_und, pass.n_und, Hu, pass.und_slots, p, ctx, kv, l,
                        ex);
        if (pass.n_act)
            project_qkv(L.act, s.act, pass.x_act, pass.n_act, Ha, pass.act_slots, p, ctx, kv, l,
                        ex);
        auto attend = [&](float *out, const float *q, int n, const int32_t *slots) {
            if (kv.bf16())
                masked_attention_bf16(out, q, n, slots, kv.k16_layer(l), kv.v16_layer(l), Hq, Hkv,
                                      Dh, *ctx.mask, ctx.key_present, s.attn_scratch,
                                      s.attn_scratch_per_thread, ex.pool);
            else
                masked_attention(out, q, n, slots, kv.k_layer(l), kv.v_layer(l), Hq, Hkv, Dh,
                                 *ctx.mask, ctx.key_present, s.attn_scratch,
                                 s.attn_scratch_per_thread, ex.pool);
        };
        if (pass.n_und) attend(s.und.att, s.und.q, pass.n_und, pass.und_slots);
        if (pass.n_act) attend(s.act.att, s.act.q, pass.n_act, pass.act_slots);
        if (pass.n_und) finish_layer(L.und, s.und, pass.x_und, pass.n_und, Hu, p, ex);
        if (pass.n_act) finish_layer(L.act, s.act, pass.x_act, pass.n_act, Ha, p, ex);
    }
    if (pass.n_und)
        rms_norm(pass.x_und, pass.x_und, m.w().norm_und, pass.n_und, Hu, p.rms_eps, ex.pool);
    if (pass.n_act)
        rms_norm(pass.x_act, pass.x_act, m.w().norm_act, pass.n_act, Ha, p.rms_eps, ex.pool);
}

}  // namespace bh07
