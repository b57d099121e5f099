#include "train/mot_block.h"

#include <algorithm>
#include <cstring>

#include "train/layers.h"

namespace bh07::train {

void MotTape::carve(Arena &a, const MotDims &d) {
    for (int i = 0; i < 2; ++i) {
        const size_t M = size_t(d.M[i]), W = size_t(d.W[i]), F = size_t(d.F[i]);
        Expert &t = e[i];
        t.h1 = carve_f(a, M * W), t.rstd1 = carve_f(a, M);
        t.qraw = carve_f(a, M * d.H * d.D), t.qrstd = carve_f(a, M * d.H);
        t.kraw = carve_f(a, M * d.Hk * d.D), t.krstd = carve_f(a, M * d.Hk);
        t.a = carve_f(a, M * d.H * d.D), t.xmid = carve_f(a, M * W), t.h2 = carve_f(a, M * W);
        t.rstd2 = carve_f(a, M);
        t.g = carve_f(a, M * F), t.u = carve_f(a, M * F);
    }
    const size_t S = size_t(d.S);
    q = carve_f(a, S * d.H * d.D), k = carve_f(a, S * d.Hk * d.D), v = carve_f(a, S * d.Hk * d.D);
    probs = carve_f(a, size_t(d.H) * d.area);
}

void MotScratch::carve(Arena &a, const MotDims &d, int threads) {
    const size_t S = size_t(d.S);
    dq = carve_f(a, S * d.H * d.D), dk = carve_f(a, S * d.Hk * d.D);
    dv = carve_f(a, S * d.Hk * d.D), dout = carve_f(a, S * d.H * d.D);
    for (int i = 0; i < 2; ++i) {
        const size_t M = size_t(d.M[i]);
        const size_t widest = std::max({size_t(d.W[i]), size_t(d.F[i]), size_t(d.H) * d.D});
        t0[i] = carve_f(a, M * widest), t1[i] = carve_f(a, M * widest);
        t2[i] = carve_f(a, M * widest), dh[i] = carve_f(a, M * d.W[i]);
    }
    dS = carve_f(a, size_t(threads) * d.max_area);
}

namespace {
// Rows of an expert to and from the packed sequence (width w per slot).
void scatter(float *seq, const float *rows, const int32_t *slot, int M, int w) {
    for (int r = 0; r < M; ++r)
        std::memcpy(seq + size_t(slot[r]) * w, rows + size_t(r) * w, sizeof(float) * size_t(w));
}
void gather(float *rows, const float *seq, const int32_t *slot, int M, int w) {
    for (int r = 0; r < M; ++r)
        std::memcpy(rows + size_t(r) * w, seq + size_t(slot[r]) * w, sizeof(float) * size_t(w));
}
void add(float *y, const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i) y[i] += x[i];
}
}  // namespace

void mot_block_forward(float *const y[2], const float *const x[2], const int32_t *const slot[2],
                       const ExpertParams p[2], const MotDims &d, const int32_t *pos,
                       const float *cos, const float *sin, const uint8_t *mask, MotTape &tape,
                       MotScratch &s, ThreadPool &pool) {
    const int qd = d.H * d.D, kd = d.Hk * d.D;
    for (int e = 0; e < 2; ++e) {
        MotTape::Expert &t = tape.e[e];
        const int M = d.M[e], W = d.W[e];
        if (M == 0) continue;
        rmsnorm_forward(t.h1.data(), t.rstd1.data(), x[e], p[e].in_norm, M, W, d.eps, pool);
        linear_forward(t.qraw.data(), t.h1.data(), p[e].q, nullptr, M, W, qd, pool);
        linear_forward(t.kraw.data(), t.h1.data(), p[e].k, nullptr, M, W, kd, pool);
        float *qn = t.a.data();  // reused as a buffer until the attention output lands
        rmsnorm_forward(qn, t.qrstd.data(), t.qraw.data(), p[e].q_norm, M * d.H, d.D, d.eps, pool);
        scatter(tape.q.data(), qn, slot[e], M, qd);
        rmsnorm_forward(qn, t.krstd.data(), t.kraw.data(), p[e].k_norm, M * d.Hk, d.D, d.eps, pool);
        scatter(tape.k.data(), qn, slot[e], M, kd);
        linear_forward(qn, t.h1.data(), p[e].v, nullptr, M, W, kd, pool);
        scatter(tape.v.data(), qn, slot[e], M, kd);
    }
    rope_forward(tape.q.data(), pos, cos, sin, d.S, d.H, d.D);
    rope_forward(tape.k.data(), pos, cos, sin, d.S, d.Hk, d.D);
    float *out = s.dout.data();  // the backward's buffer, free during the forward
    attention_forward(out, tape.probs.data(), tape.q.data(), tape.k.data(), tape.v.data(), mask,
                      d.S, d.S, d.H, d.Hk, d.D, d.blocks, pool);
    for (int e = 0; e < 2; ++e) {
        MotTape::Expert &t = tape.e[e];
        const int M = d.M[e], W = d.W[e], F = d.F[e];
        if (M == 0) continue;
        gather(t.a.data(), out, slot[e], M, qd);
        linear_forward(t.xmid.data(), t.a.data(), p[e].o, nullptr, M, qd, W, pool);
        add(t.xmid.data(), x[e], size_t(M) * W);
        rmsnorm_forward(t.h2.data(), t.rstd2.data(), t.xmid.data(), p[e].post_norm, M, W, d.eps,
                        pool);
        linear_forward(t.g.data(), t.h2.data(), p[e].gate, nullptr, M, W, F, pool);
        linear_forward(t.u.data(), t.h2.data(), p[e].up, nullptr, M, W, F, pool);
        float *act = s.t0[e].data();
        swiglu_forward(act, t.g.data(), t.u.data(), size_t(M) * F);
        linear_forward(y[e], act, p[e].down, nullptr, M, F, W, pool);
        add(y[e], t.xmid.data(), size_t(M) * W);
    }
}

void mot_block_backward(float *const dx[2], const float *const dy[2], const float *const x[2],
                        const int32_t *const slot[2], const ExpertParams p[2],
                        const ExpertGrads g[2], const MotDims &d, const int32_t *pos,
                        const float *cos, const float *sin, MotTape &tape, MotScratch &s,
                        ThreadPool &pool) {
    const int qd = d.H * d.D, kd = d.Hk * d.D;
    std::fill(s.dout.data(), s.dout.data() + size_t(d.S) * qd, 0.0f);
    for (int e = 0; e < 2; ++e) {  // MLP and output projection, back to the attention output
        MotTape::Expert &t = tape.e[e];
        const int M = d.M[e], W = d.W[e], F = d.F[e];
        if (M == 0) continue;
        float *dact = s.t0[e].data(), *dg = s.t1[e].data(), *du = s.t2[e].data();
        float *dxmid = dx[e];  // the residual carries dy; the MLP branch adds to it
        std::memcpy(dxmid, dy[e], sizeof(float) * size_t(M) * W);
        float *act = dg;  // recomputed, needed only by the next product
        swiglu_forward(act, t.g.data(), t.u.data(), size_t(M) * F);
        linear_backward(dact, g[e].down, nullptr, dy[e], act, p[e].down, M, F, W, pool);
        swiglu_backward(dg, du, dact, t.g.data(), t.u.data(), size_t(M) * F);
        float *dh2 = s.dh[e].data();
        linear_backward(dh2, g[e].gate, nullptr, dg, t.h2.data(), p[e].gate, M, W, F, pool);
        linear_backward(s.t0[e].data(), g[e].up, nullptr, du, t.h2.data(), p[e].up, M, W, F, pool);
        add(dh2, s.t0[e].data(), size_t(M) * W);
        rmsnorm_backward(s.t0[e].data(), g[e].post_norm, dh2, t.xmid.data(), p[e].post_norm,
                         t.rstd2.data(), M, W, pool);
        add(dxmid, s.t0[e].data(), size_t(M) * W);
        // x' = x + a Wo^T: the residual passes dxmid to dx unchanged (dx holds it already).
        linear_backward(s.t1[e].data(), g[e].o, nullptr, dxmid, t.a.data(), p[e].o, M, qd, W, pool);
        scatter(s.dout.data(), s.t1[e].data(), slot[e], M, qd);
    }
    attention_backward(s.dq.data(), s.dk.data(), s.dv.data(), s.dout.data(), tape.probs.data(),
                       tape.q.data(), tape.k.data(), tape.v.data(), d.S, d.S, d.H, d.Hk, d.D,
                       d.blocks, s.dS.data(), pool);
    rope_backward(s.dq.data(), pos, cos, sin, d.S, d.H, d.D);
    rope_backward(s.dk.data(), pos, cos, sin, d.S, d.Hk, d.D);
    for (int e = 0; e < 2; ++e) {  // QK-norm, projections, input norm
        MotTape::Expert &t = tape.e[e];
        const int M = d.M[e], W = d.W[e];
        if (M == 0) continue;
        float *dh1 = s.dh[e].data(), *tmp = s.t0[e].data(), *dn = s.t1[e].data(),
              *draw = s.t2[e].data();
        gather(dn, s.dq.data(), slot[e], M, qd);
        rmsnorm_backward(draw, g[e].q_norm, dn, t.qraw.data(), p[e].q_norm, t.qrstd.data(), M * d.H,
                         d.D, pool);
        linear_backward(dh1, g[e].q, nullptr, draw, t.h1.data(), p[e].q, M, W, qd, pool);
        gather(dn, s.dk.data(), slot[e], M, kd);
        rmsnorm_backward(draw, g[e].k_norm, dn, t.kraw.data(), p[e].k_norm, t.krstd.data(),
                         M * d.Hk, d.D, pool);
        linear_backward(tmp, g[e].k, nullptr, draw, t.h1.data(), p[e].k, M, W, kd, pool);
        add(dh1, tmp, size_t(M) * W);
        gather(dn, s.dv.data(), slot[e], M, kd);
        linear_backward(tmp, g[e].v, nullptr, dn, t.h1.data(), p[e].v, M, W, kd, pool);
        add(dh1, tmp, size_t(M) * W);
        rmsnorm_backward(tmp, g[e].in_norm, dh1, x[e], p[e].in_norm, t.rstd1.data(), M, W, pool);
        add(dx[e], tmp, size_t(M) * W);
    }
}

}  // namespace bh07::train
