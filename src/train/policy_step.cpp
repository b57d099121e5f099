#include "train/policy_step.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "train/layers.h"
#include "train/losses.h"

namespace bh07::train {

namespace {

// Where one sample's segments sit: slots in the packed sequence, positions restart per sample.
struct SampleSlots {
    int text, obs, state, q, ap, z, apost;  // first slot of each segment
    int n_text, n_obs;
};

void add(float *y, const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i) y[i] += x[i];
}

}  // namespace

LossTerms policy_step(const std::vector<TrainSample> &batch, const PolicyParams &p,
                      const PolicyGrads &g, const PolicyDims &d, const LossConfig &c,
                      std::vector<std::vector<float>> *dframes, ThreadPool &pool,
                      PolicyOutputs *outputs) {
    const int Hu = d.Hu, Ha = d.Ha, K = d.K, T = d.T, A = d.A, B = int(batch.size());
    // ---- layout: slots, positions, branch of each slot, mask
    std::vector<SampleSlots> ss(static_cast<size_t>(B));
    std::vector<int32_t> pos, owner, branch;  // branch 0 context, 1 prior, 2 posterior
    int S = 0;
    for (int b = 0; b < B; ++b) {
        SampleSlots &s = ss[size_t(b)];
        s.n_text = int(batch[size_t(b)].text.size());
        s.n_obs = int(batch[size_t(b)].frames.size() / size_t(Hu));
        auto seg = [&](int n, int p0, int br) {
            const int first = S;
            for (int i = 0; i < n; ++i)
                pos.push_back(p0 + i), owner.push_back(b), branch.push_back(br);
            S += n;
            return first;
        };
        s.text = seg(s.n_text, 0, 0);
        s.obs = seg(s.n_obs, s.n_text, 0);
        const int c0 = s.n_text + s.n_obs;
        s.state = seg(1, c0, 0);
        s.q = seg(K, c0 + 1, 1);
        s.ap = seg(T, c0 + 1 + K, 1);
        s.z = seg(K, c0 + 1, 2);
        s.apost = seg(T, c0 + 1 + K, 2);
    }
    std::vector<uint8_t> mask(size_t(S) * S, 0);
    for (int i = 0; i < S; ++i)
        for (int j = 0; j <= i; ++j) {
            const bool cross = (branch[size_t(i)] == 2 && branch[size_t(j)] == 1) ||
                               (branch[size_t(i)] == 1 && branch[size_t(j)] == 2);
            mask[size_t(i) * S + j] = owner[size_t(i)] == owner[size_t(j)] && !cross;
        }
    // Expert membership: state and actions are the action expert's; rows in slot order.
    std::vector<int32_t> und_slot, act_slot, row_of(static_cast<size_t>(S));
    for (int b = 0; b < B; ++b) {
        const SampleSlots &s = ss[size_t(b)];
        for (int i = s.text; i < s.state; ++i) und_slot.push_back(i);
        act_slot.push_back(s.state);
        for (int i = s.q; i < s.q + K; ++i) und_slot.push_back(i);
        for (int i = s.ap; i < s.ap + T; ++i) act_slot.push_back(i);
        for (int i = s.z; i < s.z + K; ++i) und_slot.push_back(i);
        for (int i = s.apost; i < s.apost + T; ++i) act_slot.push_back(i);
    }
    for (size_t r = 0; r < und_slot.size(); ++r) row_of[size_t(und_slot[r])] = int(r);
    for (size_t r = 0; r < act_slot.size(); ++r) row_of[size_t(act_slot[r])] = int(r);
    const int Mu = int(und_slot.size()), Ma = int(act_slot.size());

    // ---- embeddings
    std::vector<float> xu(size_t(Mu) * Hu), xa(size_t(Ma) * Ha);
    std::vector<TwoLayerTape> st_tape(static_cast<size_t>(B));
    std::vector<ActionEncoderTape> enc_tape(static_cast<size_t>(B));
    std::vector<ResamplerTape> rs_tape(static_cast<size_t>(B));
    std::vector<std::vector<int32_t>> buckets(static_cast<size_t>(B));
    std::vector<float> xt(size_t(T) * A), enc(size_t(T) * Ha), Z(size_t(K) * Hu);
    for (int b = 0; b < B; ++b) {
        const TrainSample &x = batch[size_t(b)];
        const SampleSlots &s = ss[size_t(b)];
        for (int i = 0; i < s.n_text; ++i)
            std::memcpy(&xu[size_t(row_of[size_t(s.text + i)]) * Hu],
                        p.embed + size_t(x.text[size_t(i)]) * Hu, sizeof(float) * Hu);
        for (int i = 0; i < s.n_obs; ++i)
            std::memcpy(&xu[size_t(row_of[size_t(s.obs + i)]) * Hu], &x.frames[size_t(i) * Hu],
                        sizeof(float) * Hu);
        for (int k = 0; k < K; ++k)
            std::memcpy(&xu[size_t(row_of[size_t(s.q + k)]) * Hu], p.latents + size_t(k) * Hu,
                        sizeof(float) * Hu);
        ResamplerDims rd = d.resampler;
        rd.Nf = int(x.future.size() / size_t(Hu));
        resampler_forward(Z.data(), x.future.data(), p.resampler, rd, rs_tape[size_t(b)], pool);
        for (int k = 0; k < K; ++k)
            std::memcpy(&xu[size_t(row_of[size_t(s.z + k)]) * Hu], &Z[size_t(k) * Hu],
                        sizeof(float) * Hu);
        two_layer_forward(&xa[size_t(row_of[size_t(s.state)]) * Ha], x.state.data(), p.state1,
                          p.state2, 1, d.Sd, Ha, Ha, st_tape[size_t(b)], pool);
        buckets[size_t(b)].resize(size_t(T));
        for (int r = 0; r < T; ++r) {  // per row: the RTC prefix at t = 1, the rest at t
            const float tr = r < x.delay ? 1.0f : x.t;
            for (int i = 0; i < A; ++i) {
                const size_t j = size_t(r) * A + size_t(i);
                xt[j] = (1 - tr) * x.eps[j] + tr * x.a[j];
            }
            buckets[size_t(b)][size_t(r)] = int32_t(1000.0 * double(tr));
        }
        action_encoder_forward(enc.data(), xt.data(), buckets[size_t(b)].data(), p.enc1, p.enc2,
                               p.enc3, T, A, Ha, enc_tape[size_t(b)], pool);
        for (int r = 0; r < T; ++r) {  // both branches see the same noisy actions and time
            std::memcpy(&xa[size_t(row_of[size_t(s.ap + r)]) * Ha], &enc[size_t(r) * Ha],
                        sizeof(float) * Ha);
            std::memcpy(&xa[size_t(row_of[size_t(s.apost + r)]) * Ha], &enc[size_t(r) * Ha],
                        sizeof(float) * Ha);
        }
    }

    // ---- MoT stack (rotary tables over the positions used)
    const int n_pos = *std::max_element(pos.begin(), pos.end()) + 1, half = d.D / 2;
    std::vector<float> cs(size_t(n_pos) * half), sn(size_t(n_pos) * half);
    for (int q = 0; q < n_pos; ++q)
        for (int i = 0; i < half; ++i) {
            const double ang = double(q) * std::pow(double(d.theta), -2.0 * i / d.D);
            cs[size_t(q) * half + i] = float(std::cos(ang)),
                                  sn[size_t(q) * half + i] = float(std::sin(ang));
        }
    MotDims md{S, d.H, d.Hk, d.D, {Mu, Ma}, {Hu, Ha}, {d.Fu, d.Fa}, d.eps};
    std::vector<MotTape> tapes(static_cast<size_t>(d.L));
    std::vector<std::vector<float>> und_out(static_cast<size_t>(d.L));  // each layer's und output
    std::vector<float> cur_u = xu, cur_a = xa, nu(xu.size()), na(xa.size());
    const int32_t *slots[2] = {und_slot.data(), act_slot.data()};
    for (int l = 0; l < d.L; ++l) {
        tapes[size_t(l)].resize(md);
        ExpertParams lp[2] = {p.layers[0][size_t(l)], p.layers[1][size_t(l)]};
        const float *in[2] = {cur_u.data(), cur_a.data()};
        float *out[2] = {nu.data(), na.data()};
        mot_block_forward(out, in, slots, lp, md, pos.data(), cs.data(), sn.data(), mask.data(),
                          tapes[size_t(l)], pool);
        cur_u = nu, cur_a = na;
        und_out[size_t(l)] = cur_u;
    }
    std::vector<float> ha(cur_a.size()), rstd_a(static_cast<size_t>(Ma));
    rmsnorm_forward(ha.data(), rstd_a.data(), cur_a.data(), p.final_norm[1], Ma, Ha, d.eps, pool);

    // ---- heads and losses
    const int R = B * T;
    std::vector<float> h_rows(size_t(R) * Ha), v[2], u(size_t(R) * A), m(size_t(R) * A), dv[2];
    std::vector<TwoLayerTape> dec_tape(2);
    for (int b = 0; b < B; ++b)
        for (int i = 0; i < T * A; ++i) {
            u[size_t(b) * T * A + size_t(i)] =
                batch[size_t(b)].a[size_t(i)] - batch[size_t(b)].eps[size_t(i)];
            m[size_t(b) * T * A + size_t(i)] =
                i / A < batch[size_t(b)].delay ? 0.0f : batch[size_t(b)].mask[size_t(i)];
        }
    LossTerms lt{};
    for (int br = 0; br < 2; ++br) {
        for (int b = 0; b < B; ++b)
            for (int r = 0; r < T; ++r) {
                const int slot = (br == 0 ? ss[size_t(b)].ap : ss[size_t(b)].apost) + r;
                std::memcpy(&h_rows[(size_t(b) * T + r) * Ha],
                            &ha[size_t(row_of[size_t(slot)]) * Ha], sizeof(float) * Ha);
            }
        v[br].resize(size_t(R) * A), dv[br].assign(size_t(R) * A, 0.0f);
        two_layer_forward(v[br].data(), h_rows.data(), p.dec1, p.dec2, R, Ha, Ha, A,
                          dec_tape[size_t(br)], pool);
        const float f = flow_loss(v[br].data(), u.data(), m.data(), u.size(), 1.0f, dv[br].data());
        (br == 0 ? lt.fm_prior : lt.fm_post) = f;
    }
    std::vector<int32_t> qrows, zrows;
    for (int b = 0; b < B; ++b)
        for (int k = 0; k < K; ++k) {
            qrows.push_back(row_of[size_t(ss[size_t(b)].q + k)]);
            zrows.push_back(row_of[size_t(ss[size_t(b)].z + k)]);
        }
    const int MK = B * K;
    auto gather = [&](const std::vector<float> &src, const std::vector<int32_t> &rows) {
        std::vector<float> o(size_t(MK) * Hu);
        for (int i = 0; i < MK; ++i)
            std::memcpy(&o[size_t(i) * Hu], &src[size_t(rows[size_t(i)]) * Hu], sizeof(float) * Hu);
        return o;
    };
    auto scatter_add = [&](std::vector<float> &dst, const std::vector<float> &src,
                           const std::vector<int32_t> &rows) {
        for (int i = 0; i < MK; ++i)
            add(&dst[size_t(rows[size_t(i)]) * Hu], &src[size_t(i) * Hu], Hu);
    };
    // Gradients of the und stream's layer outputs from align / regularisers, per layer.
    std::vector<std::vector<float>> dlayer(static_cast<size_t>(d.L));
    const int La = std::min(c.align_layers, d.L);
    for (int l = 0; l < d.L; ++l) dlayer[size_t(l)].assign(size_t(Mu) * Hu, 0.0f);
    for (int l = d.L - La; l < d.L; ++l) {
        std::vector<float> q = gather(und_out[size_t(l)], qrows),
                           z = gather(und_out[size_t(l)], zrows);
        std::vector<float> dq(q.size(), 0.0f), dz(z.size(), 0.0f);
        lt.align +=
            align_loss(q.data(), z.data(), q.size(), c.w_align / La, dq.data(), dz.data()) / La;
        scatter_add(dlayer[size_t(l)], dq, qrows), scatter_add(dlayer[size_t(l)], dz, zrows);
    }
    {
        const std::vector<float> &last = und_out[size_t(d.L - 1)];
        RankWork *rw = rank_work_create(MK, Hu, c.n);
        for (const std::vector<int32_t> *rows : {&qrows, &zrows}) {
            std::vector<float> h = gather(last, *rows), dh(h.size(), 0.0f);
            lt.norm += 0.5f * norm_reg(h.data(), MK, Hu, c.tau, 0.5f * c.w_norm, dh.data());
            lt.rank += 0.5f * rank_reg(h.data(), c.P, MK, Hu, c.n, 0.5f * c.w_rank, dh.data(), rw);
            scatter_add(dlayer[size_t(d.L - 1)], dh, *rows);
        }
        rank_work_free(rw);
    }
    if (outputs) {
        std::vector<float> q = gather(und_out[size_t(d.L - 1)], qrows), r(static_cast<size_t>(MK));
        outputs->latents.resize(q.size());
        rmsnorm_forward(outputs->latents.data(), r.data(), q.data(), p.final_norm[0], MK, Hu, d.eps,
                        pool);
        outputs->velocity = v[0];
    }
    lt.total =
        lt.fm_prior + lt.fm_post + c.w_align * lt.align + c.w_norm * lt.norm + c.w_rank * lt.rank;

    // ---- backward: decoder, final norm, MoT stack
    std::vector<float> dha(ha.size(), 0.0f), dh_rows(h_rows.size());
    for (int br = 0; br < 2; ++br) {
        two_layer_backward(dh_rows.data(), dv[br].data(), p.dec1, p.dec2, g.dec1, g.dec2, R, Ha, Ha,
                           A, dec_tape[size_t(br)], pool);
        for (int b = 0; b < B; ++b)
            for (int r = 0; r < T; ++r) {
                const int slot = (br == 0 ? ss[size_t(b)].ap : ss[size_t(b)].apost) + r;
                add(&dha[size_t(row_of[size_t(slot)]) * Ha], &dh_rows[(size_t(b) * T + r) * Ha],
                    Ha);
            }
    }
    std::vector<float> dcur_a(cur_a.size()), dcur_u = dlayer[size_t(d.L - 1)];
    rmsnorm_backward(dcur_a.data(), g.final_norm[1], dha.data(), cur_a.data(), p.final_norm[1],
                     rstd_a.data(), Ma, Ha, pool);  // the und final norm feeds no loss
    MotScratch scr;
    scr.resize(md);
    std::vector<float> du(xu.size()), da(xa.size());
    for (int l = d.L - 1; l >= 0; --l) {
        ExpertParams lp[2] = {p.layers[0][size_t(l)], p.layers[1][size_t(l)]};
        ExpertGrads lg[2] = {g.layers[0][size_t(l)], g.layers[1][size_t(l)]};
        const float *dy[2] = {dcur_u.data(), dcur_a.data()};
        float *dx[2] = {du.data(), da.data()};
        mot_block_backward(dx, dy, slots, lp, lg, md, pos.data(), cs.data(), sn.data(),
                           tapes[size_t(l)], scr, pool);
        dcur_u = du, dcur_a = da;
        if (l > 0) add(dcur_u.data(), dlayer[size_t(l - 1)].data(), dcur_u.size());
    }

    // ---- backward into the embeddings
    if (dframes) dframes->resize(size_t(B));
    std::vector<float> denc(size_t(T) * Ha), dZ(size_t(K) * Hu), dst(static_cast<size_t>(d.Sd)),
        dxt(xt.size());
    for (int b = 0; b < B; ++b) {
        const TrainSample &x = batch[size_t(b)];
        const SampleSlots &s = ss[size_t(b)];
        if (g.embed)
            for (int i = 0; i < s.n_text; ++i)
                add(g.embed + size_t(x.text[size_t(i)]) * Hu,
                    &dcur_u[size_t(row_of[size_t(s.text + i)]) * Hu], Hu);
        if (dframes) {
            std::vector<float> &df = (*dframes)[size_t(b)];
            df.resize(size_t(s.n_obs) * Hu);
            for (int i = 0; i < s.n_obs; ++i)
                std::memcpy(&df[size_t(i) * Hu], &dcur_u[size_t(row_of[size_t(s.obs + i)]) * Hu],
                            sizeof(float) * Hu);
        }
        for (int k = 0; k < K; ++k) {
            if (g.latents)
                add(g.latents + size_t(k) * Hu, &dcur_u[size_t(row_of[size_t(s.q + k)]) * Hu], Hu);
            std::memcpy(&dZ[size_t(k) * Hu], &dcur_u[size_t(row_of[size_t(s.z + k)]) * Hu],
                        sizeof(float) * Hu);
        }
        ResamplerDims rd = d.resampler;
        rd.Nf = int(x.future.size() / size_t(Hu));
        resampler_backward(nullptr, dZ.data(), p.resampler, g.resampler, rd, rs_tape[size_t(b)],
                           pool);
        two_layer_backward(dst.data(), &dcur_a[size_t(row_of[size_t(s.state)]) * Ha], p.state1,
                           p.state2, g.state1, g.state2, 1, d.Sd, Ha, Ha, st_tape[size_t(b)], pool);
        for (int r = 0; r < T; ++r) {  // the encoder output fed both branches: gradients add
            std::memcpy(&denc[size_t(r) * Ha], &dcur_a[size_t(row_of[size_t(s.ap + r)]) * Ha],
                        sizeof(float) * Ha);
            add(&denc[size_t(r) * Ha], &dcur_a[size_t(row_of[size_t(s.apost + r)]) * Ha], Ha);
        }
        action_encoder_backward(dxt.data(), denc.data(), p.enc1, p.enc2, p.enc3, g.enc1, g.enc2,
                                g.enc3, T, A, Ha, enc_tape[size_t(b)], pool);
    }
    return lt;
}

}  // namespace bh07::train
