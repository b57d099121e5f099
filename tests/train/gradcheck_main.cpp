// bh07_train_gradcheck OP DIR [THREADS]: runs one training layer's forward and backward on the
// arrays in DIR (raw little-endian f32 / i32 / u8 files named in DIR/manifest.json, written by
// test_layers_autograd.py) and writes its outputs beside them as out_<name>.f32.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include "core/thread_pool.h"
#include "tools/json.h"
#include "train/layers.h"
#include "train/losses.h"
#include "train/optimizer.h"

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
        const int S = dim("S"), H = dim("H"), Hk = dim("Hk"), D = dim("D");
        auto q = load<float>("q"), k = load<float>("k"), v = load<float>("v"),
             dout = load<float>("dy");
        auto mask = load<uint8_t>("mask");
        std::vector<float> out(q.size()), probs(size_t(H) * S * S), dq(q.size()), dk(k.size()),
            dv(v.size());
        train::attention_forward(out.data(), probs.data(), q.data(), k.data(), v.data(),
                                 mask.data(), S, H, Hk, D, pool);
        train::attention_backward(dq.data(), dk.data(), dv.data(), dout.data(), probs.data(),
                                  q.data(), k.data(), v.data(), S, H, Hk, D, pool);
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
            const float *gs[2] = {gW.data(), gb.data()};
            const size_t ns[2] = {gW.size(), gb.size()};
            const float f = train::clip_factor(train::global_norm(gs, ns, 2), c.max_grad_norm);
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
    } else {
        std::fprintf(stderr, "unknown op %s\n", op.c_str());
        return 2;
    }
    return 0;
}
