// AVX2 int8 GEMM panel kernels for q8_0 / q4_0 / q4_k weights repacked at load (the signed q8_0
// panels PanelBlockS8, PanelBlockQ4, PanelBlockQ4K) against activations quantised per row, and
// the activations' quantisation itself. Compiled with -mavx2 -mfma -mf16c (this file only) and
// called only when the CPU has AVX2 and FMA (every such x86-64 also has F16C), and no VNNI.
//
// Register block: 3 activation rows x 16 columns (two ymm halves), as the AVX-VNNI kernel's. Per
// group of 4 k, per row, one 4-byte broadcast of its activations against the panel's 64 bytes;
// maddubs (unsigned x signed bytes, pairs added into int16) stands in for vpdpbusd. Each block's
// int32 sums are exact; they are converted once and added with the 16 column scales times the
// row's scale. Exact int32 inside a block, float across blocks in k order: the VNNI and sdot
// kernels' bits, whatever the threads.
#include <cstring>
#include <type_traits>

#include "core/quant.h"

#if defined(BH07_HAVE_AVX2_TU)
#include <immintrin.h>

namespace bh07::quant_detail {

namespace {

// ------------------------------------------------------------------------- panels

// The panel kernels: MR activation rows x one panel of 16 columns (two ymm halves), the panels
// the VNNI and sdot kernels read, and those kernels' arithmetic: each block's exact int32 sum,
// added as fma(float(sum), d_w * d_x, acc), blocks in k order. So all of them give the same bits.
// maddubs multiplies unsigned by signed bytes and adds pairs into int16, saturating; how each
// panel type stays clear of the saturation is its own (block_sums below).
constexpr int kPanelRows = 3;

// One row's four activation bytes of k group g, in every 32-bit lane.
inline __m256i four(const int8_t *q) {
    int32_t v;
    std::memcpy(&v, q, 4);
    return _mm256_set1_epi32(v);
}

// q8_0 (signed panels): |w| is the unsigned operand and x takes w's sign. |w| is at most 128 (abs
// of -128 is 0x80, 128 unsigned) and |x| at most 127, so each pair is at most 2 * 128 * 127 =
// 32512 and never saturates, for every int8 code a file may hold; madd widens every group's pairs
// to int32. (The sign on w instead would turn -128 into -128 again.) |w| is made once per group
// for all MR rows.
template <int MR>
inline void block_sums(const PanelBlockS8 &pb, const ActRows &x, int m, int b,
                       __m256i (&s)[MR][2]) {
    const __m256i ones = _mm256_set1_epi16(1);
    for (int r = 0; r < MR; ++r) s[r][0] = s[r][1] = _mm256_setzero_si256();
    for (int g = 0; g < 8; ++g) {
        const __m256i w0 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.q[g][0]));
        const __m256i w1 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.q[g][8]));
        const __m256i a0 = _mm256_abs_epi8(w0), a1 = _mm256_abs_epi8(w1);
        for (int r = 0; r < MR; ++r) {
            const __m256i xs = four(x.q(m + r) + b * kQBlock + 4 * g);
            const __m256i p0 = _mm256_maddubs_epi16(a0, _mm256_sign_epi8(xs, w0));
            const __m256i p1 = _mm256_maddubs_epi16(a1, _mm256_sign_epi8(xs, w1));
            s[r][0] = _mm256_add_epi32(s[r][0], _mm256_madd_epi16(p0, ones));
            s[r][1] = _mm256_add_epi32(s[r][1], _mm256_madd_epi16(p1, ones));
        }
    }
}

// q4_0 and q4_k panels: the nibbles (0..15) are the unsigned operand as they are, so a pair is at
// most 2 * 15 * 127 = 3810 and the 8 groups' pairs, 30480 at most, add up in int16; one madd per
// block widens them. q4_0's nibbles carry +8: its sums start at -8 * (the row's block sum).
template <int MR, class Block>
inline void block_sums(const Block &blk, const ActRows &x, int m, int b, __m256i (&s)[MR][2]) {
    const PanelBlockQ4 &pb = [&]() -> const PanelBlockQ4 & {
        if constexpr (kPanelHasMins<Block>)
            return blk.q;
        else
            return blk;
    }();
    const __m256i low4 = _mm256_set1_epi8(0x0f), ones = _mm256_set1_epi16(1);
    __m256i h[MR][2];
    for (int r = 0; r < MR; ++r) h[r][0] = h[r][1] = _mm256_setzero_si256();
    for (int g = 0; g < 8; ++g) {
        const __m256i r0 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.qs[g & 3][0]));
        const __m256i r1 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.qs[g & 3][8]));
        const __m256i w0 = _mm256_and_si256(g < 4 ? r0 : _mm256_srli_epi16(r0, 4), low4);
        const __m256i w1 = _mm256_and_si256(g < 4 ? r1 : _mm256_srli_epi16(r1, 4), low4);
        for (int r = 0; r < MR; ++r) {
            const __m256i xs = four(x.q(m + r) + b * kQBlock + 4 * g);
            h[r][0] = _mm256_add_epi16(h[r][0], _mm256_maddubs_epi16(w0, xs));
            h[r][1] = _mm256_add_epi16(h[r][1], _mm256_maddubs_epi16(w1, xs));
        }
    }
    for (int r = 0; r < MR; ++r) {
        __m256i start = _mm256_setzero_si256();
        if constexpr (!kPanelHasMins<Block>)
            start = _mm256_slli_epi32(_mm256_set1_epi32(x.neg_sums(m + r)[b]), Block::kOffsetShift);
        s[r][0] = _mm256_add_epi32(start, _mm256_madd_epi16(h[r][0], ones));
        s[r][1] = _mm256_add_epi32(start, _mm256_madd_epi16(h[r][1], ones));
    }
}

// MR rows starting at row m, the 16 columns of one panel.
template <int MR, class Block>
void panel_rows(float *y, const ActRows &x, int m, const Block *panel, const float *bias, int N,
                int n0, int ncols) {
    const int nb = x.K / kQBlock;
    __m256 f[MR][2];
    for (int r = 0; r < MR; ++r) f[r][0] = f[r][1] = _mm256_setzero_ps();
    for (int b = 0; b < nb; ++b) {
        const Block &pb = panel[b];
        __m256i s[MR][2];
        block_sums<MR>(pb, x, m, b, s);
        const float *d = panel_scales(pb);
        const __m256 dw0 = _mm256_loadu_ps(d), dw1 = _mm256_loadu_ps(d + 8);
        for (int r = 0; r < MR; ++r) {
            const __m256 dx = _mm256_set1_ps(x.d(m + r)[b]);
            f[r][0] = _mm256_fmadd_ps(_mm256_cvtepi32_ps(s[r][0]), _mm256_mul_ps(dw0, dx), f[r][0]);
            f[r][1] = _mm256_fmadd_ps(_mm256_cvtepi32_ps(s[r][1]), _mm256_mul_ps(dw1, dx), f[r][1]);
            if constexpr (kPanelHasMins<Block>) {  // - m * sum(x): m * d_x * neg_sum
                const __m256 ns = _mm256_set1_ps(float(x.neg_sums(m + r)[b]));
                f[r][0] = _mm256_fmadd_ps(ns, _mm256_mul_ps(_mm256_loadu_ps(pb.m), dx), f[r][0]);
                f[r][1] =
                    _mm256_fmadd_ps(ns, _mm256_mul_ps(_mm256_loadu_ps(pb.m + 8), dx), f[r][1]);
            }
        }
    }
    for (int r = 0; r < MR; ++r) {
        alignas(32) float out[16];
        _mm256_store_ps(out, f[r][0]);
        _mm256_store_ps(out + 8, f[r][1]);
        float *yr = y + size_t(m + r) * N + n0;
        for (int j = 0; j < ncols; ++j) yr[j] = out[j] + (bias ? bias[n0 + j] : 0.0f);
    }
}

template <class Block>
void panel(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N, int p) {
    const int nb = x.K / kQBlock, n0 = p * 16, ncols = N - n0 < 16 ? N - n0 : 16;
    const Block *blocks = w + size_t(p) * nb;
    int m = 0;
    for (; m + kPanelRows <= M; m += kPanelRows)
        panel_rows<kPanelRows>(y, x, m, blocks, bias, N, n0, ncols);
    if (M - m == 2) panel_rows<2>(y, x, m, blocks, bias, N, n0, ncols);
    if (M - m == 1) panel_rows<1>(y, x, m, blocks, bias, N, n0, ncols);
}

}  // namespace

// The same arithmetic as quantize_activation_row (amax / 127, x * (127 / amax) rounded to nearest
// even), 32 values at a time, so both give identical bytes.
void quantize_activation_row_avx2(const float *x, int K, float *d, int32_t *neg_sums, int8_t *q,
                                  int step, int q_step) {
    const __m256 sign = _mm256_set1_ps(-0.0f);
    for (int b = 0; b < K / kQBlock; ++b) {
        const float *xb = x + b * kQBlock;
        __m256 v[4], m = _mm256_setzero_ps();
        for (int i = 0; i < 4; ++i) {
            v[i] = _mm256_loadu_ps(xb + 8 * i);
            m = _mm256_max_ps(m, _mm256_andnot_ps(sign, v[i]));
        }
        __m128 h = _mm_max_ps(_mm256_castps256_ps128(m), _mm256_extractf128_ps(m, 1));
        h = _mm_max_ps(h, _mm_movehl_ps(h, h));
        h = _mm_max_ss(h, _mm_movehdup_ps(h));
        const float amax = _mm_cvtss_f32(h);
        d[size_t(b) * step] = amax / 127.0f;
        const __m256 id = _mm256_set1_ps(amax != 0.0f ? 127.0f / amax : 0.0f);
        __m256i n[4];
        for (int i = 0; i < 4; ++i) n[i] = _mm256_cvtps_epi32(_mm256_mul_ps(v[i], id));
        // Pack to bytes; packs works per 128-bit lane, the permute puts the 32 values in order.
        const __m256i w01 = _mm256_packs_epi32(n[0], n[1]), w23 = _mm256_packs_epi32(n[2], n[3]);
        const __m256i bytes = _mm256_permutevar8x32_epi32(
            _mm256_packs_epi16(w01, w23), _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7));
        _mm256_storeu_si256(reinterpret_cast<__m256i *>(q + size_t(b) * q_step), bytes);
        const __m256i s =
            _mm256_add_epi32(_mm256_add_epi32(n[0], n[1]), _mm256_add_epi32(n[2], n[3]));
        __m128i t = _mm_add_epi32(_mm256_castsi256_si128(s), _mm256_extracti128_si256(s, 1));
        t = _mm_add_epi32(t, _mm_shuffle_epi32(t, 0x4e));
        t = _mm_add_epi32(t, _mm_shuffle_epi32(t, 0xb1));
        neg_sums[size_t(b) * step] = -_mm_cvtsi128_si32(t);
    }
}

void qgemm_panel_avx2(float *y, const ActRows &x, const PanelBlockS8 *w, const float *bias, int M,
                      int N, int p) {
    panel(y, x, w, bias, M, N, p);
}
void qgemm_panel_avx2(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias, int M,
                      int N, int p) {
    panel(y, x, w, bias, M, N, p);
}
void qgemm_panel_avx2(float *y, const ActRows &x, const PanelBlockQ4K *w, const float *bias, int M,
                      int N, int p) {
    panel(y, x, w, bias, M, N, p);
}

}  // namespace bh07::quant_detail
#else
namespace bh07::quant_detail {
void quantize_activation_row_avx2(const float *x, int K, float *d, int32_t *sums, int8_t *q,
                                  int step, int q_step) {
    quantize_activation_row(x, K, d, sums, q, step, q_step);
}
}  // namespace bh07::quant_detail
#endif  // the panel kernels' stand-ins are in kernels_absent.cpp
