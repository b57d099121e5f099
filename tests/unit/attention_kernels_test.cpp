// Attention's row kernels (scores, weighted sums, softmax) on every path the CPU has, against a
// double reference and against each other. Built into the unit tests and into the cross-built
// kernel tests (tests/cross), so the NEON forms run under qemu-aarch64.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "base/half.h"
#include "core/attention.h"
#include "core/cpu.h"
#include "random.h"

using namespace bh07;
using bh07::test::randn;

namespace {
using Scores = void (*)(float *, const float *, const float *, size_t, const int32_t *, int, int,
                        float);
using Sum = void (*)(float *, const float *, const float *, size_t, const int32_t *, int, int);

// One SIMD path's inner loops against double sums (the weighted sum added to what out held), on
// head sizes (multiples of the path's width) and key counts that reach every block and remainder
// (4-, 8- and 16-key groups, 128/64/32/16-dim blocks, odd key counts).
void check_row_kernels(const char *name, int multiple, Scores scores, Sum sum) {
    const int stride = 7 * 208;  // rows wider than one head, as in the KV cache
    for (int D : {4, 8, 12, 16, 20, 24, 36, 48, 52, 64, 80, 128, 144, 208}) {
        if (D % multiple) continue;
        for (int n : {1, 2, 3, 4, 5, 7, 8, 9, 16, 17, 37}) {
            auto q = randn(size_t(D), 70 + D), k = randn(size_t(stride) * 50, 71),
                 v = randn(size_t(stride) * 50, 72), p = randn(size_t(n), 73);
            std::vector<int32_t> keys(static_cast<size_t>(n));
            for (int j = 0; j < n; ++j) keys[size_t(j)] = (j * 17 + 3) % 50;
            std::vector<float> s(static_cast<size_t>(n));
            const std::vector<float> start = randn(size_t(D), 74);  // the sums add to out
            std::vector<float> o = start;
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
                double ref = start[size_t(d)], mag = std::fabs(ref);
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

TEST(Attention, NeonRowKernelsMatchADoubleReference) {
    if (!cpu_has_neon()) GTEST_SKIP() << "no AArch64 NEON on this CPU";
    check_row_kernels("neon", 4, attention_detail::scores_neon,
                      attention_detail::weighted_sum_neon);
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
    for (int D : {4, 8, 12, 16, 20, 24, 36, 48, 52, 64, 80, 128, 144, 208}) {
        if (D % width) continue;
        for (int n : {1, 2, 3, 4, 5, 7, 8, 9, 16, 17, 37}) {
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
            const std::vector<float> start = randn(2 * ud, 84);  // the sums add to out
            std::vector<float> o0(start.begin(), start.begin() + D),
                o1(start.begin() + D, start.end());
            std::vector<float> u0 = o0, u1 = o1;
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

TEST(Attention, NeonPairKernelsGiveTheSingleKernelsBits) {
    if (!cpu_has_neon()) GTEST_SKIP() << "no AArch64 NEON on this CPU";
    check_pair_kernels("neon", 4, attention_detail::scores_neon,
                       attention_detail::weighted_sum_neon, attention_detail::scores_pair_neon,
                       attention_detail::weighted_sum_pair_neon);
}

TEST(Attention, Avx512PairKernelsGiveTheSingleKernelsBits) {
    if (!cpu_has_avx512()) GTEST_SKIP() << "no AVX-512 F/BW/VL/DQ on this CPU";
    check_pair_kernels("avx512", 16, attention_detail::scores_avx512,
                       attention_detail::weighted_sum_avx512, attention_detail::scores_pair_avx512,
                       attention_detail::weighted_sum_pair_avx512);
}

// The quad kernels (four ViT rows over the same keys) against the single kernels: the same bits,
// at head sizes that reach each dim block and key counts that reach the 4-key groups' tails.
TEST(Attention, Avx512QuadKernelsGiveTheSingleKernelsBits) {
    if (!cpu_has_avx512()) GTEST_SKIP() << "no AVX-512 F/BW/VL/DQ on this CPU";
    const int stride = 7 * 208;
    for (int D : {16, 32, 48, 64, 80, 128, 144, 208})
        for (int n : {1, 3, 4, 5, 8, 9, 37}) {
            const size_t un = static_cast<size_t>(n), ud = static_cast<size_t>(D);
            auto q = randn(4 * ud, 100 + D), k = randn(size_t(stride) * 50, 101),
                 v = randn(size_t(stride) * 50, 102), p = randn(4 * un, 103);
            std::vector<int32_t> keys(un);
            for (int j = 0; j < n; ++j) keys[size_t(j)] = (j * 17 + 3) % 50;
            std::vector<float> s1(4 * un), s4(4 * un, NAN);
            const std::vector<float> start = randn(4 * ud, 104);
            std::vector<float> o1 = start, o4 = start;
            const float *qs[4];
            float *ss[4], *os[4];
            const float *ps[4];
            for (int r = 0; r < 4; ++r) {
                attention_detail::scores_avx512(s1.data() + r * un, q.data() + r * ud, k.data(),
                                                stride, keys.data(), n, D, 0.2f);
                attention_detail::weighted_sum_avx512(o1.data() + r * ud, p.data() + r * un,
                                                      v.data(), stride, keys.data(), n, D);
                qs[r] = q.data() + r * ud;
                ss[r] = s4.data() + r * un;
                os[r] = o4.data() + r * ud;
                ps[r] = p.data() + r * un;
            }
            attention_detail::scores_quad_avx512(ss, qs, k.data(), stride, keys.data(), n, D, 0.2f);
            attention_detail::weighted_sum_quad_avx512(os, ps, v.data(), stride, keys.data(), n, D);
            ASSERT_EQ(std::memcmp(s1.data(), s4.data(), 4 * un * 4), 0) << "D " << D << " n " << n;
            ASSERT_EQ(std::memcmp(o1.data(), o4.data(), 4 * ud * 4), 0) << "D " << D << " n " << n;
        }
}

// masked_attention sums a row's values span by span, so a weighted sum over a key list in
// consecutive pieces must give one call's bits, on every path and in the pair kernels. Pieces of
// 1, 7, 16 and the rest (37 keys), at head sizes that reach each dim block.
TEST(Attention, WeightedSumsInPiecesGiveOneCallsBits) {
    struct Path {
        const char *name;
        int width;
        Sum sum;
        PairSum pair;
        bool run;
    };
    const Path paths[] = {{"generic", 1, attention_detail::weighted_sum_generic, nullptr, true},
                          {"avx2", 8, attention_detail::weighted_sum_avx2,
                           attention_detail::weighted_sum_pair_avx2, cpu_has_avx2_fma()},
                          {"avx512", 16, attention_detail::weighted_sum_avx512,
                           attention_detail::weighted_sum_pair_avx512, cpu_has_avx512()},
                          {"neon", 4, attention_detail::weighted_sum_neon,
                           attention_detail::weighted_sum_pair_neon, cpu_has_neon()}};
    const int stride = 7 * 208, n = 37, cuts[] = {0, 1, 8, 24, n};
    int checked = 0;
    for (const Path &path : paths) {
        if (!path.run) {
            std::printf("weighted sums %s: not on this CPU\n", path.name);
            continue;
        }
        for (int D : {4, 8, 16, 48, 64, 80, 128, 144, 208}) {
            if (D % path.width) continue;
            auto v = randn(size_t(stride) * 50, 91), p = randn(size_t(2 * n), 92);
            std::vector<int32_t> keys(static_cast<size_t>(n));
            for (int j = 0; j < n; ++j) keys[size_t(j)] = (j * 17 + 3) % 50;
            const std::vector<float> start = randn(size_t(2 * D), 93);
            std::vector<float> whole = start, pieces = start;
            path.sum(whole.data(), p.data(), v.data(), stride, keys.data(), n, D);
            for (int c = 0; c + 1 < 5; ++c)
                path.sum(pieces.data(), p.data() + cuts[c], v.data(), stride, keys.data() + cuts[c],
                         cuts[c + 1] - cuts[c], D);
            ASSERT_EQ(std::memcmp(whole.data(), pieces.data(), size_t(D) * 4), 0)
                << path.name << " D " << D;
            if (path.pair) {
                whole = pieces = start;
                path.pair(whole.data(), whole.data() + D, p.data(), p.data() + n, v.data(), stride,
                          keys.data(), n, D);
                for (int c = 0; c + 1 < 5; ++c)
                    path.pair(pieces.data(), pieces.data() + D, p.data() + cuts[c],
                              p.data() + n + cuts[c], v.data(), stride, keys.data() + cuts[c],
                              cuts[c + 1] - cuts[c], D);
                ASSERT_EQ(std::memcmp(whole.data(), pieces.data(), size_t(2 * D) * 4), 0)
                    << path.name << " pair D " << D;
            }
            ++checked;
        }
    }
    EXPECT_GE(checked, 9);
}

// The AVX-512 scores sum 16 lanes in one fixed tree whether a key comes in a group of 16 or 8
// (sum16) or alone: each score of a 37-key list, in the single and the pair kernel, has the bits of
// that key scored alone.
TEST(Attention, Avx512ScoresDoNotDependOnTheirPlaceInTheList) {
    if (!cpu_has_avx512()) GTEST_SKIP() << "no AVX-512 F/BW/VL/DQ on this CPU";
    const int stride = 7 * 208, n = 37;
    for (int D : {16, 48, 64, 128, 208}) {
        auto q = randn(size_t(2 * D), 94), k = randn(size_t(stride) * 50, 95);
        std::vector<int32_t> keys(static_cast<size_t>(n));
        for (int j = 0; j < n; ++j) keys[size_t(j)] = (j * 29 + 5) % 50;
        std::vector<float> s(static_cast<size_t>(n)), t0(s), t1(s);
        attention_detail::scores_avx512(s.data(), q.data(), k.data(), stride, keys.data(), n, D,
                                        0.3f);
        attention_detail::scores_pair_avx512(t0.data(), t1.data(), q.data(), q.data() + D, k.data(),
                                             stride, keys.data(), n, D, 0.3f);
        for (int j = 0; j < n; ++j) {
            float alone0 = NAN, alone1 = NAN;
            attention_detail::scores_avx512(&alone0, q.data(), k.data(), stride, &keys[size_t(j)],
                                            1, D, 0.3f);
            attention_detail::scores_avx512(&alone1, q.data() + D, k.data(), stride,
                                            &keys[size_t(j)], 1, D, 0.3f);
            ASSERT_EQ(std::memcmp(&s[size_t(j)], &alone0, 4), 0) << "D " << D << " key " << j;
            ASSERT_EQ(std::memcmp(&t0[size_t(j)], &alone0, 4), 0) << "D " << D << " key " << j;
            ASSERT_EQ(std::memcmp(&t1[size_t(j)], &alone1, 4), 0) << "D " << D << " key " << j;
        }
    }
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
                              {"avx512", attention_detail::softmax_avx512, cpu_has_avx512()},
                              {"neon", attention_detail::softmax_neon, cpu_has_neon()}};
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

// The lane kernels (16 queries of a kv head as a zmm's lanes) against double sums: scores of 16
// key rows for every compiled head size and one other (48: the generic loop); a softmax over 70
// slots where each lane has its own slots (one lane none, one all), scores spread over +-40; the
// weighted sum over those slots, added to what out held, slots no lane has skipped. The fetch-ahead
// pointers change no bit, and a NaN score makes its lane NaN and no other.
TEST(Attention, Avx512LaneKernelsMatchADoubleReference) {
    if (!cpu_has_avx512()) GTEST_SKIP() << "no AVX-512 F/BW/VL/DQ on this CPU";
    using namespace attention_detail;
    for (int D : {16, 32, 48, 64, 128, 256}) {
        EXPECT_EQ(lane_scores_compiled(D), D != 48);
        auto qt = randn(size_t(16 * D), 110 + D), k = randn(size_t(40) * D, 111);
        std::vector<float> s(256), again(256);
        lane_scores_avx512(s.data(), qt.data(), k.data() + D, D, 0.25f, nullptr);
        lane_scores_avx512(again.data(), qt.data(), k.data() + D, D, 0.25f, k.data() + 17 * D);
        ASSERT_EQ(std::memcmp(s.data(), again.data(), s.size() * 4), 0) << "D " << D;
        for (int t = 0; t < 16; ++t)
            for (int l = 0; l < 16; ++l) {
                double ref = 0, mag = 0;
                for (int d = 0; d < D; ++d) {
                    const double x = double(qt[size_t(16 * d + l)]) * k[size_t((1 + t) * D + d)];
                    ref += x;
                    mag += std::fabs(x);
                }
                ASSERT_NEAR(s[size_t(16 * t + l)], 0.25 * ref, 1e-6 * (1 + mag))
                    << "D " << D << " key " << t << " lane " << l;
            }
    }
    const int n = 70, D = 32;
    std::vector<uint16_t> lanes(n);
    for (int j = 0; j < n; ++j)  // lane l has slot j when (j * 7 + l) % 5 < 3, lane 3 none, 9 all
        for (int l = 0; l < 16; ++l)
            if (l == 9 || (l != 3 && (j * 7 + l) % 5 < 3)) lanes[size_t(j)] |= uint16_t(1u << l);
    lanes[20] = 0;  // a slot no lane has
    auto s = randn(size_t(16 * n), 120);
    for (auto &x : s) x *= 13.0f;
    const std::vector<float> s0 = s;
    lane_softmax_avx512(s.data(), lanes.data(), n);
    std::vector<std::vector<double>> want(16, std::vector<double>(n, 0.0));
    for (int l = 0; l < 16; ++l) {
        double mx = -INFINITY, sum = 0;
        for (int j = 0; j < n; ++j)
            if (lanes[size_t(j)] >> l & 1) mx = std::max(mx, double(s0[size_t(16 * j + l)]));
        for (int j = 0; j < n; ++j)
            if (lanes[size_t(j)] >> l & 1)
                sum += want[size_t(l)][size_t(j)] = std::exp(double(s0[size_t(16 * j + l)]) - mx);
        for (int j = 0; j < n; ++j) {
            if (sum > 0) want[size_t(l)][size_t(j)] /= sum;
            if (!(lanes[size_t(j)] >> l & 1) && lanes[size_t(j)]) {
                ASSERT_EQ(s[size_t(16 * j + l)], 0.0f) << "lane " << l << " slot " << j;
                continue;
            }
            if (!lanes[size_t(j)]) continue;  // never read
            const double w = want[size_t(l)][size_t(j)];
            ASSERT_NEAR(s[size_t(16 * j + l)], w, w * 1e-5 + 1e-37)
                << "lane " << l << " slot " << j;
        }
    }
    auto v = randn(size_t(n + 40) * D, 121);
    const auto start = randn(size_t(16 * D), 122);
    std::vector<float> o = start, o2 = start;
    lane_weighted_sum_avx512(o.data(), s.data(), v.data(), lanes.data(), n, D, nullptr, 0);
    lane_weighted_sum_avx512(o2.data(), s.data(), v.data(), lanes.data(), 30, D, v.data() + 30 * D,
                             40);  // in two pieces, fetching the second ahead: the same bits
    lane_weighted_sum_avx512(o2.data(), s.data() + 16 * 30, v.data() + 30 * D, lanes.data() + 30,
                             n - 30, D, v.data() + n * D, 40);
    ASSERT_EQ(std::memcmp(o.data(), o2.data(), o.size() * 4), 0);
    for (int l = 0; l < 16; ++l)
        for (int d = 0; d < D; ++d) {
            double ref = start[size_t(16 * d + l)], mag = std::fabs(ref);
            for (int j = 0; j < n; ++j) {
                if (!lanes[size_t(j)]) continue;
                const double x = double(s[size_t(16 * j + l)]) * v[size_t(j * D + d)];
                ref += x;
                mag += std::fabs(x);
            }
            ASSERT_NEAR(o[size_t(16 * d + l)], ref, 1e-6 * (1 + mag)) << "lane " << l << " d " << d;
        }
    s = s0;
    s[16 * 5 + 9] = NAN;  // lane 9 has slot 5
    lane_softmax_avx512(s.data(), lanes.data(), n);
    for (int j = 0; j < n; ++j) {
        if (!lanes[size_t(j)]) continue;
        ASSERT_TRUE(std::isnan(s[size_t(16 * j + 9)])) << j;
        ASSERT_FALSE(std::isnan(s[size_t(16 * j + 8)])) << j;
    }
}

// The lane path's transposes: every query value to its lane and dim (lanes past n zero), and
// every output back to its row, rows past n untouched, for n 1 .. 16 and several head sizes.
TEST(Attention, Avx512LaneTransposesMoveEveryValue) {
    if (!cpu_has_avx512()) GTEST_SKIP() << "no AVX-512 F/BW/VL/DQ on this CPU";
    using namespace attention_detail;
    for (int D : {16, 32, 128, 256})
        for (int n : {1, 5, 15, 16}) {
            const auto src = randn(size_t(16) * D, 150 + D + n);
            const float *rows[16];
            for (int l = 0; l < 16; ++l) rows[l] = src.data() + size_t(15 - l) * D;  // any order
            std::vector<float> qt(size_t(16) * D, NAN);
            lane_gather_avx512(qt.data(), rows, n, D);
            for (int d = 0; d < D; ++d)
                for (int l = 0; l < 16; ++l)
                    ASSERT_EQ(qt[size_t(16 * d + l)], l < n ? rows[l][d] : 0.0f)
                        << "D " << D << " n " << n << " dim " << d << " lane " << l;
            const auto out_t = randn(size_t(16) * D, 160 + D + n);
            std::vector<float> dst(size_t(16) * D, -7.0f);
            float *out[16];
            for (int l = 0; l < 16; ++l) out[l] = dst.data() + size_t((l * 5) % 16) * D;
            lane_scatter_avx512(out, n, out_t.data(), D);
            for (int l = 0; l < 16; ++l)
                for (int d = 0; d < D; ++d)
                    ASSERT_EQ(out[l][d], l < n ? out_t[size_t(16 * d + l)] : -7.0f)
                        << "D " << D << " n " << n << " dim " << d << " lane " << l;
        }
}

// The bf16 lane kernels against double sums of their bf16 operands (bf16 products are exact in
// f32, so what is left is f32 summing): the queries laid out in pairs and rounded to nearest even;
// scores of 16 key rows for every compiled head size and 48 (the generic loop); the probabilities
// in slot pairs, each slot's lanes outside its bits zeroed, the same in place; the weighted sum
// over 71 slots (an odd count: the last pair's second slot is the pad), slots no lane has holding
// NaN in their value rows and adding nothing, in two pieces with the fetch-ahead the same bits.
TEST(Attention, Bf16LaneKernelsMatchADoubleReference) {
    if (!cpu_has_avx512_bf16()) GTEST_SKIP() << "no AVX-512 BF16 on this CPU";
    using namespace attention_detail;
    auto bf = [](float x) { return double(bf16_to_f32(f32_to_bf16(x))); };
    for (int D : {16, 32, 48, 64, 128, 256}) {
        const auto qt = randn(size_t(16 * D), 130 + D);
        std::vector<uint16_t> qt2(size_t(16 * D));
        lane_queries_bf16(qt2.data(), qt.data(), D);
        for (int d = 0; d < D; ++d)
            for (int l = 0; l < 16; ++l)
                ASSERT_EQ(qt2[size_t(32 * (d / 2) + 2 * l + d % 2)],
                          f32_to_bf16(qt[size_t(16 * d + l)]))
                    << "D " << D << " dim " << d << " lane " << l;
        std::vector<float> in_place = qt;  // lane_queries_bf16 may write over its input
        lane_queries_bf16(reinterpret_cast<uint16_t *>(in_place.data()), in_place.data(), D);
        ASSERT_EQ(std::memcmp(in_place.data(), qt2.data(), qt2.size() * 2), 0) << "D " << D;
        const auto kf = randn(size_t(40) * D, 131);
        std::vector<uint16_t> k(kf.size());
        for (size_t i = 0; i < k.size(); ++i) k[i] = f32_to_bf16(kf[i]);
        std::vector<float> s(256), again(256);
        lane_scores_bf16(s.data(), qt2.data(), k.data() + D, D, 0.25f, nullptr);
        lane_scores_bf16(again.data(), qt2.data(), k.data() + D, D, 0.25f, k.data() + 17 * D);
        ASSERT_EQ(std::memcmp(s.data(), again.data(), s.size() * 4), 0) << "D " << D;
        for (int t = 0; t < 16; ++t)
            for (int l = 0; l < 16; ++l) {
                double ref = 0, mag = 0;
                for (int d = 0; d < D; ++d) {
                    const double x =
                        bf(qt[size_t(16 * d + l)]) * bf16_to_f32(k[size_t((1 + t) * D + d)]);
                    ref += x;
                    mag += std::fabs(x);
                }
                ASSERT_NEAR(s[size_t(16 * t + l)], 0.25 * ref, 1e-6 * (1 + mag))
                    << "D " << D << " key " << t << " lane " << l;
            }
    }
    const int n = 71, pairs = 36, D = 32;
    std::vector<uint16_t> lanes(2 * pairs, 0);
    for (int j = 0; j < n; ++j)  // lane l has slot j when (j * 7 + l) % 5 < 3, lane 3 none, 9 all
        for (int l = 0; l < 16; ++l)
            if (l == 9 || (l != 3 && (j * 7 + l) % 5 < 3)) lanes[size_t(j)] |= uint16_t(1u << l);
    lanes[20] = lanes[21] = 0;  // a pair no lane has
    lanes[33] = 0;              // a slot no lane has beside one some lanes have
    auto p = randn(size_t(16 * 2 * pairs), 140);
    for (auto &x : p) x = std::fabs(x);
    std::vector<uint16_t> p2(size_t(32 * pairs));
    lane_pairs_bf16(p2.data(), p.data(), lanes.data(), pairs);
    for (int j = 0; j < 2 * pairs; ++j)
        for (int l = 0; l < 16; ++l) {
            const bool has = lanes[size_t(j)] >> l & 1;
            ASSERT_EQ(p2[size_t(32 * (j / 2) + 2 * l + j % 2)],
                      has ? f32_to_bf16(p[size_t(16 * j + l)]) : uint16_t(0))
                << "slot " << j << " lane " << l;
        }
    std::vector<float> p_in_place = p;
    lane_pairs_bf16(reinterpret_cast<uint16_t *>(p_in_place.data()), p_in_place.data(),
                    lanes.data(), pairs);
    ASSERT_EQ(std::memcmp(p_in_place.data(), p2.data(), p2.size() * 2), 0);
    const auto vf = randn(size_t(2 * pairs + 40) * D, 141);
    std::vector<uint16_t> v2(vf.size());  // slot pairs: [pair][dim][2]
    for (int j = 0; j < 2 * pairs + 40; ++j)
        for (int d = 0; d < D; ++d)
            v2[size_t((j / 2) * 2 * D + 2 * d + j % 2)] = j < 2 * pairs && !lanes[size_t(j)]
                                                              ? uint16_t(0x7fc0)  // NaN
                                                              : f32_to_bf16(vf[size_t(j * D + d)]);
    const auto start = randn(size_t(16 * D), 142);
    std::vector<float> o = start, o2 = start;
    lane_weighted_sum_bf16(o.data(), p2.data(), v2.data(), lanes.data(), pairs, D, nullptr, 0);
    lane_weighted_sum_bf16(o2.data(), p2.data(), v2.data(), lanes.data(), 15, D,
                           v2.data() + 15 * 2 * D, 20);  // in two pieces: the same bits
    lane_weighted_sum_bf16(o2.data(), p2.data() + 32 * 15, v2.data() + 15 * 2 * D,
                           lanes.data() + 30, pairs - 15, D, v2.data() + pairs * 2 * D, 20);
    ASSERT_EQ(std::memcmp(o.data(), o2.data(), o.size() * 4), 0);
    for (int l = 0; l < 16; ++l)
        for (int d = 0; d < D; ++d) {
            double ref = start[size_t(16 * d + l)], mag = std::fabs(ref);
            for (int j = 0; j < n; ++j) {
                if (!(lanes[size_t(j)] >> l & 1)) continue;
                const double x = bf(p[size_t(16 * j + l)]) * bf(vf[size_t(j * D + d)]);
                ref += x;
                mag += std::fabs(x);
            }
            ASSERT_NEAR(o[size_t(16 * d + l)], ref, 1e-6 * (1 + mag)) << "lane " << l << " d " << d;
        }
}
