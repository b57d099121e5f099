// bh07_train_gradcheck OP DIR [THREADS]: runs one training layer's forward and backward on the
// arrays in DIR (raw little-endian f32 / i32 / u8 files named in DIR/manifest.json, written by
// test_layers_autograd.py) and writes its outputs beside them as out_<name>.f32.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include "core/thread_pool.h"
#include "model/image_preprocess.h"
#include "model/model.h"
#include "session/session.h"
#include "tools/json.h"
#include "tools/presets.h"
#include "train/export.h"
#include "train/heads.h"
#include "train/layers.h"
#include "train/losses.h"
#include "train/mot_block.h"
#include "train/optimizer.h"
#include "train/policy_step.h"
#include "train/resampler.h"
#include "train/state_file.h"
#include "train/trainer.h"
#include "train/vision.h"

using namespace bh07;

namespace {
std::string g_dir;
std::vector<char> slurp(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<char>((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
}
template <class T>
std::vector<T> load(const std::string &name) {
    std::vector<char> b = slurp(g_dir + "/" + name + ".bin");
    std::vector<T> v(b.size() / sizeof(T));
    std::memcpy(v.data(), b.data(), v.size() * sizeof(T));
    return v;
}
void save(const std::string &name, const std::vector<float> &v) {
    std::ofstream out(g_dir + "/out_" + name + ".f32", std::ios::binary);
    out.write(reinterpret_cast<const char *>(v.data()), std::streamsize(v.size() * sizeof(float)));
}
int num(const json::Value &man, const char *k) {
    return int(man.get(k)->num);
}

train::PolicyDims policy_dims(const json::Value &man) {
    train::PolicyDims d;
    for (auto &kv : std::map<std::string, int *>{{"Hu", &d.Hu},
                                                 {"Ha", &d.Ha},
                                                 {"Fu", &d.Fu},
                                                 {"Fa", &d.Fa},
                                                 {"H", &d.H},
                                                 {"Hk", &d.Hk},
                                                 {"D", &d.D},
                                                 {"L", &d.L},
                                                 {"K", &d.K},
                                                 {"T", &d.T},
                                                 {"A", &d.A},
                                                 {"Sd", &d.Sd},
                                                 {"vocab", &d.vocab}})
        *kv.second = num(man, kv.first.c_str());
    d.eps = float(man.get("eps")->num), d.theta = float(man.get("theta")->num);
    d.resampler.K = d.K, d.resampler.Hu = d.Hu, d.resampler.heads = num(man, "r_heads");
    d.resampler.Fr = num(man, "r_Fr"), d.resampler.blocks = num(man, "r_blocks");
    return d;
}

train::LossConfig loss_config(const json::Value &man, const float *P) {
    train::LossConfig c;
    c.w_align = float(man.get("w_align")->num), c.w_norm = float(man.get("w_norm")->num);
    c.w_rank = float(man.get("w_rank")->num), c.tau = float(man.get("tau")->num);
    c.align_layers = num(man, "align_layers"), c.n = num(man, "n");
    c.P = P;
    return c;
}

train::TrainDims train_dims(const json::Value &man) {
    train::TrainDims d;
    d.policy = policy_dims(man);
    for (auto &kv : std::map<std::string, int *>{{"S", &d.vision.S},
                                                 {"p", &d.vision.p},
                                                 {"vD", &d.vision.D},
                                                 {"vF", &d.vision.F},
                                                 {"vheads", &d.vision.heads},
                                                 {"vlayers", &d.vision.layers}})
        *kv.second = num(man, kv.first.c_str());
    d.vision.Hu = d.policy.Hu;
    d.vision.ln_eps = float(man.get("ln_eps")->num);
    d.vision.conn_eps = float(man.get("conn_eps")->num);
    if (man.get("vjepa")) {  // the V-JEPA layout; the future encoder at its own side Sf
        d.vision.vjepa = true, d.vision.t = num(man, "t"), d.vision.modality = num(man, "modality");
        d.vision.rope_grid = num(man, "rope_grid");
    }
    d.future = d.vision;
    if (man.get("Sf")) d.future.S = num(man, "Sf");
    return d;
}

// Every declared tensor's value from its file (named as the tensor).
bool load_store(train::ParamStore &store) {
    for (train::Param &prm : store.all()) {
        std::vector<float> v = load<float>(prm.name);
        if (v.size() != prm.size()) {
            std::fprintf(stderr, "%s: %zu values for %zu\n", prm.name.c_str(), v.size(),
                         prm.size());
            return false;
        }
        std::copy(v.begin(), v.end(), prm.value.begin());
    }
    return true;
}

// The arenas the tapes and work spaces below are carved from (kept to the end of main).
std::vector<std::unique_ptr<Arena>> g_arenas;
template <class Fn>
void plan(Fn &&fn) {
    g_arenas.emplace_back(new Arena());
    if (!train::plan_arena(*g_arenas.back(), fn)) {
        std::fprintf(stderr, "out of memory planning an arena\n");
        std::exit(1);
    }
}
std::vector<float> to_vec(const train::Buf &b) {
    return std::vector<float>(b.begin(), b.end());
}

}  // namespace

int main(int argc, char **argv) {
    if (argc < 3) {
        std::fprintf(stderr, "usage: bh07_train_gradcheck OP DIR [THREADS]\n");
        return 2;
    }
    const std::string op = argv[1];
    g_dir = argv[2];
    ThreadPool pool(argc > 3 ? std::atoi(argv[3]) : 2);
    std::vector<char> mtext = slurp(g_dir + "/manifest.json");
    json::Value man;
    if (!json::parse(mtext.data(), mtext.size(), &man).ok()) return 1;
    auto dim = [&](const char *k) { return int(man.get(k)->num); };

    if (op == "linear") {
        const int M = dim("M"), K = dim("K"), N = dim("N");
        auto x = load<float>("x"), W = load<float>("W"), b = load<float>("b"),
             dy = load<float>("dy");
        std::vector<float> y(size_t(M) * N), dx(x.size()), dW(W.size(), 0.0f), db(b.size(), 0.0f);
        train::linear_forward(y.data(), x.data(), W.data(), b.data(), M, K, N, pool);
        train::linear_backward(dx.data(), dW.data(), db.data(), dy.data(), x.data(), W.data(), M, K,
                               N, pool);
        save("y", y), save("dx", dx), save("dW", dW), save("db", db);
    } else if (op == "rmsnorm" || op == "layernorm" || op == "layernorm_plain") {
        const int M = dim("M"), K = dim("K");
        auto x = load<float>("x"), w = load<float>("w"), b = load<float>("b"),
             dy = load<float>("dy");
        std::vector<float> y(x.size()), dx(x.size()), dw(K, 0.0f), db(K, 0.0f), mean(M), rstd(M);
        const float eps = float(man.get("eps")->num);
        if (op == "rmsnorm") {
            train::rmsnorm_forward(y.data(), rstd.data(), x.data(), w.data(), M, K, eps, pool);
            train::rmsnorm_backward(dx.data(), dw.data(), dy.data(), x.data(), w.data(),
                                    rstd.data(), M, K, pool);
        } else {
            const bool affine = op == "layernorm";
            train::layernorm_forward(y.data(), mean.data(), rstd.data(), x.data(),
                                     affine ? w.data() : nullptr, affine ? b.data() : nullptr, M, K,
                                     eps, pool);
            train::layernorm_backward(
                dx.data(), affine ? dw.data() : nullptr, affine ? db.data() : nullptr, dy.data(),
                x.data(), affine ? w.data() : nullptr, mean.data(), rstd.data(), M, K, pool);
        }
        save("y", y), save("dx", dx), save("dw", dw), save("db", db);
    } else if (op == "swiglu") {
        auto g = load<float>("g"), u = load<float>("u"), dh = load<float>("dy");
        std::vector<float> h(g.size()), dg(g.size()), du(g.size());
        train::swiglu_forward(h.data(), g.data(), u.data(), g.size());
        train::swiglu_backward(dg.data(), du.data(), dh.data(), g.data(), u.data(), g.size());
        save("y", h), save("dg", dg), save("du", du);
    } else if (op == "gelu") {
        auto x = load<float>("x"), dy = load<float>("dy");
        std::vector<float> y(x.size()), dx(x.size());
        train::gelu_forward(y.data(), x.data(), x.size());
        train::gelu_backward(dx.data(), dy.data(), x.data(), x.size());
        save("y", y), save("dx", dx);
    } else if (op == "rope") {
        const int S = dim("S"), Hh = dim("H"), D = dim("D");
        auto x = load<float>("x"), dy = load<float>("dy"), cs = load<float>("cos"),
             sn = load<float>("sin");
        auto pos = load<int32_t>("pos");
        train::rope_forward(x.data(), pos.data(), cs.data(), sn.data(), S, Hh, D);
        train::rope_backward(dy.data(), pos.data(), cs.data(), sn.data(), S, Hh, D);
        save("y", x), save("dx", dy);
    } else if (op == "attention") {
        const int Sq = dim("Sq"), Sk = dim("Sk"), H = dim("H"), Hk = dim("Hk"), D = dim("D");
        auto q = load<float>("q"), k = load<float>("k"), v = load<float>("v"),
             dout = load<float>("dy");
        auto mask = load<uint8_t>("mask");
        std::vector<float> out(q.size()), probs(size_t(H) * Sq * Sk), dq(q.size()), dk(k.size()),
            dv(v.size());
        train::attention_forward(out.data(), probs.data(), q.data(), k.data(), v.data(),
                                 mask.data(), Sq, Sk, H, Hk, D, train::AttnBlocks(), pool);
        std::vector<float> scratch(size_t(pool.size()) * Sq * Sk);
        train::attention_backward(dq.data(), dk.data(), dv.data(), dout.data(), probs.data(),
                                  q.data(), k.data(), v.data(), Sq, Sk, H, Hk, D,
                                  train::AttnBlocks(), scratch.data(), pool);
        save("y", out), save("dq", dq), save("dk", dk), save("dv", dv);
    } else if (op == "flow_loss" || op == "align") {
        auto a = load<float>("a"), b = load<float>("b");
        std::vector<float> da(a.size(), 0.0f), db(b.size(), 0.0f);
        float value;
        if (op == "flow_loss") {
            auto m = load<float>("m");
            value = train::flow_loss(a.data(), b.data(), m.data(), a.size(), 1.0f, da.data());
        } else {
            value = train::align_loss(a.data(), b.data(), a.size(), 1.0f, da.data(), db.data());
        }
        save("value", {value}), save("da", da), save("db", db);
    } else if (op == "norm_reg" || op == "rank_reg") {
        const int M = dim("M"), D = dim("D");
        auto h = load<float>("h");
        std::vector<float> dh(h.size(), 0.0f);
        float value;
        if (op == "norm_reg") {
            value = train::norm_reg(h.data(), M, D, float(man.get("tau")->num), 1.0f, dh.data());
        } else {
            const int n = dim("n");
            auto P = load<float>("P");
            train::RankWork *w = train::rank_work_create(M, D, n);
            value = train::rank_reg(h.data(), P.data(), M, D, n, 1.0f, dh.data(), w);
            train::rank_work_free(w);
        }
        save("value", {value}), save("dh", dh);
    } else if (op == "adamw") {
        // Steps of: g = p - target for a 2-D weight and a 1-D bias, clipped together, then AdamW
        // with the schedule (the tensors' gradients are what torch computes identically).
        auto W = load<float>("W"), b = load<float>("b"), tW = load<float>("tW"),
             tb = load<float>("tb");
        train::OptimConfig c;
        c.total_steps = uint64_t(dim("steps"));
        c.warmup_steps = uint64_t(dim("warmup"));
        c.lr = man.get("lr")->num;
        c.weight_decay = man.get("wd")->num;
        c.max_grad_norm = man.get("clip")->num;
        std::vector<float> gW(W.size()), gb(b.size()), mW(W.size(), 0.f), vW(W.size(), 0.f),
            mb(b.size(), 0.f), vb(b.size(), 0.f), lrs;
        for (uint64_t k = 0; k < c.total_steps; ++k) {
            for (size_t i = 0; i < W.size(); ++i) gW[i] = W[i] - tW[i];
            for (size_t i = 0; i < b.size(); ++i) gb[i] = b[i] - tb[i];
            const double norm = std::sqrt(train::sum_of_squares(gW.data(), gW.size()) +
                                          train::sum_of_squares(gb.data(), gb.size()));
            const float f = train::clip_factor(norm, c.max_grad_norm);
            if (f < 1.0f) {
                for (float &x : gW) x *= f;
                for (float &x : gb) x *= f;
            }
            const double lr = train::lr_at(c, k);
            lrs.push_back(float(lr));
            train::adamw_update(W.data(), gW.data(), mW.data(), vW.data(), W.size(), k + 1, lr, c,
                                true);
            train::adamw_update(b.data(), gb.data(), mb.data(), vb.data(), b.size(), k + 1, lr, c,
                                false);
        }
        save("W", W), save("b", b), save("lr", lrs);
    } else if (op == "mot") {
        // L MoT layers and the final norms; loss = sum(dy_e * y_e): gradients of everything.
        train::MotDims d;
        d.S = dim("S"), d.H = dim("H"), d.Hk = dim("Hk"), d.D = dim("D");
        d.eps = float(man.get("eps")->num);
        d.blocks = train::AttnBlocks(), d.area = d.max_area = size_t(d.S) * d.S;  // one block
        const int L = dim("L");
        const char *names[11] = {"in_norm", "q",         "k",    "v",  "o",   "q_norm",
                                 "k_norm",  "post_norm", "gate", "up", "down"};
        std::vector<std::vector<float>> w[2], gw[2];
        std::vector<float> x[2], dy[2], fin[2], gfin[2];
        std::vector<int32_t> slot[2];
        for (int e = 0; e < 2; ++e) {
            d.M[e] = dim(e ? "Ma" : "Mu"), d.W[e] = dim(e ? "Wa" : "Wu"),
            d.F[e] = dim(e ? "Fa" : "Fu");
            x[e] = load<float>("x" + std::to_string(e));
            dy[e] = load<float>("dy" + std::to_string(e));
            slot[e] = load<int32_t>("slot" + std::to_string(e));
            fin[e] = load<float>("final" + std::to_string(e));
            gfin[e].assign(fin[e].size(), 0.0f);
            for (int l = 0; l < L; ++l)
                for (const char *n : names) {
                    w[e].push_back(
                        load<float>("L" + std::to_string(l) + "E" + std::to_string(e) + "_" + n));
                    gw[e].push_back(std::vector<float>(w[e].back().size(), 0.0f));
                }
        }
        auto pos = load<int32_t>("pos");
        auto cs = load<float>("cos"), sn = load<float>("sin");
        auto mask = load<uint8_t>("mask");
        std::vector<train::MotTape> tapes(static_cast<size_t>(L));
        train::MotScratch scr;
        plan([&](Arena &a) {
            for (auto &t : tapes) t.carve(a, d);
            scr.carve(a, d, pool.size());
        });
        std::vector<float> act[2][2];  // ping-pong activations per expert
        for (int e = 0; e < 2; ++e)
            for (auto &a : act[e]) a.resize(x[e].size());
        auto params = [&](int l, int e) {
            auto at = [&](int i) { return w[e][size_t(l) * 11 + size_t(i)].data(); };
            return train::ExpertParams{at(0), at(1), at(2), at(3), at(4), at(5),
                                       at(6), at(7), at(8), at(9), at(10)};
        };
        auto grads = [&](int l, int e) {
            auto at = [&](int i) { return gw[e][size_t(l) * 11 + size_t(i)].data(); };
            return train::ExpertGrads{at(0), at(1), at(2), at(3), at(4), at(5),
                                      at(6), at(7), at(8), at(9), at(10)};
        };
        std::vector<std::vector<float>> inputs[2];  // each layer's input, per expert
        std::vector<float> cur[2] = {x[0], x[1]};
        for (int l = 0; l < L; ++l) {
            train::ExpertParams p[2] = {params(l, 0), params(l, 1)};
            for (int e = 0; e < 2; ++e) inputs[e].push_back(cur[e]);
            const float *xin[2] = {cur[0].data(), cur[1].data()};
            float *yout[2] = {act[0][0].data(), act[1][0].data()};
            const int32_t *sl[2] = {slot[0].data(), slot[1].data()};
            train::mot_block_forward(yout, xin, sl, p, d, pos.data(), cs.data(), sn.data(),
                                     mask.data(), tapes[size_t(l)], scr, pool);
            for (int e = 0; e < 2; ++e) cur[e] = act[e][0];
        }
        std::vector<float> y[2], rstd[2], dcur[2];
        for (int e = 0; e < 2; ++e) {
            y[e].resize(cur[e].size()), rstd[e].resize(size_t(d.M[e])),
                dcur[e].resize(cur[e].size());
            train::rmsnorm_forward(y[e].data(), rstd[e].data(), cur[e].data(), fin[e].data(),
                                   d.M[e], d.W[e], d.eps, pool);
            train::rmsnorm_backward(dcur[e].data(), gfin[e].data(), dy[e].data(), cur[e].data(),
                                    fin[e].data(), rstd[e].data(), d.M[e], d.W[e], pool);
        }
        for (int l = L - 1; l >= 0; --l) {
            train::ExpertParams p[2] = {params(l, 0), params(l, 1)};
            train::ExpertGrads g[2] = {grads(l, 0), grads(l, 1)};
            float *dxo[2] = {act[0][1].data(), act[1][1].data()};
            const float *dyi[2] = {dcur[0].data(), dcur[1].data()};
            const int32_t *sl[2] = {slot[0].data(), slot[1].data()};
            const float *xin[2] = {inputs[0][size_t(l)].data(), inputs[1][size_t(l)].data()};
            train::mot_block_backward(dxo, dyi, xin, sl, p, g, d, pos.data(), cs.data(), sn.data(),
                                      tapes[size_t(l)], scr, pool);
            for (int e = 0; e < 2; ++e) dcur[e] = act[e][1];
        }
        for (int e = 0; e < 2; ++e) {
            const std::string E = std::to_string(e);
            save("y" + E, y[e]), save("dx" + E, dcur[e]), save("final" + E, gfin[e]);
            for (int l = 0; l < L; ++l)
                for (int i = 0; i < 11; ++i)
                    save("L" + std::to_string(l) + "E" + E + "_" + names[i],
                         gw[e][size_t(l) * 11 + size_t(i)]);
        }
    } else if (op == "heads") {
        const int T = dim("T"), A = dim("A"), Sd = dim("Sd"), Ha = dim("Ha");
        std::map<std::string, std::vector<float>> w, gw;
        for (const char *n : {"s1w", "s1b", "s2w", "s2b", "e1w", "e1b", "e2w", "e2b", "e3w", "e3b",
                              "d1w", "d1b", "d2w", "d2b"}) {
            w[n] = load<float>(n);
            gw[n].assign(w[n].size(), 0.0f);
        }
        auto P = [&](const char *a, const char *b) {
            return train::LinearParams{w[a].data(), w[b].data()};
        };
        auto G = [&](const char *a, const char *b) {
            return train::LinearGrads{gw[a].data(), gw[b].data()};
        };
        auto state = load<float>("state"), x = load<float>("x"), h = load<float>("h");
        auto bucket = load<int32_t>("bucket");
        auto dys = load<float>("dys"), dye = load<float>("dye"), dyd = load<float>("dyd");
        std::vector<float> ys(static_cast<size_t>(Ha)), ye(size_t(T) * Ha), yd(size_t(T) * A),
            dstate(state.size()), dx(x.size()), dh(h.size());
        train::TwoLayerTape ts, td;
        train::ActionEncoderTape te;
        plan([&](Arena &a) {
            ts.carve(a, 1, Sd, Ha), td.carve(a, T, Ha, Ha), te.carve(a, T, A, Ha);
        });
        train::two_layer_forward(ys.data(), state.data(), P("s1w", "s1b"), P("s2w", "s2b"), 1, Sd,
                                 Ha, Ha, ts, pool);
        train::two_layer_backward(dstate.data(), dys.data(), P("s1w", "s1b"), P("s2w", "s2b"),
                                  G("s1w", "s1b"), G("s2w", "s2b"), 1, Sd, Ha, Ha, ts, pool);
        train::action_encoder_forward(ye.data(), x.data(), bucket.data(), P("e1w", "e1b"),
                                      P("e2w", "e2b"), P("e3w", "e3b"), T, A, Ha, te, pool);
        train::action_encoder_backward(dx.data(), dye.data(), P("e1w", "e1b"), P("e2w", "e2b"),
                                       P("e3w", "e3b"), G("e1w", "e1b"), G("e2w", "e2b"),
                                       G("e3w", "e3b"), T, A, Ha, te, pool);
        train::two_layer_forward(yd.data(), h.data(), P("d1w", "d1b"), P("d2w", "d2b"), T, Ha, Ha,
                                 A, td, pool);
        train::two_layer_backward(dh.data(), dyd.data(), P("d1w", "d1b"), P("d2w", "d2b"),
                                  G("d1w", "d1b"), G("d2w", "d2b"), T, Ha, Ha, A, td, pool);
        save("ys", ys), save("ye", ye), save("yd", yd);
        save("dstate", dstate), save("dx", dx), save("dh", dh);
        for (auto &kv : gw) save(kv.first, kv.second);
    } else if (op == "vision") {
        train::VisionDims d;
        d.S = dim("S"), d.p = dim("p"), d.D = dim("D"), d.F = dim("F"), d.heads = dim("heads");
        d.layers = dim("layers"), d.Hu = dim("Hu");
        d.ln_eps = float(man.get("ln_eps")->num), d.conn_eps = float(man.get("conn_eps")->num);
        // The V-JEPA layout: tubelets of t frames, 3-D RoPE, modality embedding, final norm.
        if (man.get("vjepa")) {
            d.vjepa = true, d.t = dim("t"), d.modality = dim("modality") != 0;
            d.rope_grid = dim("rope_grid");
        }
        std::map<std::string, std::vector<float>> w, gw;
        auto get = [&](const std::string &n) {
            w[n] = load<float>(n);
            gw[n].assign(w[n].size(), 0.0f);
            return std::make_pair(w[n].data(), gw[n].data());
        };
        train::VisionParams P;
        train::VisionGrads G;
        if (!d.vjepa) {
            std::tie(P.cls, G.cls) = get("cls");
            std::tie(P.pos, G.pos) = get("pos");
        } else if (d.modality) {
            std::tie(P.modality, G.modality) = get("modality");
        }
        std::tie(P.patch_w, G.patch_w) = get("patch_w");
        std::tie(P.patch_b, G.patch_b) = get("patch_b");
        const char *ln[14] = {"n1w", "n1b", "qkvw", "qkvb", "projw", "projb", "ls1",
                              "n2w", "n2b", "fc1w", "fc1b", "fc2w",  "fc2b",  "ls2"};
        for (int l = 0; l < d.layers; ++l) {
            const float *pw[14] = {};
            float *pg[14] = {};
            for (int i = 0; i < 14; ++i)
                if (!d.vjepa || (i != 6 && i != 13))  // V-JEPA has no layer scale
                    std::tie(pw[i], pg[i]) = get("L" + std::to_string(l) + "_" + ln[i]);
            P.layers.push_back({pw[0], pw[1], pw[2], pw[3], pw[4], pw[5], pw[6], pw[7], pw[8],
                                pw[9], pw[10], pw[11], pw[12], pw[13]});
            G.layers.push_back({pg[0], pg[1], pg[2], pg[3], pg[4], pg[5], pg[6], pg[7], pg[8],
                                pg[9], pg[10], pg[11], pg[12], pg[13]});
        }
        if (d.vjepa) {
            std::tie(P.fn_w, G.fn_w) = get("fn_w");
            std::tie(P.fn_b, G.fn_b) = get("fn_b");
        }
        std::tie(P.cln_w, G.cln_w) = get("cln_w");
        std::tie(P.cln_b, G.cln_b) = get("cln_b");
        std::tie(P.c1w, G.c1w) = get("c1w");
        std::tie(P.c1b, G.c1b) = get("c1b");
        std::tie(P.c2w, G.c2w) = get("c2w");
        std::tie(P.c2b, G.c2b) = get("c2b");
        auto image = load<float>("image"), dout = load<float>("dy");
        std::vector<float> out(size_t(d.T()) * d.Hu), dimage(image.size());
        train::VisionTape tape;
        train::VisionScratch vs;
        plan([&](Arena &a) { tape.carve(a, d), vs.carve(a, d, pool.size()); });
        const size_t frame = size_t(3) * d.S * d.S;
        const float *clip[kMaxTubelet];
        for (int k = 0; k < d.t; ++k) clip[k] = image.data() + size_t(k) * frame;
        train::vision_forward(out.data(), clip, P, d, tape, vs, pool);
        train::vision_backward(dimage.data(), dout.data(), P, G, d, tape, vs, pool);
        save("y", out), save("dimage", dimage);
        for (auto &kv : gw) save(kv.first, kv.second);
    } else if (op == "resampler") {
        train::ResamplerDims d;
        d.K = dim("K"), d.Nf = dim("Nf"), d.Hu = dim("Hu"), d.heads = dim("heads");
        d.Fr = dim("Fr"), d.blocks = dim("blocks");
        std::map<std::string, std::vector<float>> w, gw;
        auto get = [&](const std::string &n) {
            w[n] = load<float>(n);
            gw[n].assign(w[n].size(), 0.0f);
            return std::make_pair(w[n].data(), gw[n].data());
        };
        train::ResamplerParams P;
        train::ResamplerGrads G;
        std::tie(P.queries, G.queries) = get("queries");
        const char *names[24] = {
            "ln_q.weight",    "ln_q.bias",      "ln_kv.weight", "ln_kv.bias",     "cross_q.weight",
            "cross_q.bias",   "cross_k.weight", "cross_k.bias", "cross_v.weight", "cross_v.bias",
            "cross_o.weight", "cross_o.bias",   "ln_s.weight",  "ln_s.bias",      "self_qkv.weight",
            "self_qkv.bias",  "self_o.weight",  "self_o.bias",  "ln_m.weight",    "ln_m.bias",
            "fc1.weight",     "fc1.bias",       "fc2.weight",   "fc2.bias"};
        for (int b = 0; b < d.blocks; ++b) {
            const float *pw[24];
            float *pg[24];
            for (int i = 0; i < 24; ++i)
                std::tie(pw[i], pg[i]) = get("blocks." + std::to_string(b) + "." + names[i]);
            P.blocks.push_back({pw[0],  pw[1],  pw[2],  pw[3],  pw[4],  pw[5],  pw[6],  pw[7],
                                pw[8],  pw[9],  pw[10], pw[11], pw[12], pw[13], pw[14], pw[15],
                                pw[16], pw[17], pw[18], pw[19], pw[20], pw[21], pw[22], pw[23]});
            G.blocks.push_back({pg[0],  pg[1],  pg[2],  pg[3],  pg[4],  pg[5],  pg[6],  pg[7],
                                pg[8],  pg[9],  pg[10], pg[11], pg[12], pg[13], pg[14], pg[15],
                                pg[16], pg[17], pg[18], pg[19], pg[20], pg[21], pg[22], pg[23]});
        }
        std::tie(P.lno_w, G.lno_w) = get("ln_out.weight");
        std::tie(P.lno_b, G.lno_b) = get("ln_out.bias");
        auto future = load<float>("future"), dZ = load<float>("dy");
        std::vector<float> Z(size_t(d.K) * d.Hu), dfuture(future.size());
        train::ResamplerTape tape;
        train::ResamplerScratch rs;
        plan([&](Arena &a) { tape.carve(a, d), rs.carve(a, d, pool.size()); });
        train::resampler_forward(Z.data(), future.data(), P, d, tape, rs, pool);
        train::resampler_backward(dfuture.data(), dZ.data(), P, G, d, tape, rs, pool);
        save("y", Z), save("dfuture", dfuture);
        for (auto &kv : gw) save(kv.first, kv.second);
    } else if (op == "policy") {
        // The packed dual-branch step of train_ref.py, bound by the trainer's own tensor names.
        train::PolicyDims d = policy_dims(man);
        train::ParamStore store;
        train::declare_policy_params(store, d);
        if (!load_store(store)) return 1;
        train::PolicyParams P;
        train::PolicyGrads G;
        train::bind_policy(store, d, &P, &G);
        const size_t B = size_t(dim("B"));
        std::vector<train::TrainSample> batch(B);
        std::vector<std::vector<int32_t>> text(B);
        std::vector<std::vector<float>> fr(B), fu(B), st(B), a(B), eps(B), mk(B), dframes(B);
        std::vector<float *> dfp(B);
        train::PolicyLimits lim{int(B), 0, 0, 0};
        for (size_t b = 0; b < B; ++b) {
            const std::string s = std::to_string(b);
            train::TrainSample &x = batch[b];
            text[b] = load<int32_t>("text" + s), fr[b] = load<float>("frames" + s);
            fu[b] = load<float>("future" + s), st[b] = load<float>("state" + s);
            a[b] = load<float>("a" + s), eps[b] = load<float>("eps" + s);
            mk[b] = load<float>("mask" + s);
            x.text = text[b].data(), x.n_text = int(text[b].size());
            x.frames = fr[b].data(), x.n_obs = int(fr[b].size() / size_t(d.Hu));
            x.future = fu[b].data(), x.n_future = int(fu[b].size() / size_t(d.Hu));
            x.state = st[b].data(), x.a = a[b].data(), x.eps = eps[b].data(), x.mask = mk[b].data();
            x.t = load<float>("t" + s)[0];
            if (const json::Value *dl = man.get("delay" + s)) x.delay = int(dl->num);
            dframes[b].resize(fr[b].size()), dfp[b] = dframes[b].data();
            lim.text = std::max(lim.text, x.n_text), lim.obs = std::max(lim.obs, x.n_obs);
            lim.future = std::max(lim.future, x.n_future);
        }
        auto proj = load<float>("P");
        const train::LossConfig c = loss_config(man, proj.data());
        train::PolicyWork work;
        plan([&](Arena &ar) { work.carve(ar, d, c, lim, pool.size()); });
        const train::LossTerms lt =
            train::policy_step(batch.data(), int(B), P, G, d, c, dfp.data(), work, pool);
        save("terms", {lt.fm_prior, lt.fm_post, lt.align, lt.norm, lt.rank, lt.total});
        for (size_t b = 0; b < B; ++b) save("dframes" + std::to_string(b), dframes[b]);
        for (train::Param &prm : store.all()) save(prm.name, to_vec(prm.grad));
    } else if (op == "export") {
        // The trainer's tensors written as a runtime model; the runtime's latents and one-step
        // velocity on it against the trainer's own prior branch on the same inputs.
        const train::TrainDims d = train_dims(man);
        train::ParamStore store;
        train::declare_params(store, d);
        if (!load_store(store)) return 1;
        HParams hp;  // the manifest's preset (tiny, or toy: one view, 7-pixel patches)
        const json::Value *preset = man.get("preset");
        preset_hparams(preset ? preset->str : "tiny", &hp);
        const std::string path = g_dir + "/exported.gguf";
        Status st = train::export_model(path, hp, store);
        std::unique_ptr<Model> model;
        if (st.ok()) st = Model::load(path.c_str(), false, &model);
        std::unique_ptr<Session> sess;
        if (st.ok()) st = Session::create(*model, 2, 0, &sess);
        if (!st.ok()) {
            std::fprintf(stderr, "export: %s\n", st.message);
            return 1;
        }
        auto text = load<int32_t>("text0");
        auto state = load<float>("state0"), eps = load<float>("eps0");
        auto rgb = load<uint8_t>("rgb");  // W x H images, one per view
        const uint32_t W = uint32_t(dim("imgW")), H = uint32_t(dim("imgH")), V = hp.n_views;
        const size_t one = size_t(W) * H * 3;
        st = sess->push_tokens(text.data(), text.size());
        for (uint32_t v = 0; st.ok() && v < V; ++v)
            st = sess->push_image(v, W, H, 0, rgb.data() + v * one);
        if (st.ok()) st = sess->push_state(state.data(), state.size());
        if (st.ok()) st = sess->forward_latents();
        std::vector<float> lat(size_t(hp.n_latents) * hp.llm.und_dim), act(eps.size());
        std::vector<float> chunk(eps.size());  // a whole sampled chunk: 4 Euler steps
        const uint32_t kSteps = 4;
        if (st.ok()) st = sess->get_latents(lat.data(), lat.size());
        if (st.ok())
            st = sess->sample_actions(1, 0, eps.data(), nullptr, 0, act.data(), act.size());
        if (st.ok())
            st =
                sess->sample_actions(kSteps, 0, eps.data(), nullptr, 0, chunk.data(), chunk.size());
        if (!st.ok()) {
            std::fprintf(stderr, "runtime: %s\n", st.message);
            return 1;
        }
        for (size_t i = 0; i < act.size(); ++i) act[i] -= eps[i];  // x1 - x0 = v at t = 0
        // The trainer's prior branch: the runtime's preprocessing, its window (n_frames frames
        // per view, the oldest repeated, frame-major), t = 0 so x_t is the noise and the bucket 0.
        Arena counting, arena;
        ResizeScratch rs;
        rs.plan(counting, hp.vit);
        arena.allocate(counting.used());
        rs.plan(arena, hp.vit);
        std::vector<std::vector<float>> img(V);
        for (uint32_t v = 0; v < V; ++v) {
            img[v].resize(size_t(3) * hp.vit.image_size * hp.vit.image_size);
            preprocess_image(rgb.data() + size_t(v) * one, W, H, size_t(W) * 3, hp.vit, rs,
                             img[v].data());
        }
        train::ParamStore &ps = store;
        train::PolicyParams P;
        train::PolicyGrads G;
        train::bind_policy(ps, d.policy, &P, &G);
        train::VisionParams vp;
        train::VisionGrads vg;
        train::bind_vision_params(ps, "", d.vision, d.policy.Hu, &vp, &vg);
        const int T = d.vision.T(), Hu = d.policy.Hu;
        train::TrainSample x;
        const int n_img = int(V * hp.n_frames);
        std::vector<float> ones(eps.size(), 1.0f), frames(size_t(n_img) * T * Hu);
        x.text = text.data(), x.n_text = int(text.size()), x.state = state.data();
        x.eps = eps.data(), x.a = eps.data(), x.t = 0.0f, x.mask = ones.data();
        train::VisionTape tape;
        train::VisionScratch vs;
        plan([&](Arena &a) { tape.carve(a, d.vision), vs.carve(a, d.vision, pool.size()); });
        for (int i = 0; i < n_img; ++i) {  // frame-major: frame f of view v is image f * V + v
            const float *one[1] = {img[size_t(i) % V].data()};
            train::vision_forward(&frames[size_t(i) * T * Hu], one, vp, d.vision, tape, vs, pool);
        }
        x.frames = frames.data(), x.n_obs = n_img * T;
        x.future = frames.data(), x.n_future = T;
        auto proj = load<float>("P");
        const train::LossConfig c = loss_config(man, proj.data());
        train::PolicyOutputs out;
        train::PolicyWork work;
        const train::PolicyLimits lim{1, x.n_text, x.n_obs, x.n_future};
        plan([&](Arena &a) { work.carve(a, d.policy, c, lim, pool.size()); });
        train::policy_step(&x, 1, P, G, d.policy, c, nullptr, work, pool, &out);
        float dl = 0, dv = 0;
        for (size_t i = 0; i < lat.size(); ++i)
            dl = std::max(dl, std::fabs(lat[i] - out.latents[i]));
        for (size_t i = 0; i < act.size(); ++i)
            dv = std::max(dv, std::fabs(act[i] - out.velocity[i]));
        // The trainer's own sampler: Euler from the noise over t = i / 4, its prior velocity at
        // (x, t) being policy_step's with a = eps = x (so x_t = x whatever t).
        std::vector<float> xs = eps;
        for (uint32_t i = 0; i < kSteps; ++i) {
            x.eps = xs.data(), x.a = xs.data(), x.t = float(i) / float(kSteps);
            train::PolicyOutputs o;
            train::policy_step(&x, 1, P, G, d.policy, c, nullptr, work, pool, &o);
            for (size_t j = 0; j < xs.size(); ++j) xs[j] += (1.0f / float(kSteps)) * o.velocity[j];
        }
        float da = 0;
        for (size_t i = 0; i < xs.size(); ++i) da = std::max(da, std::fabs(xs[i] - chunk[i]));
        std::printf(
            "exported model: runtime vs trainer max |diff| latents %.3g, velocity %.3g, "
            "sampled chunk (%u steps) %.3g\n",
            double(dl), double(dv), kSteps, double(da));
        return dl <= 1e-5f && dv <= 1e-5f && da <= 1e-5f ? 0 : 3;
    } else if (op == "train") {
        // Steps of the whole trainer on one batch of images: the final value of every tensor.
        const train::TrainDims d = train_dims(man);
        train::ParamStore store;
        train::declare_params(store, d);
        if (!load_store(store)) return 1;
        auto proj = load<float>("P");
        const train::LossConfig c = loss_config(man, proj.data());
        train::OptimConfig o;
        o.total_steps = uint64_t(dim("steps")), o.lr = man.get("lr")->num;
        o.weight_decay = man.get("wd")->num, o.max_grad_norm = man.get("clip")->num;
        const size_t B = size_t(dim("B"));
        std::vector<train::ImageSample> batch(B);
        const size_t img = size_t(3) * d.vision.S * d.vision.S;
        const size_t fimg = size_t(3) * d.future.S * d.future.S;
        std::vector<std::vector<int32_t>> text(B);
        std::vector<std::vector<float>> images(B), future(B), st(B), a(B), eps(B), mk(B);
        train::TrainLimits lim;
        lim.batch = int(B), lim.views = man.get("V") ? dim("V") : 1;
        for (size_t b = 0; b < B; ++b) {
            const std::string s = std::to_string(b);
            train::ImageSample &x = batch[b];
            images[b] = load<float>("images" + s), future[b] = load<float>("future_images" + s);
            x.images = images[b].data(), x.n_images = int(images[b].size() / img);
            x.future_images = future[b].data(), x.n_future = int(future[b].size() / fimg);
            text[b] = load<int32_t>("text" + s), st[b] = load<float>("state" + s);
            a[b] = load<float>("a" + s), eps[b] = load<float>("eps" + s);
            mk[b] = load<float>("mask" + s);
            x.s.text = text[b].data(), x.s.n_text = int(text[b].size()), x.s.state = st[b].data();
            x.s.a = a[b].data(), x.s.eps = eps[b].data(), x.s.mask = mk[b].data();
            x.s.t = load<float>("t" + s)[0];
            lim.text = std::max(lim.text, x.s.n_text),
            lim.images = std::max(lim.images, x.n_images);
            lim.future = std::max(lim.future, x.n_future);
        }
        // The straight run; with resume_at, also a run stopped there, saved, reloaded into a new
        // store and trainer and continued, which must end bitwise where the straight one did.
        train::ParamStore initial;
        train::declare_params(initial, d);
        for (size_t i = 0; i < store.all().size(); ++i)
            std::copy(store.all()[i].value.begin(), store.all()[i].value.end(),
                      initial.all()[i].value.begin());
        train::Trainer trainer(store, d, c, o, lim, pool);
        if (!trainer.ok() || !trainer.fits(batch.data(), int(B))) {
            std::fprintf(stderr, "trainer: %s\n",
                         trainer.ok() ? "the batch does not fit" : "out of memory");
            return 1;
        }
        std::vector<float> totals;
        for (uint64_t k = 0; k < o.total_steps; ++k)
            totals.push_back(trainer.step(batch.data(), int(B), pool).total);
        save("totals", totals);
        for (train::Param &prm : store.all()) save(prm.name, to_vec(prm.value));
        if (const json::Value *at = man.get("resume_at")) {
            const uint64_t stop = uint64_t(at->num);
            train::Trainer first(initial, d, c, o, lim, pool);
            for (uint64_t k = 0; k < stop; ++k) first.step(batch.data(), int(B), pool);
            const std::string path = g_dir + "/state.gguf";
            train::StateInfo info;
            info.steps_done = first.steps_done();
            Status st = train::save_state(path, initial, info);
            train::ParamStore resumed;
            train::declare_params(resumed, d);
            if (st.ok()) st = train::load_state(path, resumed, &info);
            const uint64_t done = info.steps_done;
            if (!st.ok()) {
                std::fprintf(stderr, "state file: %s\n", st.message);
                return 1;
            }
            train::Trainer second(resumed, d, c, o, lim, pool);
            second.set_steps_done(done);
            for (uint64_t k = done; k < o.total_steps; ++k) second.step(batch.data(), int(B), pool);
            for (size_t i = 0; i < store.all().size(); ++i) {
                const train::Param &x = store.all()[i], &y = resumed.all()[i];
                if (to_vec(x.value) != to_vec(y.value) || to_vec(x.m) != to_vec(y.m) ||
                    to_vec(x.v) != to_vec(y.v)) {
                    std::printf("resume: %s differs from the straight run\n", x.name.c_str());
                    return 3;
                }
            }
            std::printf(
                "resume at step %llu: every tensor and moment bitwise as the straight run\n",
                (unsigned long long)stop);
        }
    } else {
        std::fprintf(stderr, "unknown op %s\n", op.c_str());
        return 2;
    }
    return 0;
}
