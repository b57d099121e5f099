#include "train/resampler.h"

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

void resampler_forward(float *Z, const float *future, const ResamplerParams &p,
                       const ResamplerDims &d, ResamplerTape &t, ThreadPool &pool) {
    const int K = d.K, Nf = d.Nf, Hu = d.Hu, h = d.heads, hd = Hu / h, Fr = d.Fr;
    t.f.assign(future, future + size_t(Nf) * Hu);
    t.z.assign(p.queries, p.queries + size_t(K) * Hu);
    t.blocks.resize(size_t(d.blocks));
    t.lkv_b.resize(size_t(d.blocks)), t.lkv_mean_b.resize(size_t(d.blocks));
    t.lkv_rstd_b.resize(size_t(d.blocks));
    std::vector<uint8_t> cross(size_t(K) * Nf, 1), self(size_t(K) * K, 1);
    std::vector<float> qkv(size_t(K) * 3 * Hu), tmp(size_t(K) * Hu);
    for (int b = 0; b < d.blocks; ++b) {
        ResamplerTape::Block &B = t.blocks[size_t(b)];
        const ResamplerBlockParams &w = p.blocks[size_t(b)];
        B.z0 = t.z;
        // cross-attention
        B.lq.resize(size_t(K) * Hu), B.lq_mean.resize(K), B.lq_rstd.resize(K);
        layernorm_forward(B.lq.data(), B.lq_mean.data(), B.lq_rstd.data(), B.z0.data(), w.lnq_w,
                          w.lnq_b, K, Hu, d.eps, pool);
        auto &lkv = t.lkv_b[size_t(b)];
        lkv.resize(size_t(Nf) * Hu), t.lkv_mean_b[size_t(b)].resize(Nf);
        t.lkv_rstd_b[size_t(b)].resize(Nf);
        layernorm_forward(lkv.data(), t.lkv_mean_b[size_t(b)].data(),
                          t.lkv_rstd_b[size_t(b)].data(), future, w.lnkv_w, w.lnkv_b, Nf, Hu, d.eps,
                          pool);
        B.q.resize(size_t(K) * Hu), B.k.resize(size_t(Nf) * Hu), B.v.resize(size_t(Nf) * Hu);
        linear_forward(B.q.data(), B.lq.data(), w.xq_w, w.xq_b, K, Hu, Hu, pool);
        linear_forward(B.k.data(), lkv.data(), w.xk_w, w.xk_b, Nf, Hu, Hu, pool);
        linear_forward(B.v.data(), lkv.data(), w.xv_w, w.xv_b, Nf, Hu, Hu, pool);
        B.xprobs.resize(size_t(h) * K * Nf), B.xatt.resize(size_t(K) * Hu);
        attention_forward(B.xatt.data(), B.xprobs.data(), B.q.data(), B.k.data(), B.v.data(),
                          cross.data(), K, Nf, h, h, hd, pool);
        linear_forward(tmp.data(), B.xatt.data(), w.xo_w, w.xo_b, K, Hu, Hu, pool);
        B.z1 = B.z0;
        add(B.z1.data(), tmp.data(), tmp.size());
        // self-attention
        B.ls.resize(size_t(K) * Hu), B.ls_mean.resize(K), B.ls_rstd.resize(K);
        layernorm_forward(B.ls.data(), B.ls_mean.data(), B.ls_rstd.data(), B.z1.data(), w.lns_w,
                          w.lns_b, K, Hu, d.eps, pool);
        linear_forward(qkv.data(), B.ls.data(), w.sqkv_w, w.sqkv_b, K, Hu, 3 * Hu, pool);
        B.sq.resize(size_t(K) * Hu), B.sk.resize(size_t(K) * Hu), B.sv.resize(size_t(K) * Hu);
        take_cols(B.sq.data(), qkv.data(), K, 3 * Hu, 0, Hu);
        take_cols(B.sk.data(), qkv.data(), K, 3 * Hu, Hu, Hu);
        take_cols(B.sv.data(), qkv.data(), K, 3 * Hu, 2 * Hu, Hu);
        B.sprobs.resize(size_t(h) * K * K), B.satt.resize(size_t(K) * Hu);
        attention_forward(B.satt.data(), B.sprobs.data(), B.sq.data(), B.sk.data(), B.sv.data(),
                          self.data(), K, K, h, h, hd, pool);
        linear_forward(tmp.data(), B.satt.data(), w.so_w, w.so_b, K, Hu, Hu, pool);
        B.z2 = B.z1;
        add(B.z2.data(), tmp.data(), tmp.size());
        // MLP
        B.lm.resize(size_t(K) * Hu), B.lm_mean.resize(K), B.lm_rstd.resize(K);
        layernorm_forward(B.lm.data(), B.lm_mean.data(), B.lm_rstd.data(), B.z2.data(), w.lnm_w,
                          w.lnm_b, K, Hu, d.eps, pool);
        B.f1.resize(size_t(K) * Fr), B.f1g.resize(size_t(K) * Fr);
        linear_forward(B.f1.data(), B.lm.data(), w.fc1_w, w.fc1_b, K, Hu, Fr, pool);
        gelu_forward(B.f1g.data(), B.f1.data(), B.f1.size());
        linear_forward(tmp.data(), B.f1g.data(), w.fc2_w, w.fc2_b, K, Fr, Hu, pool);
        t.z = B.z2;
        add(t.z.data(), tmp.data(), tmp.size());
    }
    t.out_mean.resize(K), t.out_rstd.resize(K);
    layernorm_forward(Z, t.out_mean.data(), t.out_rstd.data(), t.z.data(), p.lno_w, p.lno_b, K, Hu,
                      d.eps, pool);
}

void resampler_backward(float *dfuture, const float *dZ, const ResamplerParams &p,
                        const ResamplerGrads &g, const ResamplerDims &d, ResamplerTape &t,
                        ThreadPool &pool) {
    const int K = d.K, Nf = d.Nf, Hu = d.Hu, h = d.heads, hd = Hu / h, Fr = d.Fr;
    std::vector<float> dz(size_t(K) * Hu), tmp(size_t(K) * Hu), t2(size_t(K) * Hu),
        df1g(size_t(K) * Fr), df1(size_t(K) * Fr), dqkv(size_t(K) * 3 * Hu), dq(size_t(K) * Hu),
        dk(size_t(K) * Hu), dv(size_t(K) * Hu), dxk(size_t(Nf) * Hu), dxv(size_t(Nf) * Hu),
        dlkv(size_t(Nf) * Hu), t3(size_t(Nf) * Hu);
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
        gelu_backward(df1.data(), df1g.data(), B.f1.data(), df1.size());
        linear_backward(tmp.data(), q.fc1_w, q.fc1_b, df1.data(), B.lm.data(), w.fc1_w, K, Hu, Fr,
                        pool);
        layernorm_backward(t2.data(), q.lnm_w, q.lnm_b, tmp.data(), B.z2.data(), w.lnm_w,
                           B.lm_mean.data(), B.lm_rstd.data(), K, Hu, pool);
        add(dz.data(), t2.data(), dz.size());
        // self-attention: z2 = z1 + So(SelfAttn(Sqkv LN_s z1))
        linear_backward(tmp.data(), q.so_w, q.so_b, dz.data(), B.satt.data(), w.so_w, K, Hu, Hu,
                        pool);
        attention_backward(dq.data(), dk.data(), dv.data(), tmp.data(), B.sprobs.data(),
                           B.sq.data(), B.sk.data(), B.sv.data(), K, K, h, h, hd, pool);
        put_cols(dqkv.data(), dq.data(), K, 3 * Hu, 0, Hu);
        put_cols(dqkv.data(), dk.data(), K, 3 * Hu, Hu, Hu);
        put_cols(dqkv.data(), dv.data(), K, 3 * Hu, 2 * Hu, Hu);
        linear_backward(tmp.data(), q.sqkv_w, q.sqkv_b, dqkv.data(), B.ls.data(), w.sqkv_w, K, Hu,
                        3 * Hu, pool);
        layernorm_backward(t2.data(), q.lns_w, q.lns_b, tmp.data(), B.z1.data(), w.lns_w,
                           B.ls_mean.data(), B.ls_rstd.data(), K, Hu, pool);
        add(dz.data(), t2.data(), dz.size());
        // cross-attention: z1 = z0 + Wo(CrossAttn(Wq LN_q z0, Wk LN_kv f, Wv LN_kv f))
        linear_backward(tmp.data(), q.xo_w, q.xo_b, dz.data(), B.xatt.data(), w.xo_w, K, Hu, Hu,
                        pool);
        attention_backward(dq.data(), dxk.data(), dxv.data(), tmp.data(), B.xprobs.data(),
                           B.q.data(), B.k.data(), B.v.data(), K, Nf, h, h, hd, pool);
        linear_backward(tmp.data(), q.xq_w, q.xq_b, dq.data(), B.lq.data(), w.xq_w, K, Hu, Hu,
                        pool);
        layernorm_backward(t2.data(), q.lnq_w, q.lnq_b, tmp.data(), B.z0.data(), w.lnq_w,
                           B.lq_mean.data(), B.lq_rstd.data(), K, Hu, pool);
        add(dz.data(), t2.data(), dz.size());
        const std::vector<float> &lkv = t.lkv_b[size_t(b)];
        linear_backward(dlkv.data(), q.xk_w, q.xk_b, dxk.data(), lkv.data(), w.xk_w, Nf, Hu, Hu,
                        pool);
        linear_backward(t3.data(), q.xv_w, q.xv_b, dxv.data(), lkv.data(), w.xv_w, Nf, Hu, Hu,
                        pool);
        add(dlkv.data(), t3.data(), dlkv.size());
        layernorm_backward(t3.data(), q.lnkv_w, q.lnkv_b, dlkv.data(), t.f.data(), w.lnkv_w,
                           t.lkv_mean_b[size_t(b)].data(), t.lkv_rstd_b[size_t(b)].data(), Nf, Hu,
                           pool);
        if (dfuture) add(dfuture, t3.data(), t3.size());
    }
    if (g.queries) add(g.queries, dz.data(), dz.size());
}

}  // namespace bh07::train
