#include "train/resampler.h"

#include <algorithm>
#include <cstring>

#include "train/layers.h"

namespace bh07::train {

namespace {
void add(float *y, const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i) y[i] += x[i];
}
// Columns [c0, c0 + w) of rows [rows, stride] <-> a packed [rows, w] block.
void take_cols(float *dst, const float *src, int rows, int stride, int c0, int w) {
    for (int r = 0; r < rows; ++r)
        std::memcpy(dst + size_t(r) * w, src + size_t(r) * stride + c0, sizeof(float) * size_t(w));
}
void put_cols(float *dst, const float *src, int rows, int stride, int c0, int w) {
    for (int r = 0; r < rows; ++r)
        std::memcpy(dst + size_t(r) * stride + c0, src + size_t(r) * w, sizeof(float) * size_t(w));
}
}  // namespace

void ResamplerTape::carve(Arena &a, const ResamplerDims &d) {
    const size_t K = size_t(d.K), Nf = size_t(d.Nf), Hu = size_t(d.Hu), h = size_t(d.heads);
    const size_t Fr = size_t(d.Fr);
    f = carve_f(a, Nf * Hu);
    blocks.resize(size_t(d.blocks));  // at plan time
    for (Block &B : blocks) {
        B.z0 = carve_f(a, K * Hu), B.lq = carve_f(a, K * Hu), B.lq_mean = carve_f(a, K);
        B.lq_rstd = carve_f(a, K), B.lkv = carve_f(a, Nf * Hu), B.lkv_mean = carve_f(a, Nf);
        B.lkv_rstd = carve_f(a, Nf), B.q = carve_f(a, K * Hu), B.k = carve_f(a, Nf * Hu);
        B.v = carve_f(a, Nf * Hu), B.xprobs = carve_f(a, h * K * Nf), B.xatt = carve_f(a, K * Hu);
        B.z1 = carve_f(a, K * Hu), B.ls = carve_f(a, K * Hu), B.ls_mean = carve_f(a, K);
        B.ls_rstd = carve_f(a, K), B.sq = carve_f(a, K * Hu), B.sk = carve_f(a, K * Hu);
        B.sv = carve_f(a, K * Hu), B.sprobs = carve_f(a, h * K * K), B.satt = carve_f(a, K * Hu);
        B.z2 = carve_f(a, K * Hu), B.lm = carve_f(a, K * Hu), B.lm_mean = carve_f(a, K);
        B.lm_rstd = carve_f(a, K), B.f1 = carve_f(a, K * Fr), B.f1g = carve_f(a, K * Fr);
    }
    z = carve_f(a, K * Hu), out_mean = carve_f(a, K), out_rstd = carve_f(a, K);
}

void ResamplerScratch::carve(Arena &a, const ResamplerDims &d, int threads) {
    const size_t K = size_t(d.K), Nf = size_t(d.Nf), Hu = size_t(d.Hu), Fr = size_t(d.Fr);
    qkv = carve_f(a, K * 3 * Hu), dqkv = carve_f(a, K * 3 * Hu);
    for (Buf *b : {&dz, &tmp, &t2, &dq, &dk, &dv}) *b = carve_f(a, K * Hu);
    df1g = carve_f(a, K * Fr), df1 = carve_f(a, K * Fr);
    for (Buf *b : {&dxk, &dxv, &dlkv, &t3}) *b = carve_f(a, Nf * Hu);
    dS = carve_f(a, size_t(threads) * K * std::max(K, Nf));
}

void resampler_forward(float *Z, const float *future, const ResamplerParams &p,
                       const ResamplerDims &d, ResamplerTape &t, ResamplerScratch &s,
                       ThreadPool &pool) {
    const int K = d.K, Nf = d.Nf, Hu = d.Hu, h = d.heads, hd = Hu / h, Fr = d.Fr;
    const size_t KH = size_t(K) * Hu;
    std::memcpy(t.f.data(), future, sizeof(float) * size_t(Nf) * Hu);
    std::memcpy(t.z.data(), p.queries, sizeof(float) * KH);
    float *qkv = s.qkv.data(), *tmp = s.tmp.data();
    for (int b = 0; b < d.blocks; ++b) {
        ResamplerTape::Block &B = t.blocks[size_t(b)];
        const ResamplerBlockParams &w = p.blocks[size_t(b)];
        std::memcpy(B.z0.data(), t.z.data(), sizeof(float) * KH);
        // cross-attention
        layernorm_forward(B.lq.data(), B.lq_mean.data(), B.lq_rstd.data(), B.z0.data(), w.lnq_w,
                          w.lnq_b, K, Hu, d.eps, pool);
        const Buf &lkv = B.lkv;
        layernorm_forward(lkv.data(), B.lkv_mean.data(), B.lkv_rstd.data(), future, w.lnkv_w,
                          w.lnkv_b, Nf, Hu, d.eps, pool);
        linear_forward(B.q.data(), B.lq.data(), w.xq_w, w.xq_b, K, Hu, Hu, pool);
        linear_forward(B.k.data(), lkv.data(), w.xk_w, w.xk_b, Nf, Hu, Hu, pool);
        linear_forward(B.v.data(), lkv.data(), w.xv_w, w.xv_b, Nf, Hu, Hu, pool);
        attention_forward(B.xatt.data(), B.xprobs.data(), B.q.data(), B.k.data(), B.v.data(),
                          nullptr, K, Nf, h, h, hd, AttnBlocks(), pool);
        linear_forward(tmp, B.xatt.data(), w.xo_w, w.xo_b, K, Hu, Hu, pool);
        std::memcpy(B.z1.data(), B.z0.data(), sizeof(float) * KH);
        add(B.z1.data(), tmp, KH);
        // self-attention
        layernorm_forward(B.ls.data(), B.ls_mean.data(), B.ls_rstd.data(), B.z1.data(), w.lns_w,
                          w.lns_b, K, Hu, d.eps, pool);
        linear_forward(qkv, B.ls.data(), w.sqkv_w, w.sqkv_b, K, Hu, 3 * Hu, pool);
        take_cols(B.sq.data(), qkv, K, 3 * Hu, 0, Hu);
        take_cols(B.sk.data(), qkv, K, 3 * Hu, Hu, Hu);
        take_cols(B.sv.data(), qkv, K, 3 * Hu, 2 * Hu, Hu);
        attention_forward(B.satt.data(), B.sprobs.data(), B.sq.data(), B.sk.data(), B.sv.data(),
                          nullptr, K, K, h, h, hd, AttnBlocks(), pool);
        linear_forward(tmp, B.satt.data(), w.so_w, w.so_b, K, Hu, Hu, pool);
        std::memcpy(B.z2.data(), B.z1.data(), sizeof(float) * KH);
        add(B.z2.data(), tmp, KH);
        // MLP
        layernorm_forward(B.lm.data(), B.lm_mean.data(), B.lm_rstd.data(), B.z2.data(), w.lnm_w,
                          w.lnm_b, K, Hu, d.eps, pool);
        linear_forward(B.f1.data(), B.lm.data(), w.fc1_w, w.fc1_b, K, Hu, Fr, pool);
        gelu_forward(B.f1g.data(), B.f1.data(), size_t(K) * Fr);
        linear_forward(tmp, B.f1g.data(), w.fc2_w, w.fc2_b, K, Fr, Hu, pool);
        std::memcpy(t.z.data(), B.z2.data(), sizeof(float) * KH);
        add(t.z.data(), tmp, KH);
    }
    layernorm_forward(Z, t.out_mean.data(), t.out_rstd.data(), t.z.data(), p.lno_w, p.lno_b, K, Hu,
                      d.eps, pool);
}

void resampler_backward(float *dfuture, const float *dZ, const ResamplerParams &p,
                        const ResamplerGrads &g, const ResamplerDims &d, ResamplerTape &t,
                        ResamplerScratch &s, ThreadPool &pool) {
    const int K = d.K, Nf = d.Nf, Hu = d.Hu, h = d.heads, hd = Hu / h, Fr = d.Fr;
    const size_t KH = size_t(K) * Hu, NH = size_t(Nf) * Hu;
    Buf &dz = s.dz, &tmp = s.tmp, &t2 = s.t2, &df1g = s.df1g, &df1 = s.df1, &dqkv = s.dqkv;
    Buf &dq = s.dq, &dk = s.dk, &dv = s.dv, &dxk = s.dxk, &dxv = s.dxv, &dlkv = s.dlkv, &t3 = s.t3;
    if (dfuture) std::memset(dfuture, 0, sizeof(float) * size_t(Nf) * Hu);
    layernorm_backward(dz.data(), g.lno_w, g.lno_b, dZ, t.z.data(), p.lno_w, t.out_mean.data(),
                       t.out_rstd.data(), K, Hu, pool);
    for (int b = d.blocks - 1; b >= 0; --b) {
        ResamplerTape::Block &B = t.blocks[size_t(b)];
        const ResamplerBlockParams &w = p.blocks[size_t(b)];
        const ResamplerBlockGrads &q = g.blocks[size_t(b)];
        // MLP: z = z2 + fc2(gelu(fc1(LN_m z2)))
        linear_backward(df1g.data(), q.fc2_w, q.fc2_b, dz.data(), B.f1g.data(), w.fc2_w, K, Fr, Hu,
                        pool);
        gelu_backward(df1.data(), df1g.data(), B.f1.data(), size_t(K) * Fr);
        linear_backward(tmp.data(), q.fc1_w, q.fc1_b, df1.data(), B.lm.data(), w.fc1_w, K, Hu, Fr,
                        pool);
        layernorm_backward(t2.data(), q.lnm_w, q.lnm_b, tmp.data(), B.z2.data(), w.lnm_w,
                           B.lm_mean.data(), B.lm_rstd.data(), K, Hu, pool);
        add(dz.data(), t2.data(), KH);
        // self-attention: z2 = z1 + So(SelfAttn(Sqkv LN_s z1))
        linear_backward(tmp.data(), q.so_w, q.so_b, dz.data(), B.satt.data(), w.so_w, K, Hu, Hu,
                        pool);
        attention_backward(dq.data(), dk.data(), dv.data(), tmp.data(), B.sprobs.data(),
                           B.sq.data(), B.sk.data(), B.sv.data(), K, K, h, h, hd, AttnBlocks(),
                           s.dS.data(), pool);
        put_cols(dqkv.data(), dq.data(), K, 3 * Hu, 0, Hu);
        put_cols(dqkv.data(), dk.data(), K, 3 * Hu, Hu, Hu);
        put_cols(dqkv.data(), dv.data(), K, 3 * Hu, 2 * Hu, Hu);
        linear_backward(tmp.data(), q.sqkv_w, q.sqkv_b, dqkv.data(), B.ls.data(), w.sqkv_w, K, Hu,
                        3 * Hu, pool);
        layernorm_backward(t2.data(), q.lns_w, q.lns_b, tmp.data(), B.z1.data(), w.lns_w,
                           B.ls_mean.data(), B.ls_rstd.data(), K, Hu, pool);
        add(dz.data(), t2.data(), KH);
        // cross-attention: z1 = z0 + Wo(CrossAttn(Wq LN_q z0, Wk LN_kv f, Wv LN_kv f))
        linear_backward(tmp.data(), q.xo_w, q.xo_b, dz.data(), B.xatt.data(), w.xo_w, K, Hu, Hu,
                        pool);
        attention_backward(dq.data(), dxk.data(), dxv.data(), tmp.data(), B.xprobs.data(),
                           B.q.data(), B.k.data(), B.v.data(), K, Nf, h, h, hd, AttnBlocks(),
                           s.dS.data(), pool);
        linear_backward(tmp.data(), q.xq_w, q.xq_b, dq.data(), B.lq.data(), w.xq_w, K, Hu, Hu,
                        pool);
        layernorm_backward(t2.data(), q.lnq_w, q.lnq_b, tmp.data(), B.z0.data(), w.lnq_w,
                           B.lq_mean.data(), B.lq_rstd.data(), K, Hu, pool);
        add(dz.data(), t2.data(), KH);
        const Buf &lkv = B.lkv;
        linear_backward(dlkv.data(), q.xk_w, q.xk_b, dxk.data(), lkv.data(), w.xk_w, Nf, Hu, Hu,
                        pool);
        linear_backward(t3.data(), q.xv_w, q.xv_b, dxv.data(), lkv.data(), w.xv_w, Nf, Hu, Hu,
                        pool);
        add(dlkv.data(), t3.data(), NH);
        layernorm_backward(t3.data(), q.lnkv_w, q.lnkv_b, dlkv.data(), t.f.data(), w.lnkv_w,
                           B.lkv_mean.data(), B.lkv_rstd.data(), Nf, Hu, pool);
        if (dfuture) add(dfuture, t3.data(), NH);
    }
    if (g.queries) add(g.queries, dz.data(), KH);
}

}  // namespace bh07::train
