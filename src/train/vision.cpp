#include "train/vision.h"

#include <cstring>

#include "core/rope3d.h"
#include "core/thread_pool.h"
#include "train/layers.h"

namespace bh07::train {

namespace {
// Calls f(patch element, frame, image element) for every pixel of a tubelet of t frames: patch
// row (py, px), column (c, frame, ky, kx), the conv weight's flattening order; frames [3, S, S].
template <class Fn>
void patch_map(int S, int p, int t, Fn f) {
    const int g = S / p;
    for (int py = 0; py < g; ++py)
        for (int px = 0; px < g; ++px)
            for (int c = 0; c < 3; ++c)
                for (int fr = 0; fr < t; ++fr)
                    for (int ky = 0; ky < p; ++ky)
                        for (int kx = 0; kx < p; ++kx)
                            f(((size_t(py * g + px) * 3 + c) * t + fr) * p * p + ky * p + kx, fr,
                              size_t(c) * S * S + size_t(py * p + ky) * S + px * p + kx);
}
void rotate(Buf &x, const VisionDims &d, const VisionScratch &s, bool inverse, ThreadPool &pool) {
    const int hd = d.D / d.heads;
    pool.parallel_for(d.N(), [&](int i, int) {
        rope3d_rotate(x.data(), size_t(d.D), i, i + 1, d.heads, hd, d.axis_dims(),
                      s.rope_cos.data(), s.rope_sin.data(), inverse);
    });
}
// y += (scale ? scale[c] : 1) * x[r, c]
void scaled_add(float *y, const float *scale, const float *x, int rows, int D) {
    for (int r = 0; r < rows; ++r)
        for (int c = 0; c < D; ++c)
            y[size_t(r) * D + c] += (scale ? scale[c] : 1.0f) * x[size_t(r) * D + c];
}
// Pixel shuffle (InternVL, s = 2): token (a, b) takes channel block (dr*2 + dc) from patch
// (2a + dr, 2b + dc). back: the same map, gradients scattered the other way.
void shuffle(float *out, float *grid, int g, int D, bool back) {
    const int g2 = g / 2, SD = 4 * D;
    for (int a = 0; a < g2; ++a)
        for (int b = 0; b < g2; ++b)
            for (int dr = 0; dr < 2; ++dr)
                for (int dc = 0; dc < 2; ++dc) {
                    float *o = out + size_t(a * g2 + b) * SD + size_t(dr * 2 + dc) * D;
                    float *in = grid + size_t((2 * a + dr) * g + 2 * b + dc) * D;
                    if (back)
                        std::memcpy(in, o, sizeof(float) * size_t(D));
                    else
                        std::memcpy(o, in, sizeof(float) * size_t(D));
                }
}
void add(float *y, const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i) y[i] += x[i];
}
}  // namespace

void VisionTape::carve(Arena &a, const VisionDims &d) {
    const size_t P = size_t(d.P()), N = size_t(d.N()), D = size_t(d.D), F = size_t(d.F);
    const size_t T = size_t(d.T()), SD = 4 * D, pp = size_t(d.pp());
    patches = carve_f(a, P * pp), x = carve_f(a, N * D);
    if (d.vjepa) xf = carve_f(a, N * D), fmean = carve_f(a, N), frstd = carve_f(a, N);
    layers.resize(size_t(d.layers));  // at plan time: the tapes are made before step 1
    for (Layer &L : layers) {
        L.x = carve_f(a, N * D), L.h1 = carve_f(a, N * D), L.mean1 = carve_f(a, N);
        L.rstd1 = carve_f(a, N), L.q = carve_f(a, N * D), L.k = carve_f(a, N * D);
        L.v = carve_f(a, N * D), L.probs = carve_f(a, size_t(d.heads) * N * N);
        L.att = carve_f(a, N * D), L.proj = carve_f(a, N * D), L.x1 = carve_f(a, N * D);
        L.h2 = carve_f(a, N * D), L.mean2 = carve_f(a, N), L.rstd2 = carve_f(a, N);
        L.f1 = carve_f(a, N * F), L.f2 = carve_f(a, N * D);
    }
    shuffled = carve_f(a, T * SD), sn = carve_f(a, T * SD), smean = carve_f(a, T);
    srstd = carve_f(a, T), c1 = carve_f(a, T * d.Hu), c1g = carve_f(a, T * d.Hu);
}

void VisionScratch::carve(Arena &a, const VisionDims &d, int threads) {
    const size_t P = size_t(d.P()), N = size_t(d.N()), D = size_t(d.D), F = size_t(d.F);
    const size_t T = size_t(d.T()), SD = 4 * D, pp = size_t(d.pp());
    if (d.vjepa) {
        rope_cos = carve_f(a, rope3d_table_floats(d.N(), d.axis_dims()));
        rope_sin = carve_f(a, rope3d_table_floats(d.N(), d.axis_dims()));
        if (rope_cos.data())
            rope3d_tables(d.g(), d.N(), d.axis_dims(), d.rope_grid, d.rope_theta, rope_cos.data(),
                          rope_sin.data());
    }
    qkv = carve_f(a, N * 3 * D), dc1g = carve_f(a, T * d.Hu), dc1 = carve_f(a, T * d.Hu);
    dsn = carve_f(a, T * SD), dsh = carve_f(a, T * SD);
    for (Buf *b : {&dx, &dx1, &tmp, &df2, &dpart, &datt, &dq, &dk, &dv}) *b = carve_f(a, N * D);
    df1g = carve_f(a, N * F), df1 = carve_f(a, N * F), dqkv = carve_f(a, N * 3 * D);
    dpatch = carve_f(a, P * pp), dS = carve_f(a, size_t(threads) * N * N);
}

void vision_forward(float *out, const float *const *frames, const VisionParams &w,
                    const VisionDims &d, VisionTape &t, VisionScratch &s, ThreadPool &pool) {
    const int P = d.P(), N = d.N(), D = d.D, F = d.F, pp = d.pp(), c0 = d.cls();
    patch_map(d.S, d.p, d.t, [&](size_t r, int f, size_t i) { t.patches[r] = frames[f][i]; });
    linear_forward(t.x.data() + size_t(c0) * D, t.patches.data(), w.patch_w, w.patch_b, P, pp, D,
                   pool);
    if (w.cls) std::memcpy(t.x.data(), w.cls, sizeof(float) * size_t(D));
    if (w.pos) add(t.x.data(), w.pos, size_t(N) * D);
    if (w.modality)
        for (int r = 0; r < N; ++r) add(t.x.data() + size_t(r) * D, w.modality, size_t(D));
    const int hd = D / d.heads;
    float *qkv = s.qkv.data();
    const size_t ND = size_t(N) * D;
    for (int l = 0; l < d.layers; ++l) {
        VisionTape::Layer &L = t.layers[size_t(l)];
        const VitLayerParams &p = w.layers[size_t(l)];
        std::memcpy(L.x.data(), t.x.data(), sizeof(float) * ND);
        layernorm_forward(L.h1.data(), L.mean1.data(), L.rstd1.data(), L.x.data(), p.n1w, p.n1b, N,
                          D, d.ln_eps, pool);
        linear_forward(qkv, L.h1.data(), p.qkvw, p.qkvb, N, D, 3 * D, pool);
        for (int r = 0; r < N; ++r)
            for (int j = 0; j < 3; ++j)
                std::memcpy((j == 0   ? L.q
                             : j == 1 ? L.k
                                      : L.v)
                                    .data() +
                                size_t(r) * D,
                            qkv + size_t(r) * 3 * D + size_t(j) * D, sizeof(float) * D);
        if (d.vjepa) rotate(L.q, d, s, false, pool), rotate(L.k, d, s, false, pool);
        attention_forward(L.att.data(), L.probs.data(), L.q.data(), L.k.data(), L.v.data(), nullptr,
                          N, N, d.heads, d.heads, hd, AttnBlocks(), pool);
        linear_forward(L.proj.data(), L.att.data(), p.projw, p.projb, N, D, D, pool);
        std::memcpy(L.x1.data(), L.x.data(), sizeof(float) * ND);
        scaled_add(L.x1.data(), p.ls1, L.proj.data(), N, D);
        layernorm_forward(L.h2.data(), L.mean2.data(), L.rstd2.data(), L.x1.data(), p.n2w, p.n2b, N,
                          D, d.ln_eps, pool);
        linear_forward(L.f1.data(), L.h2.data(), p.fc1w, p.fc1b, N, D, F, pool);
        float *f1g = s.df1.data();  // GELU(f1) is recomputed by the backward, not kept
        gelu_forward(f1g, L.f1.data(), size_t(N) * F);
        linear_forward(L.f2.data(), f1g, p.fc2w, p.fc2b, N, F, D, pool);
        std::memcpy(t.x.data(), L.x1.data(), sizeof(float) * ND);
        scaled_add(t.x.data(), p.ls2, L.f2.data(), N, D);
    }
    if (w.fn_w) {
        std::memcpy(t.xf.data(), t.x.data(), sizeof(float) * ND);
        layernorm_forward(t.x.data(), t.fmean.data(), t.frstd.data(), t.xf.data(), w.fn_w, w.fn_b,
                          N, D, d.ln_eps, pool);
    }
    const int T = d.T(), SD = 4 * D;
    shuffle(t.shuffled.data(), t.x.data() + size_t(c0) * D, d.g(), D, false);
    layernorm_forward(t.sn.data(), t.smean.data(), t.srstd.data(), t.shuffled.data(), w.cln_w,
                      w.cln_b, T, SD, d.conn_eps, pool);
    linear_forward(t.c1.data(), t.sn.data(), w.c1w, w.c1b, T, SD, d.Hu, pool);
    gelu_forward(t.c1g.data(), t.c1.data(), size_t(T) * d.Hu);
    linear_forward(out, t.c1g.data(), w.c2w, w.c2b, T, d.Hu, d.Hu, pool);
}

void vision_backward(float *dframes, const float *dout, const VisionParams &w, const VisionGrads &g,
                     const VisionDims &d, VisionTape &t, VisionScratch &s, ThreadPool &pool) {
    const int P = d.P(), N = d.N(), D = d.D, F = d.F, T = d.T(), SD = 4 * D, pp = d.pp();
    const int c0 = d.cls();
    const int hd = D / d.heads;
    const size_t ND = size_t(N) * D, NF = size_t(N) * F;
    Buf &dc1g = s.dc1g, &dc1 = s.dc1, &dsn = s.dsn, &dsh = s.dsh, &dx = s.dx, &dx1 = s.dx1;
    Buf &tmp = s.tmp, &df2 = s.df2, &df1g = s.df1g, &df1 = s.df1, &datt = s.datt, &dq = s.dq;
    Buf &dk = s.dk, &dv = s.dv, &dqkv = s.dqkv, &dpart = s.dpart;
    linear_backward(dc1g.data(), g.c2w, g.c2b, dout, t.c1g.data(), w.c2w, T, d.Hu, d.Hu, pool);
    gelu_backward(dc1.data(), dc1g.data(), t.c1.data(), size_t(T) * d.Hu);
    linear_backward(dsn.data(), g.c1w, g.c1b, dc1.data(), t.sn.data(), w.c1w, T, SD, d.Hu, pool);
    layernorm_backward(dsh.data(), g.cln_w, g.cln_b, dsn.data(), t.shuffled.data(), w.cln_w,
                       t.smean.data(), t.srstd.data(), T, SD, pool);
    std::fill(dx.data(), dx.data() + ND, 0.0f);  // the CLS row gets no gradient from the output
    shuffle(dsh.data(), dx.data() + size_t(c0) * D, d.g(), D, true);
    if (w.fn_w) {
        layernorm_backward(dpart.data(), g.fn_w, g.fn_b, dx.data(), t.xf.data(), w.fn_w,
                           t.fmean.data(), t.frstd.data(), N, D, pool);
        std::memcpy(dx.data(), dpart.data(), sizeof(float) * ND);
    }

    for (int l = d.layers - 1; l >= 0; --l) {
        VisionTape::Layer &L = t.layers[size_t(l)];
        const VitLayerParams &p = w.layers[size_t(l)];
        const VitLayerGrads &q = g.layers[size_t(l)];
        // y = x1 + ls2 * f2
        std::memcpy(dx1.data(), dx.data(), sizeof(float) * ND);
        for (int r = 0; r < N; ++r)
            for (int c = 0; c < D; ++c) {
                const size_t i = size_t(r) * D + c;
                if (q.ls2) q.ls2[c] += dx[i] * L.f2[i];
                df2[i] = p.ls2 ? dx[i] * p.ls2[c] : dx[i];
            }
        gelu_forward(df1.data(), L.f1.data(), NF);  // GELU(f1) again, for fc2's weight gradient
        linear_backward(df1g.data(), q.fc2w, q.fc2b, df2.data(), df1.data(), p.fc2w, N, F, D, pool);
        gelu_backward(df1.data(), df1g.data(), L.f1.data(), NF);
        linear_backward(tmp.data(), q.fc1w, q.fc1b, df1.data(), L.h2.data(), p.fc1w, N, D, F, pool);
        Buf &dh2 = tmp;
        layernorm_backward(dpart.data(), q.n2w, q.n2b, dh2.data(), L.x1.data(), p.n2w,
                           L.mean2.data(), L.rstd2.data(), N, D, pool);
        add(dx1.data(), dpart.data(), ND);
        // x1 = x + ls1 * proj
        std::memcpy(dx.data(), dx1.data(), sizeof(float) * ND);
        for (int r = 0; r < N; ++r)
            for (int c = 0; c < D; ++c) {
                const size_t i = size_t(r) * D + c;
                if (q.ls1) q.ls1[c] += dx1[i] * L.proj[i];
                df2[i] = p.ls1 ? dx1[i] * p.ls1[c] : dx1[i];  // d proj
            }
        linear_backward(datt.data(), q.projw, q.projb, df2.data(), L.att.data(), p.projw, N, D, D,
                        pool);
        attention_backward(dq.data(), dk.data(), dv.data(), datt.data(), L.probs.data(), L.q.data(),
                           L.k.data(), L.v.data(), N, N, d.heads, d.heads, hd, AttnBlocks(),
                           s.dS.data(), pool);
        if (d.vjepa) rotate(dq, d, s, true, pool), rotate(dk, d, s, true, pool);
        for (int r = 0; r < N; ++r)
            for (int j = 0; j < 3; ++j) {
                std::memcpy(dqkv.data() + size_t(r) * 3 * D + size_t(j) * D,
                            (j == 0   ? dq
                             : j == 1 ? dk
                                      : dv)
                                    .data() +
                                size_t(r) * D,
                            sizeof(float) * D);
            }
        linear_backward(tmp.data(), q.qkvw, q.qkvb, dqkv.data(), L.h1.data(), p.qkvw, N, D, 3 * D,
                        pool);
        layernorm_backward(dpart.data(), q.n1w, q.n1b, tmp.data(), L.x.data(), p.n1w,
                           L.mean1.data(), L.rstd1.data(), N, D, pool);
        add(dx.data(), dpart.data(), ND);
    }
    // x0 = [cls; patches W^T + b] + pos (InternViT) | patches W^T + b + modality (V-JEPA)
    if (g.pos) add(g.pos, dx.data(), ND);
    if (g.cls) add(g.cls, dx.data(), size_t(D));
    if (g.modality)
        for (int r = 0; r < N; ++r) add(g.modality, dx.data() + size_t(r) * D, size_t(D));
    Buf &dpatch = s.dpatch;
    linear_backward(dframes ? dpatch.data() : nullptr, g.patch_w, g.patch_b,
                    dx.data() + size_t(c0) * D, t.patches.data(), w.patch_w, P, pp, D, pool);
    if (dframes) {
        const size_t frame = size_t(3) * d.S * d.S;
        std::memset(dframes, 0, sizeof(float) * frame * size_t(d.t));
        patch_map(d.S, d.p, d.t,
                  [&](size_t r, int f, size_t i) { dframes[size_t(f) * frame + i] += dpatch[r]; });
    }
}

}  // namespace bh07::train
