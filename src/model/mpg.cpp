#include "model/mpg.h"

#include <cmath>
#include <cstring>

#include "core/gemm.h"
#include "core/ops.h"
#include "core/rng.h"

namespace bh07 {

void MpgScratch::plan(Arena &a, const HParams &hp) {
    if (!hp.mpg.present) return;
    const size_t T = hp.chunk_len, Ha = hp.llm.act_dim, Hu = hp.llm.und_dim;
    clean = a.take<float>(T * Ha);
    pooled = a.take<float>(Hu);
    s = a.take<float>((T + 1) * Hu);
    o = a.take<float>((T + 1) * Hu);
    n = a.take<float>((T + 1) * Hu);
    e = a.take<float>(T * Hu);
    dirs = a.take<float>(size_t(hp.mpg.projections) * Hu);
    zero_buckets = a.take<int32_t>(T);
}

void mpg_prepare(const Model &m, MpgScratch &s, HeadsScratch &h, const float *actions, Exec &ex) {
    const HParams &hp = m.hp();
    const int T = int(hp.chunk_len), Hu = int(hp.llm.und_dim);
    for (int r = 0; r < T; ++r) s.zero_buckets[r] = 0;
    encode_actions(m, h, actions, s.zero_buckets, T, s.clean, ex);
    matmul(s.e, s.clean, m.w().mpg_act.w, m.w().mpg_act.b, T, ex);
    layer_norm(s.e, s.e, nullptr, nullptr, T, Hu, hp.mpg.ln_eps, ex.pool);
    for (int i = 0; i < Hu; ++i) {
        double sum = 0;
        for (int r = 0; r < T; ++r) sum += s.e[size_t(r) * Hu + i];
        s.pooled[i] = float(sum / T);
    }
}

void mpg_refine(const Model &m, MpgScratch &s, float *features, uint64_t seed, uint64_t dir_first,
                Exec &ex) {
    const HParams &hp = m.hp();
    const ModelWeights &w = m.w();
    const int T = int(hp.chunk_len), Hu = int(hp.llm.und_dim), M = int(hp.mpg.projections);
    const size_t row = size_t(Hu);
    std::memset(s.s, 0, sizeof(float) * row);  // the state row
    matmul(s.s + row, features, w.act_to_und.w, w.act_to_und.b, T, ex);
    matmul(s.o, s.s, w.mpg_obs.w, w.mpg_obs.b, T + 1, ex);
    layer_norm(s.n, s.o, nullptr, nullptr, T + 1, Hu, hp.mpg.ln_eps, ex.pool);

    // Sliced-Wasserstein discrepancy against the pooled clean actions (every target sample is
    // the same point, so the sorted 1-D transport is each projection's mean squared offset).
    normal_noise(seed, s.dirs, size_t(M) * row, dir_first);
    double total = 0;
    for (int k = 0; k < M; ++k) {
        float *d = s.dirs + size_t(k) * row;
        double norm = 0;
        for (int i = 0; i < Hu; ++i) norm += double(d[i]) * d[i];
        const float inv = float(1.0 / std::sqrt(norm));
        for (int i = 0; i < Hu; ++i) d[i] *= inv;
        double c = 0;
        for (int i = 0; i < Hu; ++i) c += double(s.pooled[i]) * d[i];
        double w2 = 0;
        for (int r = 0; r <= T; ++r) {
            const float *x = s.n + size_t(r) * row;
            double p = 0;
            for (int i = 0; i < Hu; ++i) p += double(x[i]) * d[i];
            w2 += (p - c) * (p - c);
        }
        total += w2 / (T + 1);
    }
    const float gate = float(std::exp(-(total / M) / double(hp.mpg.temperature)));

    float *o_act = s.o + row;  // the action rows of o, gated in place
    for (size_t i = 0; i < size_t(T) * row; ++i) o_act[i] *= gate;
    matmul(s.e, o_act, w.mpg_enh.w, w.mpg_enh.b, T, ex);
    const float lambda = hp.mpg.lambda;
    float *s_act = s.s + row;
    for (size_t i = 0; i < size_t(T) * row; ++i) s_act[i] += lambda * s.e[i];
    matmul(features, s_act, w.und_to_act.w, w.und_to_act.b, T, ex);
}

}  // namespace bh07
