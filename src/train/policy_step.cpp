#include "train/policy_step.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "train/layers.h"
#include "train/losses.h"

namespace bh07::train {

namespace {

void add(float *y, const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i) y[i] += x[i];
}
void copy_rows(float *dst, const float *src, size_t n) {
    std::memcpy(dst, src, sizeof(float) * n);
}

// A sample's slot count: text, context, state, prior [Q; a], posterior [Z; a] (a plain VLA:
// [a] only).
int sample_length(int n_text, int n_obs, const PolicyDims &d) {
    return n_text + n_obs + 1 + d.branches() * (d.K + d.T);
}

// The align layers (the last La) and which of them a layer is (-1: none).
int align_count(const PolicyDims &d, const LossConfig &c) {
    return std::max(1, std::min(c.align_layers, d.L));
}

}  // namespace

PolicyWork::~PolicyWork() {
    rank_work_free(rank);
}

void PolicyWork::carve(Arena &a, const PolicyDims &d, const LossConfig &c, const PolicyLimits &lim,
                       int threads) {
    const int B = lim.batch, K = d.K, T = d.T, Hu = d.Hu, Ha = d.Ha, A = d.A, nb = d.branches();
    const size_t Lmax = size_t(sample_length(lim.text, lim.obs, d));
    const size_t S = size_t(B) * Lmax, Mu = size_t(B) * (lim.text + lim.obs + nb * K);
    const size_t Ma = size_t(B) * (1 + nb * T), R = size_t(B) * T, MK = size_t(B) * K;
    MotDims md{int(S),     d.H,          d.Hk,  d.D,          {int(Mu), int(Ma)},
               {Hu, Ha},   {d.Fu, d.Fa}, d.eps, AttnBlocks(), size_t(B) * Lmax * Lmax,
               Lmax * Lmax};
    slots = train::carve<Slots>(a, size_t(B));
    pos = train::carve<int32_t>(a, S), branch = train::carve<int32_t>(a, S),
    row_of = train::carve<int32_t>(a, S);
    und_slot = train::carve<int32_t>(a, Mu), act_slot = train::carve<int32_t>(a, Ma);
    block = train::carve<int32_t>(a, size_t(B) + 1);
    qrows = train::carve<int32_t>(a, MK), zrows = train::carve<int32_t>(a, MK),
    buckets = train::carve<int32_t>(a, R);
    mask = train::carve<uint8_t>(a, md.area);
    xu = carve_f(a, Mu * Hu), xa = carve_f(a, Ma * Ha), xt = carve_f(a, size_t(T) * A);
    enc = carve_f(a, size_t(T) * Ha), Z = carve_f(a, size_t(K) * Hu);
    cs = carve_f(a, Lmax * size_t(d.D / 2)), sn = carve_f(a, Lmax * size_t(d.D / 2));
    und_out.resize(size_t(d.L)), act_out.resize(size_t(d.L)), tapes.resize(size_t(d.L));
    for (int l = 0; l < d.L; ++l) {
        und_out[size_t(l)] = carve_f(a, Mu * Hu), act_out[size_t(l)] = carve_f(a, Ma * Ha);
        tapes[size_t(l)].carve(a, md);
    }
    mot.carve(a, md, threads);
    ResamplerDims rd = d.resampler;
    rd.Nf = lim.future;
    st_tape.resize(size_t(B)), enc_tape.resize(size_t(B)), rs_tape.resize(size_t(B));
    for (int b = 0; b < B; ++b) {
        st_tape[size_t(b)].carve(a, 1, d.Sd, Ha);
        enc_tape[size_t(b)].carve(a, T, A, Ha);
        if (d.posterior()) rs_tape[size_t(b)].carve(a, rd);
    }
    if (d.posterior()) rs.carve(a, rd, threads);
    ha = carve_f(a, Ma * Ha), rstd_a = carve_f(a, Ma), h_rows = carve_f(a, R * Ha);
    for (int br = 0; br < nb; ++br) {
        v[br] = carve_f(a, R * A), dv[br] = carve_f(a, R * A);
        dec_tape[br].carve(a, int(R), Ha, Ha);
    }
    u = carve_f(a, R * A), m = carve_f(a, R * A);
    gq = carve_f(a, MK * Hu), gz = carve_f(a, MK * Hu), gdq = carve_f(a, MK * Hu);
    gdz = carve_f(a, MK * Hu);
    dlayer.resize(size_t(align_count(d, c)));
    for (Buf &x : dlayer) x = carve_f(a, Mu * Hu);
    dha = carve_f(a, Ma * Ha), dh_rows = carve_f(a, R * Ha), dcur_u = carve_f(a, Mu * Hu);
    dcur_a = carve_f(a, Ma * Ha), du = carve_f(a, Mu * Hu), da = carve_f(a, Ma * Ha);
    denc = carve_f(a, size_t(T) * Ha), dZ = carve_f(a, size_t(K) * Hu);
    dst = carve_f(a, size_t(d.Sd)), dxt = carve_f(a, size_t(T) * A);
    if (!a.counting() && !rank && c.n > 0 && MK > 0) rank = rank_work_create(int(MK), Hu, c.n);
}

bool policy_fits(const TrainSample *batch, int B, const PolicyLimits &lim) {
    if (B < 1 || B > lim.batch) return false;
    for (int b = 0; b < B; ++b) {
        const TrainSample &x = batch[b];
        if (x.n_text < 0 || x.n_text > lim.text || x.n_obs < 0 || x.n_obs > lim.obs ||
            x.n_future < (lim.future > 0 ? 1 : 0) || x.n_future > lim.future)
            return false;
    }
    return true;
}

LossTerms policy_step(const TrainSample *batch, int B, const PolicyParams &p, const PolicyGrads &g,
                      const PolicyDims &d, const LossConfig &c, float *const *dframes,
                      PolicyWork &w, ThreadPool &pool, PolicyOutputs *outputs) {
    const int Hu = d.Hu, Ha = d.Ha, K = d.K, T = d.T, A = d.A, nb = d.branches();
    const bool post = d.posterior();
    // ---- layout: slots, positions (restarting per sample), branch of each slot, one block of
    // the attention per sample
    int S = 0;
    for (int b = 0; b < B; ++b) {
        const TrainSample &x = batch[b];
        PolicyWork::Slots &s = w.slots[size_t(b)];
        s.n_text = x.n_text, s.n_obs = x.n_obs;
        w.block[size_t(b)] = S;
        auto seg = [&](int n, int p0, int br) {  // br: 0 context, 1 prior, 2 posterior
            const int first = S;
            for (int i = 0; i < n; ++i) w.pos[size_t(S + i)] = p0 + i, w.branch[size_t(S + i)] = br;
            S += n;
            return first;
        };
        s.text = seg(s.n_text, 0, 0);
        s.obs = seg(s.n_obs, s.n_text, 0);
        const int c0 = s.n_text + s.n_obs;
        s.state = seg(1, c0, 0);
        s.q = seg(K, c0 + 1, 1);
        s.ap = seg(T, c0 + 1 + K, 1);
        s.z = post ? seg(K, c0 + 1, 2) : -1;
        s.apost = post ? seg(T, c0 + 1 + K, 2) : -1;
    }
    w.block[size_t(B)] = S;
    // Causal within a sample; the prior and posterior branches never see each other.
    size_t off = 0;
    for (int b = 0; b < B; ++b) {
        const int b0 = w.block[size_t(b)], n = w.block[size_t(b) + 1] - b0;
        for (int i = 0; i < n; ++i)
            for (int j = 0; j < n; ++j) {
                const int bi = w.branch[size_t(b0 + i)], bj = w.branch[size_t(b0 + j)];
                const bool cross = (bi == 2 && bj == 1) || (bi == 1 && bj == 2);
                w.mask[off + size_t(i) * n + j] = j <= i && !cross;
            }
        off += size_t(n) * n;
    }
    // Expert membership: state and actions are the action expert's; rows in slot order.
    int Mu = 0, Ma = 0;
    for (int b = 0; b < B; ++b) {
        const PolicyWork::Slots &s = w.slots[size_t(b)];
        for (int i = s.text; i < s.state; ++i) w.und_slot[size_t(Mu++)] = i;
        w.act_slot[size_t(Ma++)] = s.state;
        for (int i = s.q; i < s.q + K; ++i) w.und_slot[size_t(Mu++)] = i;
        for (int i = s.ap; i < s.ap + T; ++i) w.act_slot[size_t(Ma++)] = i;
        if (!post) continue;
        for (int i = s.z; i < s.z + K; ++i) w.und_slot[size_t(Mu++)] = i;
        for (int i = s.apost; i < s.apost + T; ++i) w.act_slot[size_t(Ma++)] = i;
    }
    for (int r = 0; r < Mu; ++r) w.row_of[size_t(w.und_slot[size_t(r)])] = r;
    for (int r = 0; r < Ma; ++r) w.row_of[size_t(w.act_slot[size_t(r)])] = r;
    auto urow = [&](int slot) { return &w.xu[size_t(w.row_of[size_t(slot)]) * Hu]; };
    auto arow = [&](int slot) { return &w.xa[size_t(w.row_of[size_t(slot)]) * Ha]; };

    // ---- embeddings
    for (int b = 0; b < B; ++b) {
        const TrainSample &x = batch[b];
        const PolicyWork::Slots &s = w.slots[size_t(b)];
        for (int i = 0; i < s.n_text; ++i)
            copy_rows(urow(s.text + i), p.embed + size_t(x.text[i]) * Hu, size_t(Hu));
        for (int i = 0; i < s.n_obs; ++i)
            copy_rows(urow(s.obs + i), x.frames + size_t(i) * Hu, size_t(Hu));
        for (int k = 0; k < K; ++k)
            copy_rows(urow(s.q + k), p.latents + size_t(k) * Hu, size_t(Hu));
        if (post) {
            ResamplerDims rd = d.resampler;
            rd.Nf = x.n_future;
            resampler_forward(w.Z.data(), x.future, p.resampler, rd, w.rs_tape[size_t(b)], w.rs,
                              pool);
            for (int k = 0; k < K; ++k) copy_rows(urow(s.z + k), &w.Z[size_t(k) * Hu], size_t(Hu));
        }
        two_layer_forward(arow(s.state), x.state, p.state1, p.state2, 1, d.Sd, Ha, Ha,
                          w.st_tape[size_t(b)], pool);
        int32_t *bucket = &w.buckets[size_t(b) * T];
        for (int r = 0; r < T; ++r) {  // per row: the RTC prefix at t = 1, the rest at t
            const float tr = r < x.delay ? 1.0f : x.t;
            for (int i = 0; i < A; ++i) {
                const size_t j = size_t(r) * A + size_t(i);
                w.xt[j] = (1 - tr) * x.eps[j] + tr * x.a[j];
            }
            bucket[r] = int32_t(1000.0 * double(tr));
        }
        action_encoder_forward(w.enc.data(), w.xt.data(), bucket, p.enc1, p.enc2, p.enc3, T, A, Ha,
                               w.enc_tape[size_t(b)], pool);
        for (int r = 0; r < T; ++r) {  // both branches see the same noisy actions and time
            copy_rows(arow(s.ap + r), &w.enc[size_t(r) * Ha], size_t(Ha));
            if (post) copy_rows(arow(s.apost + r), &w.enc[size_t(r) * Ha], size_t(Ha));
        }
    }

    // ---- MoT stack (rotary tables over the positions used)
    const int n_pos = *std::max_element(w.pos.begin(), w.pos.begin() + S) + 1, half = d.D / 2;
    for (int q = 0; q < n_pos; ++q)
        for (int i = 0; i < half; ++i) {
            const double ang = double(q) * std::pow(double(d.theta), -2.0 * i / d.D);
            w.cs[size_t(q) * half + i] = float(std::cos(ang));
            w.sn[size_t(q) * half + i] = float(std::sin(ang));
        }
    const AttnBlocks blocks{B, w.block.data(), w.block.data()};
    MotDims md{S,
               d.H,
               d.Hk,
               d.D,
               {Mu, Ma},
               {Hu, Ha},
               {d.Fu, d.Fa},
               d.eps,
               blocks,
               off,
               attention_max_block_area(blocks, S, S)};
    const int32_t *slots[2] = {w.und_slot.data(), w.act_slot.data()};
    for (int l = 0; l < d.L; ++l) {
        ExpertParams lp[2] = {p.layers[0][size_t(l)], p.layers[1][size_t(l)]};
        const float *in[2] = {l ? w.und_out[size_t(l - 1)].data() : w.xu.data(),
                              l ? w.act_out[size_t(l - 1)].data() : w.xa.data()};
        float *out[2] = {w.und_out[size_t(l)].data(), w.act_out[size_t(l)].data()};
        mot_block_forward(out, in, slots, lp, md, w.pos.data(), w.cs.data(), w.sn.data(),
                          w.mask.data(), w.tapes[size_t(l)], w.mot, pool);
    }
    const float *last_u = w.und_out[size_t(d.L - 1)].data();
    const float *last_a = w.act_out[size_t(d.L - 1)].data();
    rmsnorm_forward(w.ha.data(), w.rstd_a.data(), last_a, p.final_norm[1], Ma, Ha, d.eps, pool);

    // ---- heads and losses
    const int R = B * T;
    const size_t RA = size_t(R) * A;
    for (int b = 0; b < B; ++b)
        for (int i = 0; i < T * A; ++i) {
            const TrainSample &x = batch[b];
            w.u[size_t(b) * T * A + size_t(i)] = x.a[i] - x.eps[i];
            w.m[size_t(b) * T * A + size_t(i)] = i / A < x.delay ? 0.0f : x.mask[i];
        }
    auto action_row = [&](int br, int b, int r) {
        return (br == 0 ? w.slots[size_t(b)].ap : w.slots[size_t(b)].apost) + r;
    };
    LossTerms lt{};
    for (int br = 0; br < nb; ++br) {
        for (int b = 0; b < B; ++b)
            for (int r = 0; r < T; ++r)
                copy_rows(&w.h_rows[(size_t(b) * T + r) * Ha],
                          &w.ha[size_t(w.row_of[size_t(action_row(br, b, r))]) * Ha], size_t(Ha));
        std::fill(w.dv[br].data(), w.dv[br].data() + RA, 0.0f);
        two_layer_forward(w.v[br].data(), w.h_rows.data(), p.dec1, p.dec2, R, Ha, Ha, A,
                          w.dec_tape[br], pool);
        const float f =
            flow_loss(w.v[br].data(), w.u.data(), w.m.data(), RA, 1.0f, w.dv[br].data());
        (br == 0 ? lt.fm_prior : lt.fm_post) = f;
    }
    const int MK = B * K;
    for (int b = 0; b < B; ++b)
        for (int k = 0; k < K; ++k) {
            w.qrows[size_t(b) * K + k] = w.row_of[size_t(w.slots[size_t(b)].q + k)];
            w.zrows[size_t(b) * K + k] = w.row_of[size_t(w.slots[size_t(b)].z + k)];
        }
    const size_t MKH = size_t(MK) * Hu, MuH = size_t(Mu) * Hu;
    auto gather = [&](float *dst, const float *src, const Span<int32_t> &rows) {
        for (int i = 0; i < MK; ++i)
            copy_rows(dst + size_t(i) * Hu, src + size_t(rows[size_t(i)]) * Hu, size_t(Hu));
    };
    auto scatter_add = [&](float *dst, const float *src, const Span<int32_t> &rows) {
        for (int i = 0; i < MK; ++i)
            add(dst + size_t(rows[size_t(i)]) * Hu, src + size_t(i) * Hu, size_t(Hu));
    };
    // Gradients of the und stream's layer outputs from align / regularisers: the last Lb layers.
    // (A plain VLA has no latent rows: nothing to align or regularise.)
    const int La = post ? std::min(c.align_layers, d.L) : 0, Lb = int(w.dlayer.size());
    for (Buf &x : w.dlayer) std::fill(x.data(), x.data() + MuH, 0.0f);
    for (int l = d.L - La; l < d.L; ++l) {
        float *dl = w.dlayer[size_t(l - (d.L - Lb))].data();
        const float *o = w.und_out[size_t(l)].data();
        gather(w.gq.data(), o, w.qrows), gather(w.gz.data(), o, w.zrows);
        std::fill(w.gdq.data(), w.gdq.data() + MKH, 0.0f);
        std::fill(w.gdz.data(), w.gdz.data() + MKH, 0.0f);
        lt.align +=
            align_loss(w.gq.data(), w.gz.data(), MKH, c.w_align / La, w.gdq.data(), w.gdz.data()) /
            La;
        scatter_add(dl, w.gdq.data(), w.qrows), scatter_add(dl, w.gdz.data(), w.zrows);
    }
    for (const Span<int32_t> *rows : {&w.qrows, &w.zrows}) {
        if (!post) break;
        float *dl = w.dlayer[size_t(Lb - 1)].data();
        gather(w.gq.data(), last_u, *rows);
        std::fill(w.gdq.data(), w.gdq.data() + MKH, 0.0f);
        lt.norm += 0.5f * norm_reg(w.gq.data(), MK, Hu, c.tau, 0.5f * c.w_norm, w.gdq.data());
        if (w.rank)
            lt.rank += 0.5f * rank_reg(w.gq.data(), c.P, MK, Hu, c.n, 0.5f * c.w_rank, w.gdq.data(),
                                       w.rank);
        scatter_add(dl, w.gdq.data(), *rows);
    }
    if (outputs) {
        std::vector<float> q(MKH), r(static_cast<size_t>(MK));
        gather(q.data(), last_u, w.qrows);
        outputs->latents.resize(q.size());
        rmsnorm_forward(outputs->latents.data(), r.data(), q.data(), p.final_norm[0], MK, Hu, d.eps,
                        pool);
        outputs->velocity.assign(w.v[0].data(), w.v[0].data() + RA);
    }
    lt.total =
        lt.fm_prior + lt.fm_post + c.w_align * lt.align + c.w_norm * lt.norm + c.w_rank * lt.rank;

    // ---- backward: decoder, final norm, MoT stack
    std::fill(w.dha.data(), w.dha.data() + size_t(Ma) * Ha, 0.0f);
    for (int br = 0; br < nb; ++br) {
        two_layer_backward(w.dh_rows.data(), w.dv[br].data(), p.dec1, p.dec2, g.dec1, g.dec2, R, Ha,
                           Ha, A, w.dec_tape[br], pool);
        for (int b = 0; b < B; ++b)
            for (int r = 0; r < T; ++r)
                add(&w.dha[size_t(w.row_of[size_t(action_row(br, b, r))]) * Ha],
                    &w.dh_rows[(size_t(b) * T + r) * Ha], size_t(Ha));
    }
    copy_rows(w.dcur_u.data(), w.dlayer[size_t(Lb - 1)].data(), MuH);
    rmsnorm_backward(w.dcur_a.data(), g.final_norm[1], w.dha.data(), last_a, p.final_norm[1],
                     w.rstd_a.data(), Ma, Ha, pool);  // the und final norm feeds no loss
    for (int l = d.L - 1; l >= 0; --l) {
        ExpertParams lp[2] = {p.layers[0][size_t(l)], p.layers[1][size_t(l)]};
        ExpertGrads lg[2] = {g.layers[0][size_t(l)], g.layers[1][size_t(l)]};
        const float *dy[2] = {w.dcur_u.data(), w.dcur_a.data()};
        float *dx[2] = {w.du.data(), w.da.data()};
        const float *in[2] = {l ? w.und_out[size_t(l - 1)].data() : w.xu.data(),
                              l ? w.act_out[size_t(l - 1)].data() : w.xa.data()};
        mot_block_backward(dx, dy, in, slots, lp, lg, md, w.pos.data(), w.cs.data(), w.sn.data(),
                           w.tapes[size_t(l)], w.mot, pool);
        std::swap(w.dcur_u, w.du), std::swap(w.dcur_a, w.da);
        if (l > 0 && l - 1 >= d.L - Lb)
            add(w.dcur_u.data(), w.dlayer[size_t(l - 1 - (d.L - Lb))].data(), MuH);
    }

    // ---- backward into the embeddings
    auto durow = [&](int slot) { return &w.dcur_u[size_t(w.row_of[size_t(slot)]) * Hu]; };
    auto darow = [&](int slot) { return &w.dcur_a[size_t(w.row_of[size_t(slot)]) * Ha]; };
    for (int b = 0; b < B; ++b) {
        const TrainSample &x = batch[b];
        const PolicyWork::Slots &s = w.slots[size_t(b)];
        if (g.embed)
            for (int i = 0; i < s.n_text; ++i)
                add(g.embed + size_t(x.text[i]) * Hu, durow(s.text + i), size_t(Hu));
        if (dframes)
            for (int i = 0; i < s.n_obs; ++i)
                copy_rows(dframes[b] + size_t(i) * Hu, durow(s.obs + i), size_t(Hu));
        if (post) {
            for (int k = 0; k < K; ++k) {
                if (g.latents) add(g.latents + size_t(k) * Hu, durow(s.q + k), size_t(Hu));
                copy_rows(&w.dZ[size_t(k) * Hu], durow(s.z + k), size_t(Hu));
            }
            ResamplerDims rd = d.resampler;
            rd.Nf = x.n_future;
            resampler_backward(nullptr, w.dZ.data(), p.resampler, g.resampler, rd,
                               w.rs_tape[size_t(b)], w.rs, pool);
        }
        two_layer_backward(w.dst.data(), darow(s.state), p.state1, p.state2, g.state1, g.state2, 1,
                           d.Sd, Ha, Ha, w.st_tape[size_t(b)], pool);
        for (int r = 0; r < T; ++r) {  // the encoder output fed both branches: gradients add
            copy_rows(&w.denc[size_t(r) * Ha], darow(s.ap + r), size_t(Ha));
            if (post) add(&w.denc[size_t(r) * Ha], darow(s.apost + r), size_t(Ha));
        }
        action_encoder_backward(w.dxt.data(), w.denc.data(), p.enc1, p.enc2, p.enc3, g.enc1, g.enc2,
                                g.enc3, T, A, Ha, w.enc_tape[size_t(b)], pool);
    }
    return lt;
}

}  // namespace bh07::train
