// AVX-512 VNNI int8 GEMM panel kernels for q8_0 and q4_0 weights repacked at load
// (PanelBlockQ8/Q4: the same panels as the 256-bit AVX-VNNI kernels). Compiled with
// -mavx512f -mavx512bw -mavx512vl -mavx512vnni (this file only); called only when the CPU has them.
//
// Shapes: x in ActGroups (6 rows per group, quant.h), panels [P][K / 32] blocks, y [M, N].
// Register block: one group of 6 rows x 2 panels: 12 int32 block accumulators and 12 float
// accumulators. One zmm holds a whole 16-column group of 4 k, so each row's 4 activation bytes
// are one broadcast (GCC makes it a register the two panels share), and per block of 32 k that is
// 96 vpdpbusd for 16 weight loads and 48 broadcasts. The broadcast inside vpdpbusd instead (an
// embedded {1to16} memory operand, by inline asm: one instruction fewer per two vpdpbusd) ran
// 5-15 % slower on this Zen 5, back to back. Every operand of a block is one pointer plus a
// constant (the 12-row, one-panel block before this read ActRows through a pointer per row, more
// than x86 has registers for). On a Zen 5 EPYC at M >= 64, back to back: 0.38-0.56 of the
// vpdpbusd ceiling before, 0.46-0.63 now (geomean 1.15x; K = 6144 is 10 % slower, as each weight
// load now feeds 6 rows, not 12). 12 rows x 1 panel on the groups was slower than both. A last
// group of fewer rows runs as a block of that many. What bounds it is the scale step: on Zen 5 the
// multiply of the two scales and the FMA share the two vector pipes vpdpbusd runs on (leaving the
// multiply out, for timing only, made the kernel 15 % faster), so two of them per 8 vpdpbusd cap it
// near 0.8 of the vpdpbusd ceiling.
//
// A call takes a run of panel pairs (gemm.cpp sizes the runs) and asks for each pair's successor
// while the pair runs: its first row group reads it from memory, the others from L2, and memory
// would otherwise sit idle while they do.
//
// Numerics as in quant_vnni.cpp: exact int32 per block (accumulators start at -offset * block
// sum), then f += float(acc) * (d_w * d_x) across blocks in k order, so results never depend on
// threads or on how columns are grouped. q4_k's blocks start at 0 and add their min term after.
#include <cstring>

#include "core/quant.h"

#if defined(BH07_HAVE_AVX512_TU)
#include "core/avx512_intrin.h"

namespace bh07::quant_detail {

namespace {

constexpr int kR = ActGroups::kRows;

// The unsigned operand for k group g (k = 4g .. 4g + 3 of the block), all 16 columns.
inline __m512i weights(const PanelBlockQ8 &pb, int g) {
    return _mm512_loadu_si512(pb.q[g]);
}
inline __m512i weights(const PanelBlockQ4 &pb, int g) {
    const __m512i r = _mm512_loadu_si512(pb.qs[g & 3]);
    return _mm512_and_si512(g < 4 ? r : _mm512_srli_epi16(r, 4), _mm512_set1_epi8(0x0f));
}
inline __m512i weights(const PanelBlockQ4K &pb, int g) {
    return weights(pb.q, g);
}

// The weights of the pair after the one running, asked for a few lines per block over all of
// the pair's row groups, so they come from memory while the later groups read the running pair
// from L2.
struct NextPair {
    const char *at = nullptr, *end = nullptr;  // the lines not yet asked for
    size_t per_block = 0;                      // bytes to ask for per block
};

// The first MR rows of one group (the rest, past M, are left out) x NP panels.
template <int MR, int NP, typename Block>
void group(float *y, const uint8_t *xg, size_t nb, const Block *const *panel, const float *bias,
           int N, const int *n0, const __mmask16 *keep, NextPair &next) {
    __m512 f[MR][NP];
#pragma GCC unroll 6
    for (int r = 0; r < MR; ++r)
#pragma GCC unroll 2
        for (int q = 0; q < NP; ++q) f[r][q] = _mm512_setzero_ps();
    for (size_t b = 0; b < nb; ++b, xg += ActGroups::kBlockBytes) {
        const float *xd = reinterpret_cast<const float *>(xg);
        const int32_t *xs = reinterpret_cast<const int32_t *>(xg + 4 * kR);
        const uint8_t *xq = xg + 8 * kR;
        __m512i acc[MR][NP];
        for (size_t l = 0; l < next.per_block && next.at < next.end; l += 64, next.at += 64)
            _mm_prefetch(next.at, _MM_HINT_T0);
#pragma GCC unroll 6
        for (int r = 0; r < MR; ++r) {
            __m512i start = _mm512_setzero_si512();
            if constexpr (!kPanelHasMins<Block>)
                start = _mm512_slli_epi32(_mm512_set1_epi32(xs[r]), Block::kOffsetShift);
#pragma GCC unroll 2
            for (int q = 0; q < NP; ++q) acc[r][q] = start;
        }
#pragma GCC unroll 8
        for (int g = 0; g < 8; ++g) {
            __m512i w[NP];
#pragma GCC unroll 2
            for (int q = 0; q < NP; ++q) w[q] = weights(panel[q][b], g);
#pragma GCC unroll 6
            for (int r = 0; r < MR; ++r) {
                int32_t four;
                std::memcpy(&four, xq + r * kQBlock + 4 * g, 4);
                const __m512i a = _mm512_set1_epi32(four);
#pragma GCC unroll 2
                for (int q = 0; q < NP; ++q) acc[r][q] = _mm512_dpbusd_epi32(acc[r][q], w[q], a);
            }
        }
        __m512 dw[NP], dm[NP];
#pragma GCC unroll 2
        for (int q = 0; q < NP; ++q) {
            dw[q] = _mm512_loadu_ps(panel_scales(panel[q][b]));
            if constexpr (kPanelHasMins<Block>) dm[q] = _mm512_loadu_ps(panel[q][b].m);
        }
#pragma GCC unroll 6
        for (int r = 0; r < MR; ++r) {
            const __m512 dx = _mm512_set1_ps(xd[r]);
#pragma GCC unroll 2
            for (int q = 0; q < NP; ++q) {
                f[r][q] = _mm512_fmadd_ps(_mm512_cvtepi32_ps(acc[r][q]), _mm512_mul_ps(dw[q], dx),
                                          f[r][q]);
                if constexpr (kPanelHasMins<Block>)  // - m * sum(x): m * d_x * neg_sum
                    f[r][q] = _mm512_fmadd_ps(_mm512_set1_ps(float(xs[r])),
                                              _mm512_mul_ps(dm[q], dx), f[r][q]);
            }
        }
    }
#pragma GCC unroll 2
    for (int q = 0; q < NP; ++q) {
        const __m512 bv = bias ? _mm512_maskz_loadu_ps(keep[q], bias + n0[q]) : _mm512_setzero_ps();
        for (int r = 0; r < MR; ++r)
            _mm512_mask_storeu_ps(y + size_t(r) * N + n0[q], keep[q], _mm512_add_ps(f[r][q], bv));
    }
}

// The last group's `rows` (1 .. kR) as a block of that many.
template <int MR, int NP, typename Block>
void last_group(int rows, float *y, const uint8_t *xg, size_t nb, const Block *const *panel,
                const float *bias, int N, const int *n0, const __mmask16 *keep, NextPair &next) {
    if (rows == MR) return group<MR, NP>(y, xg, nb, panel, bias, N, n0, keep, next);
    if constexpr (MR > 1) last_group<MR - 1, NP>(rows, y, xg, nb, panel, bias, N, n0, keep, next);
}

// Panels [p0, p0 + np) two at a time (the last alone if np is odd), every row group of each pair
// before the next pair.
template <typename Block>
void panels(float *y, const ActGroups &x, const Block *w, const float *bias, int M, int N, int p0,
            int np) {
    const size_t nb = x.blocks();
    const int groups = ActGroups::groups(M), p_end = p0 + np;
    for (int p = p0; p < p_end; p += 2) {
        const int pair = p_end - p < 2 ? p_end - p : 2;
        const Block *pan[2];
        int n0[2];
        __mmask16 keep[2];
        for (int q = 0; q < pair; ++q) {
            pan[q] = w + size_t(p + q) * nb;
            n0[q] = (p + q) * 16;
            keep[q] = __mmask16((1u << (N - n0[q] < 16 ? N - n0[q] : 16)) - 1u);
        }
        NextPair next;
        const size_t blocks = size_t(groups) * nb;  // the pair's block steps
        if (p + 2 < p_end && blocks > 0) {
            const int after = p_end - p - 2 < 2 ? p_end - p - 2 : 2;
            next.at = reinterpret_cast<const char *>(w + size_t(p + 2) * nb);
            next.end = next.at + size_t(after) * nb * sizeof(Block);
            const size_t lines = size_t(next.end - next.at) / 64;
            next.per_block = (lines + blocks - 1) / blocks * 64;
        }
        for (int g = 0; g < groups; ++g) {
            float *yg = y + size_t(g) * kR * N;
            const int rows = M - g * kR < kR ? M - g * kR : kR;
            if (pair == 2)
                last_group<kR, 2>(rows, yg, x.block(g, 0), nb, pan, bias, N, n0, keep, next);
            else
                last_group<kR, 1>(rows, yg, x.block(g, 0), nb, pan, bias, N, n0, keep, next);
        }
    }
}

}  // namespace

void qgemm_panel_avx512vnni(float *y, const ActGroups &x, const PanelBlockQ8 *w, const float *bias,
                            int M, int N, int p, int np) {
    panels(y, x, w, bias, M, N, p, np);
}
void qgemm_panel_avx512vnni(float *y, const ActGroups &x, const PanelBlockQ4 *w, const float *bias,
                            int M, int N, int p, int np) {
    panels(y, x, w, bias, M, N, p, np);
}
void qgemm_panel_avx512vnni(float *y, const ActGroups &x, const PanelBlockQ4K *w, const float *bias,
                            int M, int N, int p, int np) {
    panels(y, x, w, bias, M, N, p, np);
}

}  // namespace bh07::quant_detail
#endif  // BH07_HAVE_AVX512_TU (kernels_absent.cpp stands in without it)
