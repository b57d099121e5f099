#include "core/quant.h"

#include <cmath>
#include <cstring>
#include <type_traits>

#include "base/half.h"

namespace bh07 {

void quantize_row_q8_0(const float *x, BlockQ8_0 *out, int n) {
    for (int b = 0; b < n / kQBlock; ++b) {
        const float *xb = x + b * kQBlock;
        float amax = 0.0f;
        for (int i = 0; i < kQBlock; ++i) amax = std::fmax(amax, std::fabs(xb[i]));
        // Quantise against the scale as stored (f16), so x - d*q stays within half a step.
        out[b].d = f32_to_f16(amax / 127.0f);
        const float d = f16_to_f32(out[b].d);
        const float id = d != 0.0f ? 1.0f / d : 0.0f;
        for (int i = 0; i < kQBlock; ++i) {
            long q = std::lrintf(xb[i] * id);
            out[b].q[i] = int8_t(q > 127 ? 127 : q < -127 ? -127 : q);
        }
    }
}

namespace {

// Codes of xb for the inverse scale id: round to nearest, clamped to q4_0's -8 .. 7.
void q4_codes(const float *xb, float id, int8_t *q) {
    for (int i = 0; i < kQBlock; ++i) {
        const long v = std::lrintf(xb[i] * id);
        q[i] = int8_t(v > 7 ? 7 : v < -8 ? -8 : v);
    }
}

// The block's squared error with the stored (f16) scale d and codes q.
double q4_error(const float *xb, float d, const int8_t *q) {
    double e = 0;
    for (int i = 0; i < kQBlock; ++i) {
        const double r = double(xb[i]) - double(d) * q[i];
        e += r * r;
    }
    return e;
}

}  // namespace

// The scale that minimises the block's squared error, searched as llama.cpp's quantisers do:
// for each candidate inverse scale (the extreme value mapped to -8 + s/10, s = -10 .. 10, and
// ggml's plain max / -8) the codes are rounded, the scale refitted by least squares for them and
// rounded to f16, the codes rounded again against that stored scale; the candidate with the
// smallest error wins (ggml's plain one on ties, so no block is ever worse than it).
void quantize_row_q4_0(const float *x, BlockQ4_0 *out, int n) {
    for (int b = 0; b < n / kQBlock; ++b) {
        const float *xb = x + b * kQBlock;
        float amax = 0.0f, max = 0.0f;  // the value of largest magnitude, with its sign
        for (int i = 0; i < kQBlock; ++i)
            if (std::fabs(xb[i]) > amax) {
                amax = std::fabs(xb[i]);
                max = xb[i];
            }
        int8_t best_q[kQBlock], q[kQBlock];
        uint16_t best_d = f32_to_f16(max / -8.0f);  // ggml's q4_0: the extreme at -8
        {
            const float d = f16_to_f32(best_d), id = d != 0.0f ? 1.0f / d : 0.0f;
            for (int i = 0; i < kQBlock; ++i) {  // ggml's rounding: floor(x / d + 8.5)
                const int v = int(std::floor(xb[i] * id + 8.5f));
                best_q[i] = int8_t((v > 15 ? 15 : v < 0 ? 0 : v) - 8);
            }
        }
        double best = q4_error(xb, f16_to_f32(best_d), best_q);
        for (int s = -10; s <= 10 && amax > 0.0f; ++s) {
            q4_codes(xb, (-8.0f + 0.1f * float(s)) / max, q);
            double xq = 0, qq = 0;
            for (int i = 0; i < kQBlock; ++i) xq += double(xb[i]) * q[i], qq += double(q[i]) * q[i];
            if (qq == 0) continue;
            const uint16_t dh = f32_to_f16(float(xq / qq));
            const float d = f16_to_f32(dh);
            if (d == 0.0f || !std::isfinite(d)) continue;
            q4_codes(xb, 1.0f / d, q);
            const double e = q4_error(xb, d, q);
            if (e < best) {
                best = e, best_d = dh;
                std::memcpy(best_q, q, sizeof(q));
            }
        }
        out[b].d = best_d;
        for (int i = 0; i < kQBlock / 2; ++i)
            out[b].qs[i] = uint8_t((best_q[i] + 8) | ((best_q[i + kQBlock / 2] + 8) << 4));
    }
}

namespace {

// Sub-block x (32 values) as s * n - mn, n = 0..15, mn >= 0 (ggml's q4_k keeps the min at or
// below 0), for the least squared error: the plain fit (the range in 15 steps) and, for inverse
// scales swept from 14 to 16 steps over the range, the codes rounded and (s, mn) refitted to them
// by least squares (mn clamped to 0 when the fit wants it negative).
void fit_q4_k_sub(const float *x, float *s_out, float *mn_out) {
    float lo = 0.0f, hi = x[0];
    for (int i = 0; i < kQBlock; ++i) lo = std::fmin(lo, x[i]), hi = std::fmax(hi, x[i]);
    const float range = hi - lo;
    *mn_out = -lo;
    *s_out = range > 0.0f ? range / 15.0f : 0.0f;
    if (!(range > 0.0f)) return;
    auto error = [&](float s, float b, const uint8_t *n) {
        double e = 0;
        for (int i = 0; i < kQBlock; ++i) {
            const double r = double(x[i]) - (double(s) * n[i] + double(b));
            e += r * r;
        }
        return e;
    };
    uint8_t n[kQBlock];
    auto codes = [&](float iscale) {
        for (int i = 0; i < kQBlock; ++i) {
            const long v = std::lrintf((x[i] - lo) * iscale);
            n[i] = uint8_t(v < 0 ? 0 : v > 15 ? 15 : v);
        }
    };
    codes(15.0f / range);
    double best = error(*s_out, lo, n);
    for (int t = 0; t <= 20; ++t) {
        codes((14.0f + 0.1f * float(t)) / range);
        double sn = 0, snn = 0, sx = 0, snx = 0;
        for (int i = 0; i < kQBlock; ++i)
            sn += n[i], snn += double(n[i]) * n[i], sx += x[i], snx += double(n[i]) * x[i];
        const double det = kQBlock * snn - sn * sn;
        if (det <= 0) continue;
        double s = (kQBlock * snx - sn * sx) / det, b = (sx - s * sn) / kQBlock;
        if (b > 0) b = 0, s = snx / snn;
        if (!(s > 0)) continue;
        const double e = error(float(s), float(b), n);
        if (e < best) best = e, *s_out = float(s), *mn_out = float(-b);
    }
}

// Rounds v / unit to the 6 bits of a q4_k scale or min.
int six_bits(float v, float unit) {
    if (!(unit > 0.0f)) return 0;
    const long q = std::lrintf(v / unit);
    return int(q < 0 ? 0 : q > 63 ? 63 : q);
}

// Sub-block j of b: its scale d * s_j, min dmin * m_j and the 32 nibbles in value order.
void q4_k_sub(const BlockQ4K &b, int j, float *d, float *m, uint8_t *nib) {
    int sc = 0, mn = 0;
    q4_k_scale_min(b, j, &sc, &mn);
    *d = f16_to_f32(b.d) * float(sc);
    *m = f16_to_f32(b.dmin) * float(mn);
    const uint8_t *qs = b.qs + 32 * (j / 2);
    for (int i = 0; i < kQBlock; ++i) nib[i] = j % 2 ? qs[i] >> 4 : qs[i] & 0x0f;
}

}  // namespace

void q4_k_scale_min(const BlockQ4K &b, int j, int *scale, int *min) {
    const uint8_t *s = b.scales;
    if (j < 4) {
        *scale = s[j] & 63;
        *min = s[j + 4] & 63;
    } else {
        *scale = (s[j + 4] & 0x0f) | ((s[j - 4] >> 6) << 4);
        *min = (s[j + 4] >> 4) | ((s[j] >> 6) << 4);
    }
}

void quantize_row_q4_k(const float *x, BlockQ4K *out, int n) {
    constexpr int kSubs = kQ4KBlock / kQBlock;
    for (int b = 0; b < n / kQ4KBlock; ++b) {
        const float *xb = x + size_t(b) * kQ4KBlock;
        float s[kSubs], mn[kSubs], max_s = 0.0f, max_m = 0.0f;
        for (int j = 0; j < kSubs; ++j) {
            fit_q4_k_sub(xb + j * kQBlock, &s[j], &mn[j]);
            max_s = std::fmax(max_s, s[j]), max_m = std::fmax(max_m, mn[j]);
        }
        BlockQ4K &o = out[b];
        o.d = f32_to_f16(max_s / 63.0f);
        o.dmin = f32_to_f16(max_m / 63.0f);
        const float d = f16_to_f32(o.d), dmin = f16_to_f32(o.dmin);
        std::memset(o.scales, 0, sizeof(o.scales));
        for (int j = 0; j < kSubs; ++j) {
            const int sc = six_bits(s[j], d), m = six_bits(mn[j], dmin);
            if (j < 4) {
                o.scales[j] = uint8_t(sc);
                o.scales[j + 4] = uint8_t(m);
            } else {
                o.scales[j + 4] = uint8_t((sc & 0x0f) | ((m & 0x0f) << 4));
                o.scales[j - 4] |= uint8_t((sc >> 4) << 6);
                o.scales[j] |= uint8_t((m >> 4) << 6);
            }
        }
        // The codes against the scales and mins as stored.
        uint8_t nib[kQ4KBlock];
        for (int j = 0; j < kSubs; ++j) {
            int sc = 0, m = 0;
            q4_k_scale_min(o, j, &sc, &m);
            const float ds = d * float(sc), dm = dmin * float(m);
            for (int i = 0; i < kQBlock; ++i) {
                const long v = ds != 0.0f ? std::lrintf((xb[j * kQBlock + i] + dm) / ds) : 0;
                nib[j * kQBlock + i] = uint8_t(v < 0 ? 0 : v > 15 ? 15 : v);
            }
        }
        for (int c = 0; c < 4; ++c)
            for (int l = 0; l < 32; ++l)
                o.qs[32 * c + l] = uint8_t(nib[64 * c + l] | (nib[64 * c + 32 + l] << 4));
    }
}

void dequantize_row_q4_k(const BlockQ4K *in, float *x, int n) {
    for (int b = 0; b < n / kQ4KBlock; ++b)
        for (int j = 0; j < kQ4KBlock / kQBlock; ++j) {
            float d, m;
            uint8_t nib[kQBlock];
            q4_k_sub(in[b], j, &d, &m, nib);
            float *xj = x + size_t(b) * kQ4KBlock + j * kQBlock;
            for (int i = 0; i < kQBlock; ++i) xj[i] = d * float(nib[i]) - m;
        }
}

void dequantize_row_q8_0(const BlockQ8_0 *in, float *x, int n) {
    for (int b = 0; b < n / kQBlock; ++b) {
        const float d = f16_to_f32(in[b].d);
        for (int i = 0; i < kQBlock; ++i) x[b * kQBlock + i] = d * float(in[b].q[i]);
    }
}

void dequantize_row_q4_0(const BlockQ4_0 *in, float *x, int n) {
    for (int b = 0; b < n / kQBlock; ++b) {
        const float d = f16_to_f32(in[b].d);
        for (int i = 0; i < kQBlock / 2; ++i) {
            x[b * kQBlock + i] = d * float((in[b].qs[i] & 0x0f) - 8);
            x[b * kQBlock + i + kQBlock / 2] = d * float((in[b].qs[i] >> 4) - 8);
        }
    }
}

void quantize_activation_row(const float *x, int K, float *d, int32_t *neg_sums, int8_t *q,
                             int step, int q_step) {
    for (int b = 0; b < K / kQBlock; ++b) {
        const float *xb = x + b * kQBlock;
        float amax = 0.0f;
        for (int i = 0; i < kQBlock; ++i) amax = std::fmax(amax, std::fabs(xb[i]));
        d[size_t(b) * step] = amax / 127.0f;
        const float id = amax != 0.0f ? 127.0f / amax : 0.0f;
        int8_t *qb = q + size_t(b) * q_step;
        int32_t sum = 0;
        for (int i = 0; i < kQBlock; ++i) {
            qb[i] = int8_t(std::lrintf(xb[i] * id));
            sum += qb[i];
        }
        neg_sums[size_t(b) * step] = -sum;
    }
}

void quantize_group_row(const ActGroups &x, int m, const float *x_row, QuantizeRowFn quantize) {
    constexpr int R = ActGroups::kRows, step = int(ActGroups::kBlockBytes / 4);
    uint8_t *g = const_cast<uint8_t *>(x.block(m / R, 0));
    float *d = reinterpret_cast<float *>(g) + m % R;
    int32_t *s = reinterpret_cast<int32_t *>(g + 4 * R) + m % R;
    int8_t *q = reinterpret_cast<int8_t *>(g + 8 * R) + (m % R) * kQBlock;
    quantize(x_row, x.K, d, s, q, step, int(ActGroups::kBlockBytes));
}

size_t panel_q8_blocks(int N, int K) {
    return size_t((N + 15) / 16) * size_t(K / kQBlock);
}

namespace {
// q8_0 blocks into 16-column panels, each weight plus `offset` as the panel's Byte.
template <class Byte, class Panel>
void repack_q8_0(const BlockQ8_0 *w, int N, int K, int offset, Panel *out) {
    const int nb = K / kQBlock;
    for (int p = 0; p < (N + 15) / 16; ++p)
        for (int b = 0; b < nb; ++b) {
            Panel &o = out[size_t(p) * nb + b];
            for (int j = 0; j < 16; ++j) {
                const int n = p * 16 + j;
                for (int i = 0; i < kQBlock; ++i) {
                    const int8_t q = n < N ? w[size_t(n) * nb + b].q[i] : int8_t(0);
                    o.q[i / 4][j][i % 4] = Byte(int(q) + offset);
                }
                o.d[j] = n < N ? f16_to_f32(w[size_t(n) * nb + b].d) : 0.0f;
            }
        }
}
}  // namespace

void repack_q8_0_panels(const BlockQ8_0 *w, int N, int K, PanelBlockQ8 *out) {
    repack_q8_0<uint8_t>(w, N, K, 1 << PanelBlockQ8::kOffsetShift, out);
}

void repack_q8_0_panels_signed(const BlockQ8_0 *w, int N, int K, PanelBlockS8 *out) {
    repack_q8_0<int8_t>(w, N, K, 0, out);
}

void repack_q4_0_panels(const BlockQ4_0 *w, int N, int K, PanelBlockQ4 *out) {
    const int nb = K / kQBlock;
    for (int p = 0; p < (N + 15) / 16; ++p)
        for (int b = 0; b < nb; ++b) {
            PanelBlockQ4 &o = out[size_t(p) * nb + b];
            for (int j = 0; j < 16; ++j) {
                const int n = p * 16 + j;
                uint8_t nib[kQBlock];  // element k's nibble; padding columns hold 8 (value 0)
                for (int i = 0; i < kQBlock / 2; ++i) {
                    const uint8_t byte = n < N ? w[size_t(n) * nb + b].qs[i] : uint8_t(0x88);
                    nib[i] = byte & 0x0f;
                    nib[i + kQBlock / 2] = byte >> 4;
                }
                for (int h = 0; h < 4; ++h)
                    for (int t = 0; t < 4; ++t)
                        o.qs[h][j][t] = uint8_t(nib[4 * h + t] | (nib[4 * (h + 4) + t] << 4));
                o.d[j] = n < N ? f16_to_f32(w[size_t(n) * nb + b].d) : 0.0f;
            }
        }
}

void repack_q4_k_panels(const BlockQ4K *w, int N, int K, PanelBlockQ4K *out) {
    const int nb = K / kQBlock, nsb = K / kQ4KBlock;
    for (int p = 0; p < (N + 15) / 16; ++p)
        for (int b = 0; b < nb; ++b) {
            PanelBlockQ4K &o = out[size_t(p) * nb + b];
            for (int j = 0; j < 16; ++j) {
                const int n = p * 16 + j;
                uint8_t nib[kQBlock] = {};  // padding columns: all zero (scale and min 0)
                float d = 0.0f, m = 0.0f;
                if (n < N) q4_k_sub(w[size_t(n) * nsb + b / 8], b % 8, &d, &m, nib);
                for (int h = 0; h < 4; ++h)
                    for (int t = 0; t < 4; ++t)
                        o.q.qs[h][j][t] = uint8_t(nib[4 * h + t] | (nib[4 * (h + 4) + t] << 4));
                o.q.d[j] = d;
                o.m[j] = m;
            }
        }
}

void repack_q4_k_rows(const BlockQ4K *w, int N, int K, BlockQ4KSub *out) {
    const int nb = K / kQBlock, nsb = K / kQ4KBlock;
    for (int n = 0; n < N; ++n)
        for (int b = 0; b < nb; ++b) {
            BlockQ4KSub &o = out[size_t(n) * nb + b];
            uint8_t nib[kQBlock];
            q4_k_sub(w[size_t(n) * nsb + b / 8], b % 8, &o.d, &o.m, nib);
            for (int i = 0; i < kQBlock / 2; ++i)
                o.qs[i] = uint8_t(nib[i] | (nib[i + kQBlock / 2] << 4));
        }
}

namespace quant_detail {

namespace {
// Exact int32 dot of one weight block with 32 activation values.
int32_t block_dot(const BlockQ8_0 &w, const int8_t *x) {
    int32_t s = 0;
    for (int i = 0; i < kQBlock; ++i) s += int32_t(w.q[i]) * int32_t(x[i]);
    return s;
}
int32_t block_dot(const BlockQ4_0 &w, const int8_t *x) {
    int32_t s = 0;
    for (int i = 0; i < kQBlock / 2; ++i) {
        s += ((w.qs[i] & 0x0f) - 8) * int32_t(x[i]);
        s += ((w.qs[i] >> 4) - 8) * int32_t(x[i + kQBlock / 2]);
    }
    return s;
}
int32_t block_dot(const BlockQ4KSub &w, const int8_t *x) {
    int32_t s = 0;
    for (int i = 0; i < kQBlock / 2; ++i) {
        s += (w.qs[i] & 0x0f) * int32_t(x[i]);
        s += (w.qs[i] >> 4) * int32_t(x[i + kQBlock / 2]);
    }
    return s;
}
template <class Block>
float block_scale(const Block &w) {
    return f16_to_f32(w.d);
}
float block_scale(const BlockQ4KSub &w) {
    return w.d;
}

template <class Block>
void tile(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N, int n0,
          int n1) {
    const int nb = x.K / kQBlock;
    for (int m = 0; m < M; ++m) {
        const float *xd = x.d(m);
        const int32_t *xs = x.neg_sums(m);
        const int8_t *xq = x.q(m);
        for (int n = n0; n < n1; ++n) {
            const Block *wr = w + size_t(n) * nb;
            float acc = 0.0f;
            for (int b = 0; b < nb; ++b) {
                acc += float(block_dot(wr[b], xq + b * kQBlock)) * (block_scale(wr[b]) * xd[b]);
                if constexpr (std::is_same_v<Block, BlockQ4KSub>)  // the min: - m * sum x
                    acc += float(xs[b]) * (wr[b].m * xd[b]);
            }
            y[size_t(m) * N + n] = acc + (bias ? bias[n] : 0.0f);
        }
    }
}
}  // namespace

void qgemm_tile_generic(float *y, const ActRows &x, const void *w, WeightType type,
                        const float *bias, int M, int N, int n0, int n1) {
    if (type == WeightType::kQ8_0)
        tile(y, x, static_cast<const BlockQ8_0 *>(w), bias, M, N, n0, n1);
    else if (type == WeightType::kQ4_K)
        tile(y, x, static_cast<const BlockQ4KSub *>(w), bias, M, N, n0, n1);
    else
        tile(y, x, static_cast<const BlockQ4_0 *>(w), bias, M, N, n0, n1);
}

}  // namespace quant_detail

}  // namespace bh07
