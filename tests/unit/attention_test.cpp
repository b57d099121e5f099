// The block-sparse mask (CXSparse) and attention over it, against dense references.
#include "core/attention.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <tuple>
#include <vector>

#include "core/block_mask.h"
#include "core/cpu.h"
#include "core/thread_pool.h"
#include "random.h"

using namespace bh07;
using bh07::test::randn;

TEST(BlockMask, BlocksMatchTheElementRule) {
    for (bool bidir : {false, true}) {
        MaskLayout l;
        l.n_slots = 150;
        l.variable_begin = 3;
        l.variable_end = 40;
        l.action_begin = 120;
        l.action_end = 150;
        l.action_bidirectional = bidir;
        BlockMask m;
        ASSERT_TRUE(m.build(l, 16).ok());
        ASSERT_EQ(m.n_blocks(), 10);
        for (int qb = 0; qb < m.n_blocks(); ++qb) {
            std::vector<int> kinds(size_t(m.n_blocks()), 0);
            int prev = -1;
            for (int i = m.col_begin(qb); i < m.col_end(qb); ++i) {
                EXPECT_GT(m.key_block(i), prev);  // sorted
                prev = m.key_block(i);
                kinds[size_t(m.key_block(i))] = m.kind(i);
            }
            for (int kb = 0; kb < m.n_blocks(); ++kb) {
                int n_ok = 0, n = 0;
                for (int q = qb * 16; q < std::min(150, qb * 16 + 16); ++q)
                    for (int k = kb * 16; k < std::min(150, kb * 16 + 16); ++k, ++n) {
                        bool ok = k <= q || (bidir && q >= 120 && k >= 120);
                        n_ok += ok;
                        EXPECT_EQ(m.allowed(q, k), ok);
                    }
                bool variable = kb * 16 < 40 && 3 < kb * 16 + 16;
                int want = n_ok == 0                  ? 0
                           : (n_ok == n && !variable) ? BlockMask::kFull
                                                      : BlockMask::kPartial;
                EXPECT_EQ(kinds[size_t(kb)], want) << "qb " << qb << " kb " << kb;
            }
        }
        // The transpose lists the same pairs.
        int pairs = 0;
        for (int kb = 0; kb < m.n_blocks(); ++kb) pairs += m.row_end(kb) - m.row_begin(kb);
        EXPECT_EQ(pairs, m.n_stored());
    }
}

namespace {
void masked_matches_dense_reference(int Hq, int Hkv, int D);
}

// D 8 takes the portable row kernels, 32 the widest the CPU has (on AVX-512 with heads in pairs:
// groups of 2, and of 3 where the third head goes alone).
TEST(Attention, MaskedMatchesDenseReference) {
    for (auto [Hq, Hkv, D] :
         std::vector<std::tuple<int, int, int>>{{4, 2, 8}, {4, 2, 32}, {6, 2, 32}})
        masked_matches_dense_reference(Hq, Hkv, D);
}

namespace {
void masked_matches_dense_reference(int Hq, int Hkv, int D) {
    const int S = 70;
    MaskLayout l;
    l.n_slots = S;
    l.variable_begin = 0;
    l.variable_end = 10;  // slots 6..9 absent
    l.action_begin = 60;
    l.action_end = 70;
    l.action_bidirectional = true;
    BlockMask m;
    ASSERT_TRUE(m.build(l, 16).ok());
    std::vector<uint8_t> present(S, 1);
    for (int i = 6; i < 10; ++i) present[i] = 0;
    auto kc = randn(size_t(S) * Hkv * D, 12), vc = randn(size_t(S) * Hkv * D, 13);
    // 37 query rows: three tasks' worth of rows per kv head (16, 16, 5), out of slot order.
    std::vector<int32_t> slots = {0, 5, 10, 31, 59, 60, 65, 69};
    for (int s = 11; slots.size() < 37; s += 2) slots.push_back(s);
    auto q = randn(slots.size() * Hq * D, 14);
    std::vector<float> out(q.size()), again(q.size());
    size_t per = masked_attention_scratch_floats(S, Hq, Hkv);
    for (int threads : {2, 1, 3, 8}) {  // the same bits for any thread count (and rows per task)
        ThreadPool pool(threads);
        std::vector<float> scratch(per * size_t(threads));
        std::fill(again.begin(), again.end(), NAN);  // every output must be written each time
        masked_attention(threads == 2 ? out.data() : again.data(), q.data(), int(slots.size()),
                         slots.data(), kc.data(), vc.data(), Hq, Hkv, D, m, present.data(),
                         scratch.data(), per, pool);
        if (threads != 2) {
            ASSERT_EQ(std::memcmp(out.data(), again.data(), out.size() * 4), 0) << threads;
        }
    }
    for (size_t r = 0; r < slots.size(); ++r)
        for (int h = 0; h < Hq; ++h) {
            int kvh = h / (Hq / Hkv);
            std::vector<double> p(S, 0.0);
            double mx = -1e300, sum = 0;
            for (int k = 0; k < S; ++k) {
                bool ok = present[k] && (k <= slots[r] || (slots[r] >= 60 && k >= 60));
                if (!ok) continue;
                double d = 0;
                for (int i = 0; i < D; ++i)
                    d += double(q[(r * Hq + h) * D + i]) * kc[(kvh * S + k) * D + i];
                p[k] = d / std::sqrt(double(D));
                mx = std::max(mx, p[k]);
            }
            for (int k = 0; k < S; ++k) {
                bool ok = present[k] && (k <= slots[r] || (slots[r] >= 60 && k >= 60));
                p[k] = ok ? std::exp(p[k] - mx) : 0.0;
                sum += p[k];
            }
            for (int i = 0; i < D; ++i) {
                double o = 0;
                for (int k = 0; k < S; ++k) o += p[k] / sum * vc[(kvh * S + k) * D + i];
                EXPECT_NEAR(out[(r * Hq + h) * D + i], o, 1e-5)
                    << "row " << r << " head " << h << " of " << Hq << "/" << Hkv << ", D " << D;
            }
        }
}
}  // namespace

namespace {
using Scores = void (*)(float *, const float *, const float *, size_t, const int32_t *, int, int,
                        float);
using Sum = void (*)(float *, const float *, const float *, size_t, const int32_t *, int, int);

// One SIMD path's inner loops against double sums, on head sizes (multiples of the path's
// width) and key counts that reach every block and remainder (4-key groups, 128/64/32/16-dim
// blocks, odd key counts).
void check_row_kernels(const char *name, int multiple, Scores scores, Sum sum) {
    const int stride = 7 * 208;  // rows wider than one head, as in the KV cache
    for (int D : {8, 16, 24, 48, 64, 80, 128, 144, 208}) {
        if (D % multiple) continue;
        for (int n : {1, 2, 3, 4, 5, 7, 9, 37}) {
            auto q = randn(size_t(D), 70 + D), k = randn(size_t(stride) * 50, 71),
                 v = randn(size_t(stride) * 50, 72), p = randn(size_t(n), 73);
            std::vector<int32_t> keys(static_cast<size_t>(n));
            for (int j = 0; j < n; ++j) keys[size_t(j)] = (j * 17 + 3) % 50;
            std::vector<float> s(static_cast<size_t>(n)), o(static_cast<size_t>(D));
            scores(s.data(), q.data(), k.data(), stride, keys.data(), n, D, 0.5f);
            sum(o.data(), p.data(), v.data(), stride, keys.data(), n, D);
            for (int j = 0; j < n; ++j) {
                double ref = 0, mag = 0;
                for (int i = 0; i < D; ++i) {
                    const double t = double(q[i]) * k[size_t(keys[j]) * stride + i];
                    ref += t;
                    mag += std::fabs(t);
                }
                ASSERT_NEAR(s[j], 0.5 * ref, 1e-6 * (1 + mag)) << name << " D " << D;
            }
            for (int d = 0; d < D; ++d) {
                double ref = 0, mag = 0;
                for (int j = 0; j < n; ++j) {
                    const double t = double(p[j]) * v[size_t(keys[j]) * stride + d];
                    ref += t;
                    mag += std::fabs(t);
                }
                ASSERT_NEAR(o[d], ref, 1e-6 * (1 + mag)) << name << " D " << D << " n " << n;
            }
        }
    }
}
}  // namespace

TEST(Attention, Avx2RowKernelsMatchADoubleReference) {
    if (!cpu_has_avx2_fma()) GTEST_SKIP() << "no AVX2+FMA on this CPU";
    check_row_kernels("avx2", 8, attention_detail::scores_avx2,
                      attention_detail::weighted_sum_avx2);
}

TEST(Attention, Avx512RowKernelsMatchADoubleReference) {
    if (!cpu_has_avx512()) GTEST_SKIP() << "no AVX-512 F/BW/VL/DQ on this CPU";
    check_row_kernels("avx512", 16, attention_detail::scores_avx512,
                      attention_detail::weighted_sum_avx512);
}

// The pair kernels (two heads of one kv head) against the single-query kernel run twice: the same
// bits, on each path that has them, at head sizes that reach each dim block (64, 32, 16 and 8
// dims, the score tails) and key counts that reach each key-group remainder and the odd key of
// the weighted sums.
namespace {
using PairScores = void (*)(float *, float *, const float *, const float *, const float *, size_t,
                            const int32_t *, int, int, float);
using PairSum = void (*)(float *, float *, const float *, const float *, const float *, size_t,
                         const int32_t *, int, int);
void check_pair_kernels(const char *name, int width, Scores scores, Sum sum, PairScores pair_scores,
                        PairSum pair_sum) {
    const int stride = 7 * 208;
    for (int D : {8, 16, 24, 48, 64, 80, 128, 144, 208}) {
        if (D % width) continue;
        for (int n : {1, 2, 3, 4, 5, 7, 9, 37}) {
            auto q = randn(size_t(2 * D), 80 + D), k = randn(size_t(stride) * 50, 81),
                 v = randn(size_t(stride) * 50, 82), p = randn(size_t(2 * n), 83);
            std::vector<int32_t> keys(static_cast<size_t>(n));
            for (int j = 0; j < n; ++j) keys[size_t(j)] = (j * 17 + 3) % 50;
            const size_t un = static_cast<size_t>(n), ud = static_cast<size_t>(D);
            std::vector<float> s0(un), s1(un), t0(un, NAN), t1(un, NAN);
            scores(s0.data(), q.data(), k.data(), stride, keys.data(), n, D, 0.125f);
            scores(s1.data(), q.data() + D, k.data(), stride, keys.data(), n, D, 0.125f);
            pair_scores(t0.data(), t1.data(), q.data(), q.data() + D, k.data(), stride, keys.data(),
                        n, D, 0.125f);
            ASSERT_EQ(std::memcmp(s0.data(), t0.data(), un * 4), 0)
                << name << " D " << D << " n " << n;
            ASSERT_EQ(std::memcmp(s1.data(), t1.data(), un * 4), 0)
                << name << " D " << D << " n " << n;
            std::vector<float> o0(ud), o1(ud), u0(ud, NAN), u1(ud, NAN);
            sum(o0.data(), p.data(), v.data(), stride, keys.data(), n, D);
            sum(o1.data(), p.data() + n, v.data(), stride, keys.data(), n, D);
            pair_sum(u0.data(), u1.data(), p.data(), p.data() + n, v.data(), stride, keys.data(), n,
                     D);
            ASSERT_EQ(std::memcmp(o0.data(), u0.data(), ud * 4), 0)
                << name << " D " << D << " n " << n;
            ASSERT_EQ(std::memcmp(o1.data(), u1.data(), ud * 4), 0)
                << name << " D " << D << " n " << n;
        }
    }
}
}  // namespace

TEST(Attention, Avx2PairKernelsGiveTheSingleKernelsBits) {
    if (!cpu_has_avx2_fma()) GTEST_SKIP() << "no AVX2+FMA on this CPU";
    check_pair_kernels("avx2", 8, attention_detail::scores_avx2,
                       attention_detail::weighted_sum_avx2, attention_detail::scores_pair_avx2,
                       attention_detail::weighted_sum_pair_avx2);
}

TEST(Attention, Avx512PairKernelsGiveTheSingleKernelsBits) {
    if (!cpu_has_avx512()) GTEST_SKIP() << "no AVX-512 F/BW/VL/DQ on this CPU";
    check_pair_kernels("avx512", 16, attention_detail::scores_avx512,
                       attention_detail::weighted_sum_avx512, attention_detail::scores_pair_avx512,
                       attention_detail::weighted_sum_pair_avx512);
}

// Each softmax kernel against a double softmax: rows of every length up to 40 and 1000 (each
// tail of the 8- and 16-lane loops), scores spread over +-40, one score against a second at every
// gap down to -110 (the polynomial's whole reduced range, the subnormal and the zero results),
// and a NaN score, which must make its row NaN.
TEST(Attention, SoftmaxKernelsMatchADoubleReference) {
    struct Kernel {
        const char *name;
        void (*fn)(float *, int);
        bool run;
    };
    const Kernel kernels[] = {{"generic", attention_detail::softmax_generic, true},
                              {"avx2", attention_detail::softmax_avx2, cpu_has_avx2_fma()},
                              {"avx512", attention_detail::softmax_avx512, cpu_has_avx512()}};
    auto reference = [](const std::vector<float> &s) {
        double mx = -INFINITY, sum = 0;
        for (float v : s) mx = std::max(mx, double(v));
        std::vector<double> p(s.size());
        for (size_t j = 0; j < s.size(); ++j) sum += p[j] = std::exp(double(s[j]) - mx);
        for (auto &v : p) v /= sum;
        return p;
    };
    int checked = 0;
    for (const Kernel &k : kernels) {
        if (!k.run) {
            std::printf("softmax %s: not on this CPU\n", k.name);
            continue;
        }
        std::vector<int> lengths;
        for (int n = 1; n <= 40; ++n) lengths.push_back(n);
        lengths.push_back(1000);
        for (int n : lengths) {
            auto s = randn(size_t(n), 90 + n);
            for (auto &v : s) v *= 13.0f;
            const auto want = reference(s);
            float mx = -INFINITY;
            for (float v : s) mx = std::max(mx, v);
            // Rounding s - max to float moves e^x by up to |x| * 2^-24 relative; 1e-6 covers the
            // exp (2 ulp), the sum (at most 1000 terms in 8 or 16 lanes) and the scaling.
            std::vector<double> tol(static_cast<size_t>(n));
            for (int j = 0; j < n; ++j)
                tol[size_t(j)] = want[size_t(j)] * (1e-6 + 6e-8 * std::fabs(s[size_t(j)] - mx));
            k.fn(s.data(), n);
            for (int j = 0; j < n; ++j)
                ASSERT_NEAR(s[size_t(j)], want[size_t(j)], tol[size_t(j)] + 1e-37)
                    << k.name << " n " << n << " at " << j;
            ++checked;
        }
        for (float gap = 0.0f; gap > -110.0f; gap -= 0.37f) {
            std::vector<float> s = {0.0f, gap};
            const auto want = reference(s);
            k.fn(s.data(), 2);
            ASSERT_NEAR(s[1], want[1], 4e-7 * want[1] + 1.2e-38) << k.name << " gap " << gap;
            ASSERT_NEAR(s[0], want[0], 4e-7 * want[0]) << k.name << " gap " << gap;
        }
        std::vector<float> s = {1.0f, 2.0f, NAN,  0.5f, 3.0f, 1.0f, 1.0f, 1.0f, 1.0f,
                                2.0f, 1.0f, 2.0f, 1.0f, 0.5f, 3.0f, 1.0f, 1.0f, 1.0f};
        k.fn(s.data(), int(s.size()));
        for (float v : s) ASSERT_TRUE(std::isnan(v)) << k.name;
        k.fn(s.data(), 0);  // nothing to do, nothing touched
    }
    EXPECT_GE(checked, 41);
}
