// AArch64 NEON forms of the attention inner loops (NEON is part of AArch64: no extra flags; called
// only on the NEON path and when head_dim is a multiple of 4). The same structure as the AVX2
// forms at 4 lanes: several independent FMA chains per key group, sums in a fixed order, so
// results never depend on threads; the pair kernels give the single kernels' bits.
#include <cmath>

#include "core/attention.h"

#if defined(BH07_HAVE_NEON_TU)
#include <arm_neon.h>

namespace bh07::attention_detail {

// Four keys at a time, two chains each (8 dims a step, then a last 4): eight independent chains.
void scores_neon(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                 int n, int head_dim, float scale) {
    int j = 0;
    for (; j + 4 <= n; j += 4) {
        const float *kr[4];
        for (int t = 0; t < 4; ++t) kr[t] = k + size_t(keys[j + t]) * ks;
        float32x4_t a[4], b[4];
        for (int t = 0; t < 4; ++t) a[t] = b[t] = vdupq_n_f32(0.0f);
        int i = 0;
        for (; i + 8 <= head_dim; i += 8) {
            const float32x4_t q0 = vld1q_f32(q + i), q1 = vld1q_f32(q + i + 4);
            for (int t = 0; t < 4; ++t) {
                a[t] = vfmaq_f32(a[t], q0, vld1q_f32(kr[t] + i));
                b[t] = vfmaq_f32(b[t], q1, vld1q_f32(kr[t] + i + 4));
            }
        }
        if (i < head_dim) {
            const float32x4_t q0 = vld1q_f32(q + i);
            for (int t = 0; t < 4; ++t) a[t] = vfmaq_f32(a[t], q0, vld1q_f32(kr[t] + i));
        }
        for (int t = 0; t < 4; ++t) scores[j + t] = vaddvq_f32(vaddq_f32(a[t], b[t])) * scale;
    }
    for (; j < n; ++j) {
        const float *kr = k + size_t(keys[j]) * ks;
        float32x4_t a = vdupq_n_f32(0.0f), b = vdupq_n_f32(0.0f);
        int i = 0;
        for (; i + 8 <= head_dim; i += 8) {
            a = vfmaq_f32(a, vld1q_f32(q + i), vld1q_f32(kr + i));
            b = vfmaq_f32(b, vld1q_f32(q + i + 4), vld1q_f32(kr + i + 4));
        }
        if (i < head_dim) a = vfmaq_f32(a, vld1q_f32(q + i), vld1q_f32(kr + i));
        scores[j] = vaddvq_f32(vaddq_f32(a, b)) * scale;
    }
}

// scores_neon for two queries: two keys at a time, each score the same two chains and tail, so
// the same bits; every K load feeds both queries.
void scores_pair_neon(float *s0, float *s1, const float *q0, const float *q1, const float *k,
                      size_t ks, const int32_t *keys, int n, int head_dim, float scale) {
    int j = 0;
    for (; j + 2 <= n; j += 2) {
        const float *kr[2] = {k + size_t(keys[j]) * ks, k + size_t(keys[j + 1]) * ks};
        float32x4_t a0[2], b0[2], a1[2], b1[2];
        for (int t = 0; t < 2; ++t) a0[t] = b0[t] = a1[t] = b1[t] = vdupq_n_f32(0.0f);
        int i = 0;
        for (; i + 8 <= head_dim; i += 8) {
            const float32x4_t q00 = vld1q_f32(q0 + i), q01 = vld1q_f32(q0 + i + 4);
            const float32x4_t q10 = vld1q_f32(q1 + i), q11 = vld1q_f32(q1 + i + 4);
            for (int t = 0; t < 2; ++t) {
                const float32x4_t k0 = vld1q_f32(kr[t] + i), k1 = vld1q_f32(kr[t] + i + 4);
                a0[t] = vfmaq_f32(a0[t], q00, k0);
                b0[t] = vfmaq_f32(b0[t], q01, k1);
                a1[t] = vfmaq_f32(a1[t], q10, k0);
                b1[t] = vfmaq_f32(b1[t], q11, k1);
            }
        }
        if (i < head_dim) {
            const float32x4_t q00 = vld1q_f32(q0 + i), q10 = vld1q_f32(q1 + i);
            for (int t = 0; t < 2; ++t) {
                const float32x4_t k0 = vld1q_f32(kr[t] + i);
                a0[t] = vfmaq_f32(a0[t], q00, k0);
                a1[t] = vfmaq_f32(a1[t], q10, k0);
            }
        }
        for (int t = 0; t < 2; ++t) {
            s0[j + t] = vaddvq_f32(vaddq_f32(a0[t], b0[t])) * scale;
            s1[j + t] = vaddvq_f32(vaddq_f32(a1[t], b1[t])) * scale;
        }
    }
    if (j < n) {
        scores_neon(s0 + j, q0, k, ks, keys + j, n - j, head_dim, scale);
        scores_neon(s1 + j, q1, k, ks, keys + j, n - j, head_dim, scale);
    }
}

// 32 output dims at a time in 8 registers while every key is added (8 chains), then 4 at a time.
void weighted_sum_neon(float *out, const float *p, const float *v, size_t vs, const int32_t *keys,
                       int n, int head_dim) {
    int d = 0;
    for (; d + 32 <= head_dim; d += 32) {
        float32x4_t a[8];
        for (int t = 0; t < 8; ++t) a[t] = vld1q_f32(out + d + 4 * t);
        for (int j = 0; j < n; ++j) {
            const float *vr = v + size_t(keys[j]) * vs + d;
            const float32x4_t pj = vdupq_n_f32(p[j]);
            for (int t = 0; t < 8; ++t) a[t] = vfmaq_f32(a[t], pj, vld1q_f32(vr + 4 * t));
        }
        for (int t = 0; t < 8; ++t) vst1q_f32(out + d + 4 * t, a[t]);
    }
    for (; d < head_dim; d += 4) {
        float32x4_t a = vld1q_f32(out + d);
        for (int j = 0; j < n; ++j)
            a = vfmaq_f32(a, vdupq_n_f32(p[j]), vld1q_f32(v + size_t(keys[j]) * vs + d));
        vst1q_f32(out + d, a);
    }
}

// weighted_sum_neon for two queries: 16 dims of both at a time (8 chains), each output the same
// chain over the keys in order, so the same bits; every V load feeds both queries.
void weighted_sum_pair_neon(float *out0, float *out1, const float *p0, const float *p1,
                            const float *v, size_t vs, const int32_t *keys, int n, int head_dim) {
    int d = 0;
    for (; d + 16 <= head_dim; d += 16) {
        float32x4_t a0[4], a1[4];
        for (int t = 0; t < 4; ++t) {
            a0[t] = vld1q_f32(out0 + d + 4 * t);
            a1[t] = vld1q_f32(out1 + d + 4 * t);
        }
        for (int j = 0; j < n; ++j) {
            const float *vr = v + size_t(keys[j]) * vs + d;
            const float32x4_t pa = vdupq_n_f32(p0[j]), pb = vdupq_n_f32(p1[j]);
            for (int t = 0; t < 4; ++t) {
                const float32x4_t x = vld1q_f32(vr + 4 * t);
                a0[t] = vfmaq_f32(a0[t], pa, x);
                a1[t] = vfmaq_f32(a1[t], pb, x);
            }
        }
        for (int t = 0; t < 4; ++t) {
            vst1q_f32(out0 + d + 4 * t, a0[t]);
            vst1q_f32(out1 + d + 4 * t, a1[t]);
        }
    }
    for (; d < head_dim; d += 4) {
        float32x4_t a0 = vld1q_f32(out0 + d), a1 = vld1q_f32(out1 + d);
        for (int j = 0; j < n; ++j) {
            const float32x4_t x = vld1q_f32(v + size_t(keys[j]) * vs + d);
            a0 = vfmaq_f32(a0, vdupq_n_f32(p0[j]), x);
            a1 = vfmaq_f32(a1, vdupq_n_f32(p1[j]), x);
        }
        vst1q_f32(out0 + d, a0);
        vst1q_f32(out1 + d, a1);
    }
}

namespace {

// e^x for x <= 0, as in attention_avx2.cpp (attention.h's kExpTaylor, 2^n in the exponent bits,
// x below -87.33 gives 0). NaN passes through (vmaxnmq would drop it: vmaxq keeps it).
inline float32x4_t exp_nonpositive(float32x4_t x) {
    const uint32x4_t tiny = vcltq_f32(x, vdupq_n_f32(-87.33f));
    x = vmaxq_f32(vdupq_n_f32(-87.33f), x);
    const float32x4_t n = vrndnq_f32(vmulq_n_f32(x, kLog2e));
    float32x4_t r = vfmsq_f32(x, n, vdupq_n_f32(kLn2Hi));
    r = vfmsq_f32(r, n, vdupq_n_f32(kLn2Lo));
    float32x4_t p = vdupq_n_f32(kExpTaylor[0]);
    for (int i = 1; i < 8; ++i) p = vfmaq_f32(vdupq_n_f32(kExpTaylor[i]), p, r);
    const int32x4_t bits = vshlq_n_s32(vaddq_s32(vcvtq_s32_f32(n), vdupq_n_s32(127)), 23);
    const float32x4_t e = vmulq_f32(p, vreinterpretq_f32_s32(bits));
    return vreinterpretq_f32_u32(vbicq_u32(vreinterpretq_u32_f32(e), tiny));
}

}  // namespace

// Three passes (max, exp and sum, scale), 4 scores at a time and a scalar-loaded tail; the sum in
// 4 lanes, reduced in a fixed order.
void softmax_neon(float *s, int n) {
    const int full = n / 4 * 4;
    float32x4_t mx = vdupq_n_f32(-INFINITY);
    for (int j = 0; j < full; j += 4) mx = vmaxq_f32(mx, vld1q_f32(s + j));
    float tail[4] = {-INFINITY, -INFINITY, -INFINITY, -INFINITY};
    for (int j = full; j < n; ++j) tail[j - full] = s[j];
    mx = vmaxq_f32(mx, vld1q_f32(tail));
    const float32x4_t m = vdupq_n_f32(vmaxvq_f32(mx));
    float32x4_t sum = vdupq_n_f32(0.0f);
    for (int j = 0; j < full; j += 4) {
        const float32x4_t e = exp_nonpositive(vsubq_f32(vld1q_f32(s + j), m));
        vst1q_f32(s + j, e);
        sum = vaddq_f32(sum, e);
    }
    if (full < n) {  // the unused lanes hold -inf: e^-inf = 0 adds nothing
        const float32x4_t e = exp_nonpositive(vsubq_f32(vld1q_f32(tail), m));
        vst1q_f32(tail, e);
        sum = vaddq_f32(sum, e);
        for (int j = full; j < n; ++j) s[j] = tail[j - full];
    }
    const float inv = n > 0 ? 1.0f / vaddvq_f32(sum) : 0.0f;
    for (int j = 0; j < n; ++j) s[j] *= inv;
}

}  // namespace bh07::attention_detail
#endif  // BH07_HAVE_NEON_TU (kernels_absent.cpp stands in without it)
