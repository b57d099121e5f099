#include "session/work_estimate.h"

namespace bh07 {

namespace {
// rows x in -> out
uint64_t linear(uint64_t rows, uint64_t in, uint64_t out) {
    return 2 * rows * in * out;
}
uint64_t attention(uint64_t queries, uint64_t keys, uint64_t heads, uint64_t head_dim) {
    return 4 * queries * keys * heads * head_dim;
}
// One expert's share of one MoT layer for `rows` of its tokens attending to `keys` slots.
uint64_t expert_layer(const LlmParams &l, uint64_t rows, uint64_t width, uint64_t mlp,
                      uint64_t keys) {
    const uint64_t q = uint64_t(l.n_heads) * l.head_dim, kv = uint64_t(l.n_kv_heads) * l.head_dim;
    return linear(rows, width, q) + 2 * linear(rows, width, kv) + linear(rows, q, width) +
           3 * linear(rows, width, mlp) + attention(rows, keys, l.n_heads, l.head_dim);
}
}  // namespace

void estimate_work(const HParams &hp, uint32_t max_text_tokens, WorkEstimate *out) {
    const VitParams &v = hp.vit;
    const LlmParams &l = hp.llm;
    // Every factor is bounded by HParams::validate (BH07_MAX_*), so no product below nears 2^64.
    const uint64_t N = v.n_tokens(), P = v.n_patches(), D = v.dim;
    WorkEstimate w;
    w.flops_image = linear(P, v.patch_inputs(), D);
    w.flops_image += uint64_t(v.n_layers) * (linear(N, D, 3 * D) + attention(N, N, 1, D) +
                                             linear(N, D, D) + 2 * linear(N, D, v.mlp_dim));
    w.flops_image += linear(v.tokens_per_frame(), v.shuffled_dim(), l.und_dim) +
                     linear(v.tokens_per_frame(), l.und_dim, l.und_dim);

    const uint64_t slots = hp.sequence_slots(max_text_tokens);
    // Every slot but the state and the actions is an understanding row (text, frames, fixed runs,
    // latents).
    const uint64_t und_rows = slots - 1 - hp.chunk_len, act_rows = 1;
    const uint64_t Ha = l.act_dim, A = hp.action_dim, T = hp.chunk_len;
    w.flops_forward = linear(1, hp.state_dim, Ha) + linear(1, Ha, Ha);
    w.flops_forward +=
        uint64_t(l.n_layers) * (expert_layer(l, und_rows, l.und_dim, l.und_mlp, slots) +
                                expert_layer(l, act_rows, Ha, l.act_mlp, slots));
    w.flops_step = linear(T, A, Ha) + linear(T, 2 * Ha, Ha) + linear(T, Ha, Ha);  // encoder
    w.flops_step += uint64_t(l.n_layers) * expert_layer(l, T, Ha, l.act_mlp, slots);
    w.flops_step += linear(T, Ha, Ha) + linear(T, Ha, A);  // decoder
    // MPG: refinement_iters more passes, each step with its refinement, each pass after the
    // first prepared from the last (model/mpg.h).
    const MpgParams &g = hp.mpg;
    const uint64_t passes = 1 + (g.active() ? g.refinement_iters : 0), Hu = l.und_dim;
    w.flops_mpg_step = g.active()
                           ? linear(T, Ha, Hu) + linear(T + 1, Hu, Hu) + linear(T, Hu, Hu) +
                                 linear(T, Hu, Ha) + 4 * uint64_t(g.projections) * (T + 2) * Hu
                           : 0;
    const uint64_t prepare =
        linear(T, A, Ha) + linear(T, 2 * Ha, Ha) + linear(T, Ha, Ha) + linear(T, Ha, Hu);
    w.flops_sample = w.flops_step * hp.default_steps * passes +
                     (passes - 1) * (w.flops_mpg_step * hp.default_steps + prepare);
    *out = w;
}

}  // namespace bh07
