#include "model/heads.h"

#include <cmath>
#include <cstring>

#include "core/gemm.h"
#include "core/ops.h"

namespace bh07 {

void HeadsScratch::plan(Arena &arena, const HParams &hp, int max_rows) {
    a = arena.take<float>(size_t(max_rows) * hp.llm.act_dim);
    cat = arena.take<float>(size_t(max_rows) * 2 * hp.llm.act_dim);
}

void timestep_sinusoid(int32_t bucket, int dim, float *out) {
    const int half = dim / 2;
    const double step = std::log(10000.0) / half;
    for (int i = 0; i < half; ++i) {
        double arg = double(bucket) * std::exp(-double(i) * step);
        out[i] = float(std::sin(arg));
        out[half + i] = float(std::cos(arg));
    }
}

void encode_state(const Model &m, HeadsScratch &s, const float *state, float *out, Exec &ex) {
    const ModelWeights &w = m.w();
    const int Ha = int(m.hp().llm.act_dim);
    matmul(s.a, state, w.state1.w, w.state1.b, 1, ex);
    relu_inplace(s.a, size_t(Ha));
    matmul(out, s.a, w.state2.w, w.state2.b, 1, ex);
}

void encode_actions(const Model &m, HeadsScratch &s, const float *x, const int32_t *bucket,
                    int rows, float *out, Exec &ex) {
    const ModelWeights &w = m.w();
    const int Ha = int(m.hp().llm.act_dim);
    matmul(s.a, x, w.act1.w, w.act1.b, rows, ex);
    for (int r = 0; r < rows; ++r) {
        float *c = s.cat + size_t(r) * 2 * Ha;
        std::memcpy(c, s.a + size_t(r) * Ha, sizeof(float) * Ha);
        // A step's rows share one bucket (prefix rows another): its Ha sines and cosines are made
        // once, not per row (per row they were about 1 % of a q8_0 step, on the calling thread).
        if (r > 0 && bucket[r] == bucket[r - 1])
            std::memcpy(c + Ha, c - Ha, sizeof(float) * Ha);  // the row before's
        else
            timestep_sinusoid(bucket[r], Ha, c + Ha);
    }
    matmul(s.a, s.cat, w.act2.w, w.act2.b, rows, ex);
    silu_inplace(s.a, size_t(rows) * Ha, ex.pool);
    matmul(out, s.a, w.act3.w, w.act3.b, rows, ex);
}

void decode_actions(const Model &m, HeadsScratch &s, const float *h, int rows, float *velocity,
                    Exec &ex) {
    const ModelWeights &w = m.w();
    const int Ha = int(m.hp().llm.act_dim);
    matmul(s.a, h, w.dec1.w, w.dec1.b, rows, ex);
    relu_inplace(s.a, size_t(rows) * Ha);
    matmul(velocity, s.a, w.dec2.w, w.dec2.b, rows, ex);
}

}  // namespace bh07
