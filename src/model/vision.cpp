#include "model/vision.h"

#include <cstring>

#include "core/attention.h"
#include "core/gemm.h"
#include "core/ops.h"
#include "core/rope3d.h"
#include "core/thread_pool.h"

namespace bh07 {

void VisionScratch::plan(Arena &arena, const HParams &hp, int n_threads, int step) {
    const VitParams &v = hp.vit;
    const size_t N = v.n_tokens(), D = v.dim, P = v.n_patches();
    auto take = [&](size_t n) { return arena.take_scratch<float>(n, step, step); };
    if (v.position_embedding == "rope3d") {  // filled once: they outlive every push
        const int r = int(v.rope_axis_dims());
        rope_cos = arena.take<float>(rope3d_table_floats(int(P), r));
        rope_sin = arena.take<float>(rope3d_table_floats(int(P), r));
        if (rope_cos && rope_sin)
            rope3d_tables(int(v.grid()), int(P), r, int(v.rope_grid), v.rope_theta, rope_cos,
                          rope_sin);
    }
    image = take(3 * size_t(v.image_size) * v.image_size);
    patches = take(P * v.patch_inputs());
    x = take(N * D);
    h = take(N * D);
    qkv = take(N * 3 * D);
    att = take(N * D);
    mlp = take(N * v.mlp_dim);
    shuffled = take(P * D);
    conn = take(size_t(v.tokens_per_frame()) * hp.llm.und_dim);
    attn_scratch_per_thread = attention_scratch_floats(int(N));
    attn_scratch = take(attn_scratch_per_thread * size_t(n_threads));
}

const float *vision_last_hidden(const VisionScratch &s, const HParams &hp) {
    return s.x + (hp.vit.use_cls ? hp.vit.dim : 0);
}

void encode_tubelet(const Model &m, VisionScratch &s, const float *const *frames, float *out,
                    Exec &ex) {
    const HParams &hp = m.hp();
    const VitParams &v = hp.vit;
    const ModelWeights &w = m.w();
    const int S = int(v.image_size), p = int(v.patch_size), g = int(v.grid());
    const int D = int(v.dim), N = int(v.n_tokens()), P = int(v.n_patches());
    const int cls = v.use_cls ? 1 : 0, t = int(v.tubelet);

    // Patchify: row (py, px), column (c, frame, ky, kx) — the conv weight's flattening order.
    for (int py = 0; py < g; ++py)
        for (int px = 0; px < g; ++px) {
            float *row = s.patches + size_t(py * g + px) * v.patch_inputs();
            for (int c = 0; c < 3; ++c)
                for (int f = 0; f < t; ++f)
                    for (int ky = 0; ky < p; ++ky)
                        std::memcpy(
                            row + ((c * t + f) * p + ky) * p,
                            frames[f] + size_t(c) * S * S + size_t(py * p + ky) * S + px * p,
                            sizeof(float) * p);
        }
    matmul(s.x + size_t(cls) * D, s.patches, w.patch.w, w.patch.b, P, ex);
    if (cls) std::memcpy(s.x, w.cls, sizeof(float) * D);
    if (w.pos) add_inplace(s.x, w.pos, size_t(N) * D);
    if (w.modality)
        for (int i = 0; i < N; ++i) add_inplace(s.x + size_t(i) * D, w.modality, size_t(D));

    const int F = int(v.mlp_dim);
    for (const VitLayer &l : w.vit) {
        layer_norm(s.h, s.x, l.norm1_w, l.norm1_b, N, D, v.ln_eps, ex.pool);
        matmul(s.qkv, s.h, l.qkv.w, l.qkv.b, N, ex);
        if (s.rope_cos)  // q and k, each token's rows independent
            ex.pool.parallel_for(N, [&](int i, int) {
                for (int part = 0; part < 2; ++part)
                    rope3d_rotate(s.qkv + size_t(part) * D, size_t(3) * D, i, i + 1, int(v.n_heads),
                                  D / int(v.n_heads), int(v.rope_axis_dims()), s.rope_cos,
                                  s.rope_sin, false);
            });
        dense_attention(s.att, s.qkv, N, int(v.n_heads), D / int(v.n_heads), s.attn_scratch,
                        s.attn_scratch_per_thread, ex.pool);
        matmul(s.h, s.att, l.proj.w, l.proj.b, N, ex);
        if (l.ls1)
            scale_add_inplace(s.x, l.ls1, s.h, N, D);
        else
            add_inplace(s.x, s.h, size_t(N) * D);
        layer_norm(s.h, s.x, l.norm2_w, l.norm2_b, N, D, v.ln_eps, ex.pool);
        matmul(s.mlp, s.h, l.fc1.w, l.fc1.b, N, ex);
        gelu_inplace(s.mlp, size_t(N) * F, ex.pool);
        matmul(s.h, s.mlp, l.fc2.w, l.fc2.b, N, ex);
        if (l.ls2)
            scale_add_inplace(s.x, l.ls2, s.h, N, D);
        else
            add_inplace(s.x, s.h, size_t(N) * D);
    }

    if (w.final_norm_w)
        layer_norm(s.x, s.x, w.final_norm_w, w.final_norm_b, N, D, v.ln_eps, ex.pool);

    // Pixel shuffle (InternVL): token (a, b) of the s-times smaller grid takes channel block
    // (dr * s + dc) from patch (s*a + dr, s*b + dc).
    const float *grid = s.x + size_t(cls) * D;
    const int sh = int(v.shuffle), g2 = g / sh, SD = D * sh * sh;
    for (int a = 0; a < g2; ++a)
        for (int b = 0; b < g2; ++b)
            for (int dr = 0; dr < sh; ++dr)
                for (int dc = 0; dc < sh; ++dc)
                    std::memcpy(s.shuffled + size_t(a * g2 + b) * SD + size_t(dr * sh + dc) * D,
                                grid + size_t((sh * a + dr) * g + sh * b + dc) * D,
                                sizeof(float) * D);

    const int T = g2 * g2, Hu = int(hp.llm.und_dim);
    layer_norm(s.shuffled, s.shuffled, w.conn_ln_w, w.conn_ln_b, T, SD, hp.llm.connector_ln_eps,
               ex.pool);
    matmul(s.conn, s.shuffled, w.conn1.w, w.conn1.b, T, ex);
    gelu_inplace(s.conn, size_t(T) * Hu, ex.pool);
    matmul(out, s.conn, w.conn2.w, w.conn2.b, T, ex);
}

}  // namespace bh07
