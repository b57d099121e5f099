// Tensor-core kernels against plain double-precision loops, and every GEMM path against the
// portable one. Needs nothing but the core sources, so it also builds for other architectures
// (tests/cross: aarch64 under qemu-user).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <random>
#include <thread>
#include <vector>

#if defined(__linux__)
#include <sched.h>
#endif

#include "base/half.h"
#include "core/cpu.h"
#include "core/gemm.h"
#include "core/ops.h"
#include "core/quant.h"
#include "core/rng.h"
#include "core/thread_pool.h"
#include "pinned_thread.h"
#include "random.h"

using namespace bh07;
using bh07::test::randn;

namespace {
// A packed f32 WeightMatrix over w (storage keeps the panels alive).
WeightMatrix packed(const std::vector<float> &w, int N, int K, std::vector<float> &storage) {
    storage.resize(packed_f32_floats(N, K));
    pack_f32_panels(w.data(), N, K, storage.data());
    WeightMatrix m{w.data(), WeightType::kF32, N, K};
    m.packed = storage.data();
    return m;
}

}  // namespace

TEST(Gemm, MatchesDoubleReferenceOnAwkwardShapes) {
    ThreadPool pool(3);
    for (auto [M, N, K] : std::vector<std::tuple<int, int, int>>{{1, 1, 1},
                                                                 {1, 17, 9},
                                                                 {2, 4, 8},
                                                                 {3, 33, 70},
                                                                 {5, 16, 64},
                                                                 {21, 50, 200},
                                                                 {64, 31, 129}}) {
        auto x = randn(size_t(M) * K, 1), w = randn(size_t(N) * K, 2), b = randn(size_t(N), 3);
        std::vector<float> y(size_t(M) * N), y_plain(size_t(M) * N), panels;
        Exec ex{pool};
        matmul(y.data(), x.data(), packed(w, N, K, panels), b.data(), M, ex);
        matmul(y_plain.data(), x.data(), WeightMatrix{w.data(), WeightType::kF32, N, K}, b.data(),
               M, ex);
        for (int m = 0; m < M; ++m)
            for (int n = 0; n < N; ++n) {
                double r = b[n];
                for (int k = 0; k < K; ++k)
                    r += double(x[size_t(m) * K + k]) * w[size_t(n) * K + k];
                ASSERT_NEAR(y[size_t(m) * N + n], r, 1e-4 * (1 + std::sqrt(double(K))))
                    << M << "x" << N << "x" << K << " at " << m << "," << n;
                ASSERT_NEAR(y_plain[size_t(m) * N + n], r, 1e-4 * (1 + std::sqrt(double(K))));
            }
    }
}

TEST(Gemm, Avx2PathAgreesWithTheGenericPath) {
    if (!cpu_has_avx2_fma()) GTEST_SKIP() << "no AVX2+FMA here: the generic path is the only one";
    const int M = 37, N = 45, K = 259;
    auto x = randn(size_t(M) * K, 4), w = randn(size_t(N) * K, 5);
    std::vector<float> a(size_t(M) * N), b(size_t(M) * N);
    std::vector<float> panels;
    WeightMatrix pm = packed(w, N, K, panels);
    for (int p = 0; p < (N + 15) / 16; ++p) {
        gemm_detail::panel_generic(a.data(), x.data(), pm.packed, nullptr, M, N, K, p);
        gemm_detail::panel_avx2(b.data(), x.data(), pm.packed, nullptr, M, N, K, p);
    }
    for (size_t i = 0; i < a.size(); ++i) ASSERT_NEAR(a[i], b[i], 1e-4) << i;
    std::printf("gemm path in use: %s\n", kernel_path_name());
}

TEST(Gemm, HalfPanelsGiveTheF32ProductOfTheWidenedWeights) {
    // f16 and bf16 weights kept in 16 bits: exactly the f32 kernel on the widened values, on each
    // path that reads 16-bit panels (AVX2 and NEON; rows 1 .. 13 cover both kernels' remainders).
    struct Path {
        const char *name;
        gemm_detail::PanelFn f32;
        decltype(&gemm_detail::panel_half_avx2) half;
    };
    std::vector<Path> paths;
    if (cpu_has_avx2_fma())
        paths.push_back({"avx2", gemm_detail::panel_avx2, gemm_detail::panel_half_avx2});
    if (cpu_has_neon())
        paths.push_back({"neon", gemm_detail::panel_neon, gemm_detail::panel_half_neon});
    if (paths.empty()) GTEST_SKIP() << "no AVX2/F16C or NEON on this CPU";
    const int N = 37, K = 70;
    auto w = randn(size_t(N) * K, 82), bias = randn(size_t(N), 83);
    for (const Path &path : paths)
        for (int M : {1, 4, 5, 6, 13}) {
            auto x = randn(size_t(M) * K, 81);
            for (bool bf16 : {false, true}) {
                std::vector<uint16_t> h(w.size()), panels(packed_half_count(N, K));
                std::vector<float> wide(w.size());
                for (size_t i = 0; i < w.size(); ++i) {
                    h[i] = bf16 ? f32_to_bf16(w[i]) : f32_to_f16(w[i]);
                    wide[i] = bf16 ? bf16_to_f32(h[i]) : f16_to_f32(h[i]);
                }
                pack_half_panels(h.data(), N, K, panels.data());
                std::vector<float> f32_panels;
                WeightMatrix pm = packed(wide, N, K, f32_panels);
                std::vector<float> a(size_t(M) * N), b(size_t(M) * N);
                for (int p = 0; p < (N + 15) / 16; ++p) {
                    path.f32(a.data(), x.data(), pm.packed, bias.data(), M, N, K, p, 1);
                    path.half(b.data(), x.data(), panels.data(), bf16, bias.data(), M, N, K, p, 1);
                }
                EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * 4), 0)
                    << path.name << (bf16 ? " bf16 " : " f16 ") << M << " rows";
            }
        }
}

// f16/bf16 Linear weights as the loader leaves them (model.cpp: the kernels' own 16-bit copy
// where the table makes one, else widened to f32 panels) through matmul, 1..3 threads: the same
// bits for any thread count, and the f32 product of the widened values.
TEST(Gemm, HalfMatmulThroughTheTable) {
    const int M = 11, N = 37, K = 70;
    auto x = randn(size_t(M) * K, 85), w = randn(size_t(N) * K, 86), bias = randn(size_t(N), 87);
    for (WeightType type : {WeightType::kF16, WeightType::kBF16}) {
        const bool bf16 = type == WeightType::kBF16;
        const WeightKernels *k = weight_kernels(type);
        ASSERT_NE(k, nullptr);
        std::vector<uint16_t> h(w.size());
        std::vector<float> wide(w.size());
        for (size_t i = 0; i < w.size(); ++i) {
            h[i] = bf16 ? f32_to_bf16(w[i]) : f32_to_f16(w[i]);
            wide[i] = bf16 ? bf16_to_f32(h[i]) : f16_to_f32(h[i]);
        }
        std::vector<float> f32_panels;
        WeightMatrix widened = packed(wide, N, K, f32_panels), wm = widened;
        std::vector<uint8_t> copy(k->copy_bytes ? k->copy_bytes(N, K) : 0);
        if (!k->widen) {
            ASSERT_NE(k->make_copy, nullptr) << k->name;
            k->make_copy(h.data(), N, K, copy.data());
            wm = WeightMatrix{nullptr, type, N, K};
            wm.packed_q = copy.data();
        }
        std::vector<uint8_t> act(activation_scratch_bytes(M, K));
        std::vector<float> ref(size_t(M) * N), y(ref.size());
        for (int t = 1; t <= 3; ++t) {
            ThreadPool pool(t);
            Exec ex{pool, act.data(), act.size()};
            matmul(t == 1 ? ref.data() : y.data(), x.data(), wm, bias.data(), M, ex);
            if (t > 1) {
                EXPECT_EQ(std::memcmp(ref.data(), y.data(), y.size() * 4), 0)
                    << k->name << " " << t;
            }
        }
        for (int m = 0; m < M; ++m)
            for (int n = 0; n < N; ++n) {
                double r = bias[n];
                for (int kk = 0; kk < K; ++kk)
                    r += double(x[size_t(m) * K + kk]) * wide[size_t(n) * K + kk];
                // bf16 products on the AVX-512 BF16 path round x to bf16 too.
                const double tol = k->converts_activations ? 2e-2 * (1 + std::fabs(r)) : 1e-4;
                ASSERT_NEAR(ref[size_t(m) * N + n], r, tol) << k->name << " " << m << "," << n;
            }
        std::printf("%s: %s\n", k->name, k->widen ? "widened to f32" : "the kernels' own copy");
    }
}

// The AVX-512 f32 kernel (one zmm per panel row, 14-row blocks of two panels) against the AVX2
// one: the same FMA chain per output, so the same bits, at every remainder of rows (1 .. 3 blocks
// + 1), columns (a partial panel, an odd panel left alone) and depth, with and without a bias;
// f32, f16 and bf16 panels.
TEST(Gemm, Avx512PathGivesTheAvx2PathsBits) {
    if (!cpu_has_avx512()) GTEST_SKIP() << "no AVX-512 F/BW/VL/DQ on this CPU";
    // Panels p .. p + 1 per call where there are two, as the table runs them.
    auto each_pair = [](int N, auto &&fn) {
        const int panels = (N + 15) / 16;
        for (int p = 0; p < panels; p += 2) fn(p, std::min(2, panels - p));
    };
    for (int N : {1, 16, 37, 48}) {
        for (int K : {1, 7, 64, 131}) {
            auto w = randn(size_t(N) * K, 90 + N + K), bias = randn(size_t(N), 91);
            std::vector<float> panels;
            WeightMatrix pm = packed(w, N, K, panels);
            std::vector<uint16_t> h(w.size()), hp(packed_half_count(N, K));
            for (int M = 1; M <= 43; ++M) {
                auto x = randn(size_t(M) * K, 92 + M);
                for (const float *b : {static_cast<const float *>(nullptr),
                                       static_cast<const float *>(bias.data())}) {
                    std::vector<float> a(size_t(M) * N, -1.0f), c(size_t(M) * N, -2.0f);
                    for (int p = 0; p < (N + 15) / 16; ++p)
                        gemm_detail::panel_avx2(a.data(), x.data(), pm.packed, b, M, N, K, p);
                    each_pair(N, [&](int p, int np) {
                        gemm_detail::panel_avx512(c.data(), x.data(), pm.packed, b, M, N, K, p, np);
                    });
                    ASSERT_EQ(std::memcmp(a.data(), c.data(), a.size() * 4), 0)
                        << M << "x" << N << "x" << K << (b ? " with bias" : "");
                }
                for (bool bf16 : {false, true}) {
                    for (size_t i = 0; i < w.size(); ++i)
                        h[i] = bf16 ? f32_to_bf16(w[i]) : f32_to_f16(w[i]);
                    pack_half_panels(h.data(), N, K, hp.data());
                    std::vector<float> a(size_t(M) * N), c(size_t(M) * N);
                    for (int p = 0; p < (N + 15) / 16; ++p)
                        gemm_detail::panel_half_avx2(a.data(), x.data(), hp.data(), bf16,
                                                     bias.data(), M, N, K, p);
                    each_pair(N, [&](int p, int np) {
                        gemm_detail::panel_half_avx512(c.data(), x.data(), hp.data(), bf16,
                                                       bias.data(), M, N, K, p, np);
                    });
                    ASSERT_EQ(std::memcmp(a.data(), c.data(), a.size() * 4), 0)
                        << M << "x" << N << "x" << K << (bf16 ? " bf16" : " f16");
                }
            }
        }
    }
}

// The NEON f32 kernel (AArch64) against one std::fma chain per output in k order, then + bias:
// its documented arithmetic, bit for bit, at every row remainder of its 5-row block (1 .. 3
// blocks + 1), ragged and whole panels, and several depths; and near the portable loop, which
// rounds each product.
TEST(Gemm, NeonPathIsOneFmaChainPerOutput) {
    if (!cpu_has_neon()) GTEST_SKIP() << "not an AArch64 build: no NEON kernel here";
    for (int N : {1, 16, 37}) {
        for (int K : {1, 7, 64, 131}) {
            auto w = randn(size_t(N) * K, 190 + N + K), bias = randn(size_t(N), 191);
            std::vector<float> panels;
            WeightMatrix pm = packed(w, N, K, panels);
            for (int M = 1; M <= 19; ++M) {
                auto x = randn(size_t(M) * K, 192 + M);
                for (const float *b : {static_cast<const float *>(nullptr),
                                       static_cast<const float *>(bias.data())}) {
                    std::vector<float> v(size_t(M) * N, NAN), g(size_t(M) * N, NAN);
                    for (int p = 0; p < (N + 15) / 16; ++p) {
                        gemm_detail::panel_neon(v.data(), x.data(), pm.packed, b, M, N, K, p);
                        gemm_detail::panel_generic(g.data(), x.data(), pm.packed, b, M, N, K, p);
                    }
                    for (int m = 0; m < M; ++m)
                        for (int n = 0; n < N; ++n) {
                            float acc = 0.0f;
                            for (int k = 0; k < K; ++k)
                                acc = std::fma(x[size_t(m) * K + k], w[size_t(n) * K + k], acc);
                            const float want = acc + (b ? b[n] : 0.0f), got = v[size_t(m) * N + n];
                            ASSERT_EQ(std::memcmp(&want, &got, 4), 0)
                                << M << "x" << N << "x" << K << " at " << m << "," << n << ": "
                                << got << " != " << want;
                            ASSERT_NEAR(got, g[size_t(m) * N + n], 1e-5 * (1 + std::sqrt(K)));
                        }
                }
            }
        }
    }
    std::printf("gemm path in use: %s\n", kernel_path_name());
}

TEST(Gemm, BitwiseIdenticalForAnyThreadCount) {
    for (int K : {77, 450}) {
        const int M = 29, N = 100;
        auto x = randn(size_t(M) * K, 6), w = randn(size_t(N) * K, 7);
        std::vector<float> ref(size_t(M) * N), panels;
        WeightMatrix pm = packed(w, N, K, panels);
        ThreadPool one(1);
        Exec ex1{one};
        matmul(ref.data(), x.data(), pm, nullptr, M, ex1);
        for (int t = 2; t <= 4; ++t) {
            ThreadPool pool(t);
            Exec ex{pool};
            std::vector<float> y(ref.size());
            matmul(y.data(), x.data(), pm, nullptr, M, ex);
            EXPECT_EQ(std::memcmp(y.data(), ref.data(), y.size() * 4), 0) << t << " threads";
        }
    }
}

TEST(Ops, Norms) {
    ThreadPool pool(2);
    const int R = 5, D = 37;
    auto x = randn(size_t(R) * D, 8), w = randn(size_t(D), 9), b = randn(size_t(D), 10);
    std::vector<float> y(x.size());
    layer_norm(y.data(), x.data(), w.data(), b.data(), R, D, 1e-6f, pool);
    for (int r = 0; r < R; ++r) {
        double mean = 0, var = 0;
        for (int i = 0; i < D; ++i) mean += x[r * D + i];
        mean /= D;
        for (int i = 0; i < D; ++i) var += std::pow(x[r * D + i] - mean, 2);
        var /= D;
        for (int i = 0; i < D; ++i)
            EXPECT_NEAR(y[r * D + i], (x[r * D + i] - mean) / std::sqrt(var + 1e-6) * w[i] + b[i],
                        1e-5);
    }
    rms_norm(y.data(), x.data(), w.data(), R, D, 1e-6f, pool);
    for (int r = 0; r < R; ++r) {
        double ss = 0;
        for (int i = 0; i < D; ++i) ss += double(x[r * D + i]) * x[r * D + i];
        for (int i = 0; i < D; ++i)
            EXPECT_NEAR(y[r * D + i], x[r * D + i] / std::sqrt(ss / D + 1e-6) * w[i], 1e-5);
    }
}

// The fused residual add and norm must leave the bits of add_inplace then rms_norm, in both
// buffers, for any thread count (rows not a multiple of a task's).
TEST(Ops, AddRmsNormIsTheAddThenTheNorm) {
    const int R = 19, D = 53;
    const auto x0 = randn(size_t(R) * D, 21), y0 = randn(size_t(R) * D, 22),
               w = randn(size_t(D), 23);
    ThreadPool one(1);
    std::vector<float> x_ref = x0, y_ref(y0.size());
    add_inplace(x_ref.data(), y0.data(), x_ref.size());
    rms_norm(y_ref.data(), x_ref.data(), w.data(), R, D, 1e-6f, one);
    for (int t = 1; t <= 3; ++t) {
        ThreadPool pool(t);
        std::vector<float> x = x0, y = y0;
        add_rms_norm(x.data(), y.data(), w.data(), R, D, 1e-6f, pool);
        EXPECT_EQ(std::memcmp(x.data(), x_ref.data(), x.size() * 4), 0) << t << " threads";
        EXPECT_EQ(std::memcmp(y.data(), y_ref.data(), y.size() * 4), 0) << t << " threads";
    }
    std::vector<float> row(static_cast<size_t>(D));
    rms_norm_row(row.data(), x_ref.data() + size_t(7) * D, w.data(), D, 1e-6f);
    EXPECT_EQ(std::memcmp(row.data(), y_ref.data() + size_t(7) * D, row.size() * 4), 0);
}

TEST(Ops, RopeRotatesPairsByPositionAngle) {
    const int hd = 8, pos = 5;
    std::vector<float> c(size_t(10) * hd / 2), s(c.size());
    rope_table(c.data(), s.data(), 10, hd, 1e4);
    auto x = randn(hd, 11);
    auto y = x;
    rope_apply(y.data(), 1, hd, c.data() + pos * hd / 2, s.data() + pos * hd / 2);
    for (int i = 0; i < hd / 2; ++i) {
        double a = pos * std::pow(1e4, -2.0 * i / hd);
        EXPECT_NEAR(y[i], x[i] * std::cos(a) - x[i + hd / 2] * std::sin(a), 1e-5);
        EXPECT_NEAR(y[i + hd / 2], x[i + hd / 2] * std::cos(a) + x[i] * std::sin(a), 1e-5);
    }
}

TEST(Rng, CounterBasedAndStandardNormal) {
    std::vector<float> a(10000), b(10);
    normal_noise(42, a.data(), a.size());
    normal_noise(42, b.data(), b.size());
    EXPECT_EQ(std::memcmp(a.data(), b.data(), b.size() * 4), 0);  // prefix of the same stream
    double mean = 0, var = 0;
    for (float x : a) mean += x;
    mean /= double(a.size());
    for (float x : a) var += (x - mean) * (x - mean);
    var /= double(a.size());
    EXPECT_NEAR(mean, 0.0, 0.05);
    EXPECT_NEAR(var, 1.0, 0.05);
    normal_noise(43, b.data(), b.size());
    EXPECT_NE(std::memcmp(a.data(), b.data(), b.size() * 4), 0);
}

TEST(ThreadPool, RunsEveryTaskOnce) {
    for (int t = 1; t <= 4; ++t) {
        ThreadPool pool(t);
        std::vector<int> hits(1000, 0);
        for (int rep = 0; rep < 50; ++rep)
            pool.parallel_for(1000, [&](int i, int) { hits[size_t(i)]++; });
        for (int h : hits) ASSERT_EQ(h, 50);
    }
}

// Exact GELU, x/2 (1 + erf(x / sqrt 2)), against a double reference over the activations' range.
// The bound is 8 float ulps of erf, carried through the product (|x| / 2 of them where 1 + erf
// cancels, x below about -3): Eigen's vectorised erf is a rational fit documented "a couple of
// ulp" on [-4, 4]; measured, it overshoots -1 by 4 ulps near x / sqrt 2 = -4, so GELU(-5.65) is
// +6.7e-7 instead of -4.5e-8 (std::erf, used before, was within 2).
TEST(Ops, GeluIsTheErfFormWithinAFewUlp) {
    ThreadPool pool(2);
    std::vector<float> x;
    for (int i = -12000; i <= 12000; ++i) x.push_back(float(i) * 1e-3f);  // -12 .. 12
    for (float v : {0.0f, -0.0f, 1e-30f, -1e-30f, 3e4f, -3e4f}) x.push_back(v);
    const size_t n = x.size();
    x.push_back(std::nanf(""));
    std::vector<float> y = x;
    gelu_inplace(y.data(), y.size(), pool);
    double worst = 0;
    for (size_t i = 0; i < n; ++i) {
        const double v = x[i], ref = 0.5 * v * (1.0 + std::erf(v / std::sqrt(2.0)));
        const double err = std::fabs(double(y[i]) - ref);
        const double bound = 8.0 * 6e-8 * (std::fabs(ref) + 0.5 * std::fabs(v)) + 1e-38;
        worst = std::max(worst, err / bound);
        ASSERT_LE(err, bound) << "x = " << v << ": " << y[i] << " against " << ref;
    }
    EXPECT_TRUE(std::isnan(y[n]));  // NaN stays NaN
    std::printf("[gelu] worst error %.2f of the bound\n", worst);
}

// Regions back to back (the workers still spinning), and after pauses past the spin (the workers
// asleep on the condition variable), on pools that spin and on one with more threads than cores
// (which never spins): every task once, its thread index in range and never running two tasks at
// once (a task's scratch is its thread's). A lost wake-up hangs here.
TEST(ThreadPool, RunsEveryRegionWhetherTheWorkersSpinOrSleep) {
    const int sizes[] = {2, 3, ThreadPool::usable_cores() + 2};
    for (int t : sizes) {
        ThreadPool pool(t);
        std::vector<std::atomic<int>> hits(97);
        std::vector<std::atomic<int>> busy(static_cast<size_t>(t));
        for (auto &h : hits) h = 0;
        for (auto &b : busy) b = 0;
        std::atomic<int> bad_thread{0}, shared_thread{0};
        long expected = 0;
        for (int rep = 0; rep < 60; ++rep) {
            const int n = 1 + rep % 97;
            pool.parallel_for(n, [&](int i, int thread) {
                if (thread < 0 || thread >= t) {
                    ++bad_thread;
                    return;
                }
                if (busy[size_t(thread)].fetch_add(1) != 0) ++shared_thread;
                for (volatile int spin = 0; spin < 200 * (i % 7); ++spin) {
                }
                hits[size_t(i)]++;
                busy[size_t(thread)].fetch_sub(1);
            });
            expected += n;
            if (rep % 3 == 1) std::this_thread::sleep_for(3 * ThreadPool::kSpin);
        }
        EXPECT_EQ(bad_thread.load(), 0) << t << " threads";
        EXPECT_EQ(shared_thread.load(), 0) << t << " threads";
        long total = 0;
        for (auto &h : hits) total += h;
        EXPECT_EQ(total, expected) << t << " threads";
    }
}

// A thread that is held up does not hold the region up by its share: the others take the tasks
// it has not started. Here thread 0 (the caller) sleeps 200 ms in its first task while the rest
// run; with each thread's tasks fixed in advance, thread 0 would run a 1/size share of them.
TEST(ThreadPool, ThreadsTakeTheTasksAHeldUpThreadHasNotStarted) {
    ThreadPool pool(3);
    std::vector<int> ran_on(60, -1);
    std::atomic<bool> held{false};
    pool.parallel_for(60, [&](int i, int thread) {
        ran_on[size_t(i)] = thread;
        if (thread == 0 && !held.exchange(true))
            std::this_thread::sleep_for(std::chrono::milliseconds(200));
    });
    // (0 where the workers took every task before the caller claimed one.)
    const int by_caller = int(std::count(ran_on.begin(), ran_on.end(), 0));
    EXPECT_LE(by_caller, 5) << "the caller slept 200 ms in its first task";
    EXPECT_EQ(std::count(ran_on.begin(), ran_on.end(), -1), 0);
}

// Per-thread set-up (the trainer's thread-local GEMM scratch) reaches every thread once, each
// on its own OS thread, however the tasks of other regions were shared.
TEST(ThreadPool, OnEveryThreadCallsEachThreadOnce) {
    for (int t : {1, 2, 3, 5}) {
        ThreadPool pool(t);
        for (int rep = 0; rep < 20; ++rep) {
            pool.parallel_for(7, [](int, int) {});
            std::vector<std::thread::id> ids(static_cast<size_t>(t));
            std::vector<int> calls(static_cast<size_t>(t), 0);
            pool.on_every_thread([&](int thread) {
                calls[size_t(thread)]++;
                ids[size_t(thread)] = std::this_thread::get_id();
            });
            for (int i = 0; i < t; ++i) ASSERT_EQ(calls[size_t(i)], 1) << t << " threads";
            std::sort(ids.begin(), ids.end());
            EXPECT_EQ(std::unique(ids.begin(), ids.end()), ids.end()) << t << " threads";
            EXPECT_EQ(ids.size(), size_t(t));
        }
    }
}

#if defined(__linux__)
// n_threads = 0 means one thread per core this process may use: a thread pinned to one CPU (as
// taskset or a cgroup cpuset would) sees one.
TEST(ThreadPool, UsableCoresFollowTheAffinity) {
    cpu_set_t all;
    ASSERT_EQ(sched_getaffinity(0, sizeof(all), &all), 0);
    EXPECT_EQ(ThreadPool::usable_cores(), CPU_COUNT(&all));
    int seen = -1;
    ASSERT_TRUE(test::run_pinned_to_one_cpu([&] { seen = ThreadPool::usable_cores(); }));
    EXPECT_EQ(seen, 1);
}
#endif

// ------------------------------------------------------------------------- quantised weights

namespace {
// Rows of x quantised as the GEMM does it, into `storage`.
ActRows quantize_activations(const std::vector<float> &x, int M, int K,
                             std::vector<uint8_t> &storage) {
    storage.resize(activation_scratch_bytes(M, K));
    ActRows a;
    a.base = storage.data();
    a.K = K;
    for (int m = 0; m < M; ++m)
        quantize_activation_row(x.data() + size_t(m) * K, K, const_cast<float *>(a.d(m)),
                                const_cast<int32_t *>(a.neg_sums(m)), const_cast<int8_t *>(a.q(m)));
    return a;
}

template <class Block>
std::vector<Block> quantize_matrix(const std::vector<float> &w, int N, int K) {
    std::vector<Block> q(size_t(N) * K / kQBlock);
    for (int n = 0; n < N; ++n) {
        if constexpr (sizeof(Block) == sizeof(BlockQ8_0))
            quantize_row_q8_0(w.data() + size_t(n) * K, q.data() + size_t(n) * K / kQBlock, K);
        else
            quantize_row_q4_0(w.data() + size_t(n) * K, q.data() + size_t(n) * K / kQBlock, K);
    }
    return q;
}
std::vector<BlockQ4K> quantize_q4_k(const std::vector<float> &w, int N, int K) {
    std::vector<BlockQ4K> q(size_t(N) * K / kQ4KBlock);
    for (int n = 0; n < N; ++n)
        quantize_row_q4_k(w.data() + size_t(n) * K, q.data() + size_t(n) * K / kQ4KBlock, K);
    return q;
}
}  // namespace

TEST(Gemm, Bf16KernelMatchesADoubleProductOfBf16Values) {
    if (!cpu_has_avx512_bf16()) GTEST_SKIP() << "no AVX-512 BF16 on this CPU";
    std::vector<std::tuple<int, int, int>> shapes{
        {1, 1, 1}, {1, 17, 9}, {5, 16, 64}, {13, 33, 31}, {600, 20, 40}};
    for (int M = 2; M <= 25; ++M) shapes.emplace_back(M, 18, 7);
    for (auto [M, N, K] : shapes) {
        auto x = randn(size_t(M) * K, 51 + M), wf = randn(size_t(N) * K, 52),
             bias = randn(size_t(N), 53);
        std::vector<uint16_t> w(wf.size()), panels(packed_bf16_halves(N, K));
        for (size_t i = 0; i < w.size(); ++i) w[i] = f32_to_bf16(wf[i]);
        pack_bf16_panels(w.data(), N, K, panels.data());
        const int K2 = (K + 1) / 2;
        std::vector<uint16_t> xb(size_t(M) * K2 * 2, 0xffff);
        for (int m = 0; m < M; ++m) {
            gemm_detail::convert_row_bf16(x.data() + size_t(m) * K, K,
                                          xb.data() + size_t(m) * K2 * 2);
            for (int k = 0; k < 2 * K2; ++k)  // round to nearest even, and a zero pad
                ASSERT_EQ(xb[size_t(m) * K2 * 2 + k],
                          k < K ? f32_to_bf16(x[size_t(m) * K + k]) : uint16_t(0))
                    << m << " " << k;
        }
        std::vector<float> y(size_t(M) * N, NAN);
        for (int p = 0; p < (N + 15) / 16; ++p)
            gemm_detail::panel_avx512bf16(y.data(), xb.data(), panels.data(), bias.data(), M, N, K,
                                          p);
        for (int m = 0; m < M; ++m)
            for (int n = 0; n < N; ++n) {
                double ref = bias[n], mag = std::fabs(bias[n]);
                for (int k = 0; k < K; ++k) {
                    const double t = double(bf16_to_f32(xb[size_t(m) * K2 * 2 + k])) *
                                     bf16_to_f32(w[size_t(n) * K + k]);
                    ref += t;
                    mag += std::fabs(t);
                }
                ASSERT_NEAR(y[size_t(m) * N + n], ref, 1e-6 * (1 + mag))
                    << M << "x" << N << "x" << K << " at " << m << "," << n;
            }
    }
}

TEST(Gemm, Bf16MatmulIsBitwiseIdenticalForAnyThreadCount) {
    if (!use_avx512_bf16()) GTEST_SKIP() << "AVX-512 BF16 path not in use";
    const int M = 70, N = 50, K = 96;
    auto x = randn(size_t(M) * K, 61), wf = randn(size_t(N) * K, 62);
    std::vector<uint16_t> w(wf.size()), panels(packed_bf16_halves(N, K));
    for (size_t i = 0; i < w.size(); ++i) w[i] = f32_to_bf16(wf[i]);
    pack_bf16_panels(w.data(), N, K, panels.data());
    WeightMatrix wm{nullptr, WeightType::kBF16, N, K};
    wm.packed_q = panels.data();
    std::vector<uint8_t> act(activation_scratch_bytes(M, K));
    std::vector<float> ref(size_t(M) * N), y(ref.size());
    for (int t = 1; t <= 3; ++t) {
        ThreadPool pool(t);
        Exec ex{pool, act.data(), act.size()};
        matmul(t == 1 ? ref.data() : y.data(), x.data(), wm, nullptr, M, ex);
        if (t > 1) {
            EXPECT_EQ(std::memcmp(ref.data(), y.data(), y.size() * 4), 0) << t;
        }
    }
}

TEST(Quant, RoundTripErrorIsWithinHalfAStep) {
    auto x = randn(32 * 64, 21);
    std::vector<BlockQ8_0> q8(64);
    std::vector<BlockQ4_0> q4(64);
    quantize_row_q8_0(x.data(), q8.data(), int(x.size()));
    quantize_row_q4_0(x.data(), q4.data(), int(x.size()));
    std::vector<float> y8(x.size()), y4(x.size());
    dequantize_row_q8_0(q8.data(), y8.data(), int(x.size()));
    dequantize_row_q4_0(q4.data(), y4.data(), int(x.size()));
    for (size_t b = 0; b < 64; ++b) {
        float d8 = std::fabs(f16_to_f32(q8[b].d)), d4 = std::fabs(f16_to_f32(q4[b].d));
        for (size_t i = b * 32; i < b * 32 + 32; ++i) {
            // Half a step (plus float rounding); q4_0 puts the extreme at -8 so the other end,
            // clamped at +7, can be a whole step off.
            EXPECT_LE(std::fabs(x[i] - y8[i]), 0.5f * d8 * 1.0001f + 1e-6f);
        }
        (void)d4;
    }
    // q4_0 searches its scale for the least squared error: never worse than ggml's plain q4_0
    // (the extreme at -8, codes floor(x / d + 8.5)) on any block, and better on the whole.
    double sse_new = 0, sse_ggml = 0;
    for (size_t b = 0; b < 64; ++b) {
        const float *xb = x.data() + b * 32;
        float amax = 0, max = 0;
        for (int i = 0; i < 32; ++i)
            if (std::fabs(xb[i]) > amax) amax = std::fabs(xb[i]), max = xb[i];
        const float d = f16_to_f32(f32_to_f16(max / -8.0f)), id = d != 0 ? 1 / d : 0;
        double e_ggml = 0, e_new = 0;
        for (int i = 0; i < 32; ++i) {
            const int v = std::min(15, std::max(0, int(std::floor(xb[i] * id + 8.5f))));
            e_ggml += std::pow(double(xb[i]) - double(d) * (v - 8), 2);
            e_new += std::pow(double(xb[i]) - double(y4[b * 32 + i]), 2);
        }
        EXPECT_LE(e_new, e_ggml * (1 + 1e-12)) << "block " << b;
        sse_new += e_new, sse_ggml += e_ggml;
    }
    std::printf("q4_0 squared error: %.4g, ggml's plain rounding %.4g (%.1f %% less)\n", sse_new,
                sse_ggml, 100 * (1 - sse_new / sse_ggml));
    EXPECT_LT(sse_new, 0.9 * sse_ggml);
    std::vector<float> zero(32, 0.0f), back(32, 1.0f);
    quantize_row_q8_0(zero.data(), q8.data(), 32);
    dequantize_row_q8_0(q8.data(), back.data(), 32);
    for (float v : back) EXPECT_EQ(v, 0.0f);
}

namespace {
// A quantised matrix as the loader leaves it: data as stored, plus the kernels' own copy where
// this process's table makes one (into copy, which must outlive the matrix).
WeightMatrix as_loaded(const void *data, WeightType type, int N, int K,
                       std::vector<uint8_t> &copy) {
    WeightMatrix w{data, type, N, K};
    const WeightKernels *k = weight_kernels(type);
    if (k && k->make_copy) {
        copy.resize(k->copy_bytes(N, K));
        k->make_copy(data, N, K, copy.data());
        w.packed_q = copy.data();
    }
    return w;
}
}  // namespace

// The portable tiles against a double product of the dequantised values, and this process's
// kernels (its table's row for the type: panels where it makes them) against the tiles.
TEST(Quant, EveryPathMatchesTheDequantisedProduct) {
    const int M = 7, N = 37, K = 96;
    auto x = randn(size_t(M) * K, 22), wf = randn(size_t(N) * K, 23), bias = randn(size_t(N), 24);
    std::vector<uint8_t> act;
    ActRows a = quantize_activations(x, M, K, act);
    auto q8 = quantize_matrix<BlockQ8_0>(wf, N, K);
    auto q4 = quantize_matrix<BlockQ4_0>(wf, N, K);
    for (int type : {8, 2}) {
        const void *w = type == 8 ? static_cast<const void *>(q8.data()) : q4.data();
        std::vector<float> wd(wf.size());
        for (int n = 0; n < N; ++n) {
            if (type == 8)
                dequantize_row_q8_0(q8.data() + size_t(n) * K / 32, wd.data() + size_t(n) * K, K);
            else
                dequantize_row_q4_0(q4.data() + size_t(n) * K / 32, wd.data() + size_t(n) * K, K);
        }
        std::vector<float> g(size_t(M) * N), v(size_t(M) * N);
        quant_detail::qgemm_tile_generic(g.data(), a, w, WeightType(type), bias.data(), M, N, 0, N);
        std::vector<uint8_t> copy;
        const WeightMatrix wm = as_loaded(w, WeightType(type), N, K, copy);
        ThreadPool pool(1);
        std::vector<uint8_t> scratch(activation_scratch_bytes(M, K));
        Exec ex{pool, scratch.data(), scratch.size()};
        matmul(v.data(), x.data(), wm, bias.data(), M, ex);
        for (int m = 0; m < M; ++m)
            for (int n = 0; n < N; ++n) {
                double r = bias[n];
                for (int k = 0; k < K; ++k) {
                    double xq = double(a.d(m)[k / 32]) * a.q(m)[k];
                    r += xq * wd[size_t(n) * K + k];
                }
                ASSERT_NEAR(g[size_t(m) * N + n], r, 1e-4 * (1 + std::fabs(r)))
                    << type << " " << m << "," << n;
                ASSERT_NEAR(v[size_t(m) * N + n], g[size_t(m) * N + n], 1e-5 * (1 + std::fabs(r)));
            }
    }
}

TEST(Quant, Avx2ActivationQuantisationGivesTheSameBytes) {
    if (!cpu_has_avx2_fma()) GTEST_SKIP() << "no AVX2 on this CPU";
    const int K = 256;
    auto x = randn(size_t(K), 41);
    for (int i = 0; i < 32; ++i) x[i] = 0.0f;             // an all-zero block
    x[40] = 1e-30f;                                       // a tiny amax
    for (int i = 64; i < 96; ++i) x[i] = 0.5f * (i % 5);  // ties at .5 steps after scaling
    std::vector<float> d0(K / 32), d1(K / 32);
    std::vector<int32_t> s0(K / 32), s1(K / 32);
    std::vector<int8_t> q0(K), q1(K);
    quantize_activation_row(x.data(), K, d0.data(), s0.data(), q0.data());
    quant_detail::quantize_activation_row_avx2(x.data(), K, d1.data(), s1.data(), q1.data());
    EXPECT_EQ(std::memcmp(d0.data(), d1.data(), d0.size() * 4), 0);
    EXPECT_EQ(s0, s1);
    EXPECT_EQ(q0, q1);
}

void matmul_thread_invariance(int N) {
    const int M = 19, K = 256;
    auto x = randn(size_t(M) * K, 25), wf = randn(size_t(N) * K, 26);
    auto q8 = quantize_matrix<BlockQ8_0>(wf, N, K);
    auto q4 = quantize_matrix<BlockQ4_0>(wf, N, K);
    auto qk = quantize_q4_k(wf, N, K);
    std::vector<BlockQ4KSub> qk_rows(size_t(N) * K / kQBlock);
    repack_q4_k_rows(qk.data(), N, K, qk_rows.data());
    std::vector<uint8_t> act(activation_scratch_bytes(M, K)), tile_act;
    const ActRows a = quantize_activations(x, M, K, tile_act);
    for (WeightType type : {WeightType::kQ8_0, WeightType::kQ4_0, WeightType::kQ4_K}) {
        const void *data = type == WeightType::kQ8_0   ? static_cast<const void *>(q8.data())
                           : type == WeightType::kQ4_0 ? static_cast<const void *>(q4.data())
                                                       : static_cast<const void *>(qk.data());
        const WeightKernels *k = weight_kernels(type);
        ASSERT_NE(k, nullptr);
        ASSERT_TRUE(type != WeightType::kQ4_K || k->make_copy) << "q4_k is never read as stored";
        std::vector<uint8_t> copy;
        const WeightMatrix w = as_loaded(data, type, N, K, copy);
        std::vector<float> tiles(size_t(M) * N), ref(size_t(M) * N), y(ref.size());
        quant_detail::qgemm_tile_generic(tiles.data(), a,
                                         type == WeightType::kQ4_K ? qk_rows.data() : data, type,
                                         nullptr, M, N, 0, N);
        for (int t = 1; t <= 3; ++t) {
            ThreadPool pool(t);
            Exec ex{pool, act.data(), act.size()};
            matmul(t == 1 ? ref.data() : y.data(), x.data(), w, nullptr, M, ex);
            if (t > 1) {
                EXPECT_EQ(std::memcmp(ref.data(), y.data(), y.size() * 4), 0)
                    << k->name << " " << t;
            }
        }
        for (size_t i = 0; i < ref.size(); ++i)
            ASSERT_NEAR(ref[i], tiles[i], 1e-5 * (1 + std::fabs(tiles[i]))) << k->name << " " << i;
        std::printf("%s: %s\n", k->name, k->make_copy ? "the kernels' own copy" : "ggml blocks");
    }
}

// matmul on q8_0, q4_0 and q4_k weights as the loader leaves them (the kernels' own copy where
// the table makes one: VNNI or sdot panels, q4_k's sub-block rows; else the ggml blocks), for 1..3
// threads: the same bits, and near the portable tiles.
TEST(Quant, MatmulIsBitwiseIdenticalForAnyThreadCount) {
    // N = 600: 38 panels, cut into runs of 12, 6 and 4 panels for 1, 2 and 3 threads.
    for (const int N : {70, 600}) matmul_thread_invariance(N);
}

TEST(Quant, VnniPanelsMatchThePortablePath) {
    // Every VNNI kernel this CPU has, whatever BH07_KERNEL chose. Shapes cover each row remainder
    // of the 6-row AVX-512 group and of the 3-row AVX-VNNI block, a ragged panel, an odd panel
    // left alone by the AVX-512 kernel's pairs (N = 37), pairs of whole panels (N = 64) and, for
    // one call over a run of panels, odd and even runs (N = 150: ten panels, 96: six). The
    // AVX-512 kernel reads ActGroups, the same quantised bytes regrouped, and does the same
    // arithmetic in the same order as the 256-bit one: where both run, their bits agree.
    const bool avx = cpu_has_avx_vnni(), avx512 = cpu_has_avx512_vnni();
    if (!avx && !avx512) GTEST_SKIP() << "no AVX-VNNI or AVX-512 VNNI on this CPU";
    std::vector<std::tuple<int, int, int>> shapes{{1, 16, 32},   {2, 37, 96},   {7, 45, 256},
                                                  {64, 33, 64},  {600, 16, 64}, {13, 64, 128},
                                                  {20, 150, 64}, {1, 96, 64}};
    for (int M = 3; M <= 25; ++M) shapes.emplace_back(M, 20, 64);
    for (auto [M, N, K] : shapes) {
        auto x = randn(size_t(M) * K, 31 + M), wf = randn(size_t(N) * K, 32),
             bias = randn(size_t(N), 33);
        std::vector<uint8_t> act, grouped(activation_scratch_bytes(M, K), 0xAB);
        ActRows a = quantize_activations(x, M, K, act);
        ActGroups ag;
        ag.base = grouped.data();
        ag.K = K;
        for (int m = 0; m < M; ++m)  // rows past M stay 0xAB, as nothing writes them in a session
            quantize_group_row(ag, m, x.data() + size_t(m) * K, quantize_activation_row);
        auto q8 = quantize_matrix<BlockQ8_0>(wf, N, K);
        auto q4 = quantize_matrix<BlockQ4_0>(wf, N, K);
        std::vector<PanelBlockQ8> panels(panel_q8_blocks(N, K));
        std::vector<PanelBlockQ4> panels4(panel_q4_blocks(N, K));
        repack_q8_0_panels(q8.data(), N, K, panels.data());
        repack_q4_0_panels(q4.data(), N, K, panels4.data());
        std::vector<float> g(size_t(M) * N), g4(size_t(M) * N);
        quant_detail::qgemm_tile_generic(g.data(), a, q8.data(), WeightType::kQ8_0, bias.data(), M,
                                         N, 0, N);
        quant_detail::qgemm_tile_generic(g4.data(), a, q4.data(), WeightType::kQ4_0, bias.data(), M,
                                         N, 0, N);
        std::vector<float> by_path[2][2];  // [wide][q4]
        for (int wide = 0; wide < 2; ++wide) {
            if (!(wide ? avx512 : avx)) continue;
            const char *name = wide ? "avx512vnni" : "avxvnni";
            std::vector<float> v(size_t(M) * N, NAN), v4(size_t(M) * N, NAN);
            const int panels_n = (N + 15) / 16;
            for (int p = 0; p < panels_n; p += wide ? 2 : 1) {
                if (wide) {
                    const int np = std::min(2, panels_n - p);
                    quant_detail::qgemm_panel_avx512vnni(v.data(), ag, panels.data(), bias.data(),
                                                         M, N, p, np);
                    quant_detail::qgemm_panel_avx512vnni(v4.data(), ag, panels4.data(), bias.data(),
                                                         M, N, p, np);
                } else {
                    quant_detail::qgemm_panel_avxvnni(v.data(), a, panels.data(), bias.data(), M, N,
                                                      p);
                    quant_detail::qgemm_panel_avxvnni(v4.data(), a, panels4.data(), bias.data(), M,
                                                      N, p);
                }
            }
            for (size_t i = 0; i < g4.size(); ++i)
                ASSERT_NEAR(v4[i], g4[i], 1e-5 * (1 + std::fabs(g4[i])))
                    << name << " q4 " << M << "x" << N << "x" << K << " at " << i;
            for (size_t i = 0; i < g.size(); ++i)
                ASSERT_NEAR(v[i], g[i], 1e-5 * (1 + std::fabs(g[i])))
                    << name << " q8 " << M << "x" << N << "x" << K << " at " << i;
            by_path[wide][0] = v;
            by_path[wide][1] = v4;
            if (wide) {  // one call over all the panels, as matmul's runs are: the pairs' bits
                std::vector<float> run(size_t(M) * N, NAN), run4(size_t(M) * N, NAN);
                quant_detail::qgemm_panel_avx512vnni(run.data(), ag, panels.data(), bias.data(), M,
                                                     N, 0, panels_n);
                quant_detail::qgemm_panel_avx512vnni(run4.data(), ag, panels4.data(), bias.data(),
                                                     M, N, 0, panels_n);
                ASSERT_EQ(std::memcmp(run.data(), v.data(), v.size() * 4), 0)
                    << "q8 run " << M << "x" << N << "x" << K;
                ASSERT_EQ(std::memcmp(run4.data(), v4.data(), v4.size() * 4), 0)
                    << "q4 run " << M << "x" << N << "x" << K;
            }
        }
        if (avx && avx512) {
            for (int q4 = 0; q4 < 2; ++q4) {
                ASSERT_EQ(std::memcmp(by_path[0][q4].data(), by_path[1][q4].data(), g.size() * 4),
                          0)
                    << (q4 ? "q4 " : "q8 ") << M << "x" << N << "x" << K;
            }
        }
    }
}

// The kernels that read the signed q8_0 panels and q4_0's: AVX2's maddubs kernel (3 rows x 16
// columns) and AArch64's sdot kernel (4 rows x 8 columns), each against the documented arithmetic:
// each block's exact int32 sum added as fma(float(sum), d_w * d_x, acc), blocks in order, then
// + bias; bit for bit, at every row remainder of either block, ragged halves and panels; and near
// the portable tiles, which round the product before the add. The extreme codes (q8_0's -127 and
// 127 against activations of -127 and 127, q4_0's 0 and 15) sit where maddubs would saturate.
TEST(Quant, SignedPanelKernelsAreTheFusedBlockSums) {
    using PanelS8 =
        void (*)(float *, const ActRows &, const PanelBlockS8 *, const float *, int, int, int);
    using PanelQ4 =
        void (*)(float *, const ActRows &, const PanelBlockQ4 *, const float *, int, int, int);
    struct Kernel {
        const char *name;
        PanelS8 s8;
        PanelQ4 q4;
    };
    std::vector<Kernel> kernels;
    if (cpu_has_avx2_fma())
        kernels.push_back({"avx2", quant_detail::qgemm_panel_avx2, quant_detail::qgemm_panel_avx2});
    if (cpu_has_neon_dotprod())
        kernels.push_back(
            {"neon_dot", quant_detail::qgemm_panel_neon_dot, quant_detail::qgemm_panel_neon_dot});
    if (kernels.empty()) GTEST_SKIP() << "neither AVX2 nor AArch64's dot product on this CPU";
    std::vector<std::tuple<int, int, int>> shapes{{1, 16, 32},  {2, 37, 96},  {7, 45, 256},
                                                  {64, 33, 64}, {13, 8, 128}, {5, 3, 32}};
    for (int M = 1; M <= 13; ++M) shapes.emplace_back(M, 20, 64);
    for (const Kernel &kernel : kernels)
        for (auto [M, N, K] : shapes) {
            auto x = randn(size_t(M) * K, 331 + M), wf = randn(size_t(N) * K, 332),
                 bias = randn(size_t(N), 333);
            // The first block of every row and column at the extremes: x = +-127 where w = +-127,
            // then q8_0's -127 codes made -128, which no quantiser writes but a file may hold
            // (each maddubs pair up to 2 * 128 * 127); and w's q4_0 codes 0 and 15.
            for (int m = 0; m < M; ++m)
                for (int i = 0; i < 32; ++i) x[size_t(m) * K + i] = (i + m) % 3 == 0 ? -1.0f : 1.0f;
            for (int n = 0; n < N; ++n)
                for (int i = 0; i < 32; ++i)
                    wf[size_t(n) * K + i] = (i + n) % 3 == 0 ? -1.0f : 1.0f;
            std::vector<uint8_t> act;
            ActRows a = quantize_activations(x, M, K, act);
            auto q8 = quantize_matrix<BlockQ8_0>(wf, N, K);
            for (int n = 0; n < N; ++n)
                for (int8_t &c : q8[size_t(n) * (K / 32)].q) c = c == -127 ? int8_t(-128) : c;
            auto q4 = quantize_matrix<BlockQ4_0>(wf, N, K);
            std::vector<PanelBlockS8> s8(panel_q8_blocks(N, K));
            std::vector<PanelBlockQ4> p4(panel_q4_blocks(N, K));
            repack_q8_0_panels_signed(q8.data(), N, K, s8.data());
            repack_q4_0_panels(q4.data(), N, K, p4.data());
            for (int type : {8, 2}) {
                const void *w = type == 8 ? static_cast<const void *>(q8.data()) : q4.data();
                std::vector<float> g(size_t(M) * N), v(size_t(M) * N, NAN);
                quant_detail::qgemm_tile_generic(g.data(), a, w, WeightType(type), bias.data(), M,
                                                 N, 0, N);
                for (int p = 0; p < (N + 15) / 16; ++p) {
                    if (type == 8)
                        kernel.s8(v.data(), a, s8.data(), bias.data(), M, N, p);
                    else
                        kernel.q4(v.data(), a, p4.data(), bias.data(), M, N, p);
                }
                const int nb = K / 32;
                // Weight (n, block b, element i) as its integer code, read from the ggml blocks.
                auto code = [&](int n, int b, int i) {
                    if (type == 8) return int32_t(q8[size_t(n) * nb + b].q[i]);
                    const uint8_t byte = q4[size_t(n) * nb + b].qs[i % 16];
                    return int32_t(i < 16 ? byte & 0x0f : byte >> 4) - 8;
                };
                for (int m = 0; m < M; ++m)
                    for (int n = 0; n < N; ++n) {
                        float acc = 0.0f;
                        for (int b = 0; b < nb; ++b) {
                            const float dw = type == 8 ? f16_to_f32(q8[size_t(n) * nb + b].d)
                                                       : f16_to_f32(q4[size_t(n) * nb + b].d);
                            int32_t sum = 0;
                            for (int i = 0; i < 32; ++i) sum += code(n, b, i) * a.q(m)[b * 32 + i];
                            acc = std::fma(float(sum), dw * a.d(m)[b], acc);
                        }
                        const float want = acc + bias[n], got = v[size_t(m) * N + n];
                        ASSERT_EQ(std::memcmp(&want, &got, 4), 0)
                            << kernel.name << (type == 8 ? " q8_0 " : " q4_0 ") << M << "x" << N
                            << "x" << K << " at " << m << "," << n << ": " << got << " != " << want;
                        ASSERT_NEAR(got, g[size_t(m) * N + n], 1e-5 * (1 + std::fabs(want)));
                    }
            }
        }
}

// ------------------------------------------------------------------------------------- q4_k

// ggml's q4_k layout from its description, on a block built by hand: the 6-bit scales and mins
// as ggml packs them (the top two bits of sub-blocks 4..7 in the top bits of bytes 0..7) and the
// value order (low nibbles of qs[32c ..] are values 64c .., their high nibbles 64c + 32 ..).
TEST(Quant, Q4KLayoutIsGgmls) {
    BlockQ4K b{};
    b.d = f32_to_f16(0.5f);
    b.dmin = f32_to_f16(0.25f);
    const int sc[8] = {1, 17, 33, 63, 5, 21, 40, 62}, mn[8] = {0, 2, 63, 31, 16, 47, 9, 60};
    for (int j = 0; j < 4; ++j) {
        b.scales[j] = uint8_t(sc[j] | ((sc[j + 4] >> 4) << 6));
        b.scales[j + 4] = uint8_t(mn[j] | ((mn[j + 4] >> 4) << 6));
        b.scales[j + 8] = uint8_t((sc[j + 4] & 15) | ((mn[j + 4] & 15) << 4));
    }
    for (int i = 0; i < 128; ++i) b.qs[i] = uint8_t((i * 7 + 3) & 0xff);
    for (int j = 0; j < 8; ++j) {
        int s = -1, m = -1;
        q4_k_scale_min(b, j, &s, &m);
        EXPECT_EQ(s, sc[j]) << j;
        EXPECT_EQ(m, mn[j]) << j;
    }
    std::vector<float> x(256);
    dequantize_row_q4_k(&b, x.data(), 256);
    for (int i = 0; i < 256; ++i) {
        const int c = i / 64, l = i % 64, j = i / 32;
        const uint8_t byte = b.qs[32 * c + l % 32];
        const int n = l < 32 ? byte & 15 : byte >> 4;
        EXPECT_EQ(x[i], 0.5f * float(sc[j]) * float(n) - 0.25f * float(mn[j])) << i;
    }
}

// The quantiser against q4_0's (both 4.5 bits per weight): less squared error on normal values,
// every value within its sub-block's range, and the corner cases finite and exact where they can
// be (all zero; a constant negative sub-block; one sub-block 1000 times the others).
TEST(Quant, Q4KRoundTripBeatsQ4_0) {
    const int n = 256 * 32;
    auto x = randn(size_t(n), 71);
    std::vector<BlockQ4K> qk(n / 256);
    std::vector<BlockQ4_0> q4(n / 32);
    quantize_row_q4_k(x.data(), qk.data(), n);
    quantize_row_q4_0(x.data(), q4.data(), n);
    std::vector<float> yk(static_cast<size_t>(n)), y4(static_cast<size_t>(n));
    dequantize_row_q4_k(qk.data(), yk.data(), n);
    dequantize_row_q4_0(q4.data(), y4.data(), n);
    double ek = 0, e4 = 0, xx = 0;
    for (int i = 0; i < n; ++i) {
        ek += std::pow(double(x[i]) - yk[i], 2), e4 += std::pow(double(x[i]) - y4[i], 2);
        xx += double(x[i]) * x[i];
    }
    std::printf("relative squared error: q4_k %.5f, q4_0 %.5f\n", ek / xx, e4 / xx);
    EXPECT_LT(ek, 0.9 * e4);
    for (int b = 0; b < n / 32; ++b) {  // within a step and a half of the sub-block's range
        float lo = 0, hi = -1e30f, step = 0;
        for (int i = 0; i < 32; ++i) lo = std::fmin(lo, x[b * 32 + i]);
        for (int i = 0; i < 32; ++i) hi = std::fmax(hi, x[b * 32 + i]);
        step = (hi - lo) / 15;
        for (int i = 0; i < 32; ++i)
            ASSERT_LE(std::fabs(yk[b * 32 + i] - x[b * 32 + i]), 1.5f * step + 1e-6f) << b;
    }
    std::vector<float> z(512, 0.0f), back(512, 1.0f);
    for (int i = 32; i < 64; ++i) z[i] = -0.75f;          // a constant negative sub-block
    for (int i = 256; i < 512; ++i) z[i] = x[i] * 1e-3f;  // small values beside a large one
    for (int i = 256; i < 288; ++i) z[i] = x[i];
    quantize_row_q4_k(z.data(), qk.data(), 512);
    dequantize_row_q4_k(qk.data(), back.data(), 512);
    for (int i = 0; i < 32; ++i) EXPECT_EQ(back[i], 0.0f) << i;
    for (int i = 32; i < 64; ++i) EXPECT_NEAR(back[i], -0.75f, 0.75f / 63 / 2 + 1e-6f) << i;
    for (int i = 256; i < 512; ++i) ASSERT_TRUE(std::isfinite(back[i])) << i;
}

// Every q4_k kernel against its documented arithmetic, at every row remainder, ragged panels and
// halves: each block's exact int32 sum S = sum n * q_x and the activations' negated sum s, then
// acc = fma(float(S), d_w * d_x, acc); acc = fma(float(s), m_w * d_x, acc), blocks in order, +
// bias. The VNNI (256 and 512-bit) and sdot kernels give exactly that; the tiles (portable and
// AVX2) round differently and are compared with a double product of the dequantised values.
TEST(Quant, Q4KKernelsAreTheFusedBlockSums) {
    std::vector<std::tuple<int, int, int>> shapes{
        {1, 16, 256}, {2, 37, 512}, {7, 45, 256}, {64, 33, 256}, {13, 3, 768}};
    for (int M = 1; M <= 13; ++M) shapes.emplace_back(M, 20, 256);
    int kernels_run = 0;
    for (auto [M, N, K] : shapes) {
        auto x = randn(size_t(M) * K, 431 + M), wf = randn(size_t(N) * K, 432),
             bias = randn(size_t(N), 433);
        for (size_t i = 0; i < wf.size(); ++i) wf[i] += 0.3f;  // off-centre: the mins matter
        std::vector<uint8_t> act, grouped(activation_scratch_bytes(M, K), 0xAB);
        ActRows a = quantize_activations(x, M, K, act);
        ActGroups ag;
        ag.base = grouped.data();
        ag.K = K;
        for (int m = 0; m < M; ++m)
            quantize_group_row(ag, m, x.data() + size_t(m) * K, quantize_activation_row);
        auto qk = quantize_q4_k(wf, N, K);
        std::vector<PanelBlockQ4K> panels(panel_q4_blocks(N, K));
        repack_q4_k_panels(qk.data(), N, K, panels.data());
        std::vector<BlockQ4KSub> rows(size_t(N) * K / 32);
        repack_q4_k_rows(qk.data(), N, K, rows.data());
        std::vector<float> wd(wf.size());
        for (int n = 0; n < N; ++n)
            dequantize_row_q4_k(qk.data() + size_t(n) * K / 256, wd.data() + size_t(n) * K, K);
        const int nb = K / 32;
        // Sub-block (n, b) as the kernels see it, read from the ggml super-blocks.
        auto sub = [&](int n, int b, float *d, float *m, int *code) {
            const BlockQ4K &s = qk[size_t(n) * K / 256 + b / 8];
            int sc, mn;
            q4_k_scale_min(s, b % 8, &sc, &mn);
            *d = f16_to_f32(s.d) * float(sc), *m = f16_to_f32(s.dmin) * float(mn);
            const int c = b % 8 / 2;
            for (int i = 0; i < 32; ++i)
                code[i] = b % 2 ? s.qs[32 * c + i] >> 4 : s.qs[32 * c + i] & 15;
        };
        std::vector<float> want(size_t(M) * N), ref(size_t(M) * N), mag(size_t(M) * N);
        for (int m = 0; m < M; ++m)
            for (int n = 0; n < N; ++n) {
                float acc = 0.0f;
                double r = bias[n], g = std::fabs(bias[n]);
                for (int b = 0; b < nb; ++b) {
                    float d, mw;
                    int code[32];
                    sub(n, b, &d, &mw, code);
                    int32_t S = 0;
                    for (int i = 0; i < 32; ++i) S += code[i] * a.q(m)[b * 32 + i];
                    acc = std::fma(float(S), d * a.d(m)[b], acc);
                    acc = std::fma(float(a.neg_sums(m)[b]), mw * a.d(m)[b], acc);
                    for (int i = 0; i < 32; ++i) {
                        const double t =
                            double(a.d(m)[b]) * a.q(m)[b * 32 + i] * wd[size_t(n) * K + b * 32 + i];
                        r += t, g += std::fabs(t);
                    }
                }
                want[size_t(m) * N + n] = acc + bias[n];
                ref[size_t(m) * N + n] = float(r);
                mag[size_t(m) * N + n] = float(g);
            }
        auto expect_exact = [&](const std::vector<float> &v, const char *name) {
            ++kernels_run;
            for (size_t i = 0; i < v.size(); ++i)
                ASSERT_EQ(std::memcmp(&v[i], &want[i], 4), 0)
                    << name << " " << M << "x" << N << "x" << K << " at " << i << ": " << v[i]
                    << " != " << want[i];
        };
        auto expect_near = [&](const std::vector<float> &v, const char *name) {
            ++kernels_run;
            for (size_t i = 0; i < v.size(); ++i)
                ASSERT_NEAR(v[i], ref[i], 1e-6 * (1 + mag[i]))
                    << name << " " << M << "x" << N << "x" << K << " at " << i;
        };
        std::vector<float> v(size_t(M) * N, NAN);
        quant_detail::qgemm_tile_generic(v.data(), a, rows.data(), WeightType::kQ4_K, bias.data(),
                                         M, N, 0, N);
        expect_near(v, "tile_generic");
        const int np = (N + 15) / 16;
        if (cpu_has_avx2_fma()) {
            std::fill(v.begin(), v.end(), NAN);
            for (int p = 0; p < np; ++p)
                quant_detail::qgemm_panel_avx2(v.data(), a, panels.data(), bias.data(), M, N, p);
            expect_exact(v, "avx2");
        }
        if (cpu_has_avx_vnni()) {
            std::fill(v.begin(), v.end(), NAN);
            for (int p = 0; p < np; ++p)
                quant_detail::qgemm_panel_avxvnni(v.data(), a, panels.data(), bias.data(), M, N, p);
            expect_exact(v, "avxvnni");
        }
        if (cpu_has_avx512_vnni()) {
            std::fill(v.begin(), v.end(), NAN);
            for (int p = 0; p < np; p += 2)
                quant_detail::qgemm_panel_avx512vnni(v.data(), ag, panels.data(), bias.data(), M, N,
                                                     p, std::min(2, np - p));
            expect_exact(v, "avx512vnni");
        }
        if (cpu_has_neon_dotprod()) {
            std::fill(v.begin(), v.end(), NAN);
            for (int p = 0; p < np; ++p)
                quant_detail::qgemm_panel_neon_dot(v.data(), a, panels.data(), bias.data(), M, N,
                                                   p);
            expect_exact(v, "neon_dot");
        }
        for (size_t i = 0; i < want.size(); ++i)  // the documented arithmetic is the product
            ASSERT_NEAR(want[i], ref[i], 1e-6 * (1 + mag[i])) << i;
    }
    std::printf("q4_k kernels checked: %d (shape x kernel)\n", kernels_run);
}

// ------------------------------------------------------------------------- fused products

namespace {
// Every form a Linear weight takes after loading, over the same values.
enum class Form { kF32Panels, kF32Plain, kF16, kBF16, kQ8_0, kQ8_0Tiles, kQ4_0, kQ4_K };
const Form kForms[] = {Form::kF32Panels, Form::kF32Plain,  Form::kF16,  Form::kBF16,
                       Form::kQ8_0,      Form::kQ8_0Tiles, Form::kQ4_0, Form::kQ4_K};
const char *form_name(Form f) {
    const char *names[] = {"f32 panels", "f32 plain",  "f16",  "bf16",
                           "q8_0",       "q8_0 tiles", "q4_0", "q4_k"};
    return names[int(f)];
}
// A matrix in `form` as the loader leaves it (the table's copy where it makes one; f16/bf16
// widened to f32 panels where the table says so). The storage keeps it alive: not copyable.
struct LoadedWeights {
    std::vector<float> f32, panels;
    std::vector<uint16_t> half;
    std::vector<BlockQ8_0> q8;
    std::vector<BlockQ4_0> q4;
    std::vector<BlockQ4K> qk;
    std::vector<uint8_t> copy;
    WeightMatrix m;
    LoadedWeights(Form form, const std::vector<float> &w, int N, int K) {
        const void *data = nullptr;
        WeightType type = WeightType::kF32;
        switch (form) {
            case Form::kF32Panels:
            case Form::kF32Plain:
                f32 = w;
                m = form == Form::kF32Panels ? packed(f32, N, K, panels)
                                             : WeightMatrix{f32.data(), WeightType::kF32, N, K};
                return;
            case Form::kF16:
            case Form::kBF16: {
                const bool bf16 = form == Form::kBF16;
                type = bf16 ? WeightType::kBF16 : WeightType::kF16;
                half.resize(w.size());
                f32.resize(w.size());
                for (size_t i = 0; i < w.size(); ++i) {
                    half[i] = bf16 ? f32_to_bf16(w[i]) : f32_to_f16(w[i]);
                    f32[i] = bf16 ? bf16_to_f32(half[i]) : f16_to_f32(half[i]);
                }
                if (weight_kernels(type)->widen) {
                    m = packed(f32, N, K, panels);
                    return;
                }
                data = half.data();
                break;
            }
            case Form::kQ8_0:
            case Form::kQ8_0Tiles:
                q8 = quantize_matrix<BlockQ8_0>(w, N, K);
                data = q8.data();
                type = WeightType::kQ8_0;
                break;
            case Form::kQ4_0:
                q4 = quantize_matrix<BlockQ4_0>(w, N, K);
                data = q4.data();
                type = WeightType::kQ4_0;
                break;
            case Form::kQ4_K:
                qk = quantize_q4_k(w, N, K);
                data = qk.data();
                type = WeightType::kQ4_K;
                break;
        }
        m = form == Form::kQ8_0Tiles ? WeightMatrix{data, type, N, K}
                                     : as_loaded(data, type, N, K, copy);
    }
    LoadedWeights(const LoadedWeights &) = delete;
};
}  // namespace

// q, k and v of a layer from one conversion of x in one region: matmul's bits for every weight
// form, with outputs of different widths (a partial panel, an odd panel, whole pairs), row counts
// across the kernels' row blocks, and 1-3 threads.
TEST(Gemm, SharedInputProductsGiveMatmulsBits) {
    const int K = 256, widths[3] = {37, 64, 16};
    for (Form form : kForms) {
        std::vector<std::unique_ptr<LoadedWeights>> w;
        std::vector<std::vector<float>> bias;
        for (int i = 0; i < 3; ++i) {
            w.push_back(std::make_unique<LoadedWeights>(
                form, randn(size_t(widths[i]) * K, 300 + uint64_t(i)), widths[i], K));
            bias.push_back(randn(size_t(widths[i]), 310 + uint64_t(i)));
        }
        for (int M : {1, 7, 20, 67}) {
            const auto x = randn(size_t(M) * K, 320 + uint64_t(M));
            std::vector<uint8_t> act(activation_scratch_bytes(M, K));
            for (int t = 1; t <= 3; ++t) {
                ThreadPool pool(t);
                Exec ex{pool, act.data(), act.size()};
                std::vector<float> ref[3], y[3];
                for (int i = 0; i < 3; ++i) {
                    ref[i].assign(size_t(M) * widths[i], 0.0f);
                    y[i].assign(ref[i].size(), -1.0f);
                    matmul(ref[i].data(), x.data(), w[size_t(i)]->m, bias[size_t(i)].data(), M, ex);
                }
                const MatmulOut outs[3] = {{y[0].data(), &w[0]->m, bias[0].data()},
                                           {y[1].data(), &w[1]->m, bias[1].data()},
                                           {y[2].data(), &w[2]->m, nullptr}};
                matmul_shared_x(outs, 3, x.data(), M, ex);
                for (int i = 0; i < 2; ++i)
                    ASSERT_EQ(std::memcmp(ref[i].data(), y[i].data(), ref[i].size() * 4), 0)
                        << form_name(form) << " M " << M << " output " << i << ", " << t
                        << " threads";
                matmul(ref[2].data(), x.data(), w[2]->m, nullptr, M, ex);  // the one without bias
                ASSERT_EQ(std::memcmp(ref[2].data(), y[2].data(), ref[2].size() * 4), 0)
                    << form_name(form) << " M " << M << " output 2, " << t << " threads";
            }
        }
    }
}

// The fused SwiGLU against its three steps done apart, bit for bit: every weight form, a partial
// last panel, one row to several row chunks (M = 200 at K = 4096 cuts the int8 panel products'
// rows in chunks; that shape for q8_0 and f32 panels only, to keep the test short), 1-3 threads.
TEST(Gemm, SwiGluIsTheTwoProductsAndSiluMulBitwise) {
    struct Shape {
        int M, N, K;
    };
    const Shape shapes[] = {{1, 70, 256}, {20, 70, 256}, {67, 37, 512}, {200, 40, 4096}};
    for (Form form : kForms)
        for (const Shape &s : shapes) {
            if (s.K > 512 && form != Form::kQ8_0 && form != Form::kF32Panels) continue;
            LoadedWeights wg(form, randn(size_t(s.N) * s.K, 340), s.N, s.K);
            LoadedWeights wu(form, randn(size_t(s.N) * s.K, 341), s.N, s.K);
            const auto x = randn(size_t(s.M) * s.K, 342);
            std::vector<uint8_t> act(activation_scratch_bytes(s.M, s.K));
            const size_t n = size_t(s.M) * s.N;
            for (int t = 1; t <= 3; ++t) {
                ThreadPool pool(t);
                Exec ex{pool, act.data(), act.size()};
                std::vector<float> ref_g(n), ref_u(n), g(n, -1.0f), u(n, -1.0f);
                matmul(ref_g.data(), x.data(), wg.m, nullptr, s.M, ex);
                matmul(ref_u.data(), x.data(), wu.m, nullptr, s.M, ex);
                silu_mul_inplace(ref_g.data(), ref_u.data(), n, pool);
                matmul_swiglu(g.data(), u.data(), x.data(), wg.m, wu.m, s.M, ex);
                ASSERT_EQ(std::memcmp(ref_g.data(), g.data(), n * 4), 0)
                    << form_name(form) << " M " << s.M << " K " << s.K << ", " << t << " threads";
                ASSERT_EQ(std::memcmp(ref_u.data(), u.data(), n * 4), 0) << form_name(form);
            }
        }
}

// Matrices that cannot share one conversion of x (q8_0 and f32 panels) take the steps apart, with
// the same results.
TEST(Gemm, FusedProductsOfMismatchedMatricesAreTheStepsApart) {
    const int M = 9, N = 40, K = 256;
    LoadedWeights a(Form::kQ8_0, randn(size_t(N) * K, 330), N, K);
    LoadedWeights b(Form::kF32Panels, randn(size_t(N) * K, 331), N, K);
    const auto x = randn(size_t(M) * K, 332);
    std::vector<uint8_t> act(activation_scratch_bytes(M, K));
    ThreadPool pool(2);
    Exec ex{pool, act.data(), act.size()};
    const size_t n = size_t(M) * N;
    std::vector<float> ra(n), rb(n), ya(n), yb(n);
    matmul(ra.data(), x.data(), a.m, nullptr, M, ex);
    matmul(rb.data(), x.data(), b.m, nullptr, M, ex);
    const MatmulOut outs[2] = {{ya.data(), &a.m, nullptr}, {yb.data(), &b.m, nullptr}};
    matmul_shared_x(outs, 2, x.data(), M, ex);
    EXPECT_EQ(std::memcmp(ra.data(), ya.data(), n * 4), 0);
    EXPECT_EQ(std::memcmp(rb.data(), yb.data(), n * 4), 0);
    silu_mul_inplace(ra.data(), rb.data(), n, pool);
    matmul_swiglu(ya.data(), yb.data(), x.data(), a.m, b.m, M, ex);
    EXPECT_EQ(std::memcmp(ra.data(), ya.data(), n * 4), 0);
}

// The counts a caller passes at their edges: no matrices (outs not read), more than the four that
// share a region (each its own matmul, the same bits), and no rows (nothing written).
TEST(Gemm, FusedProductsTakeEdgeCounts) {
    const int M = 6, N = 24, K = 64;
    std::vector<std::unique_ptr<LoadedWeights>> w;
    for (int i = 0; i < 5; ++i)
        w.push_back(
            std::make_unique<LoadedWeights>(Form::kQ8_0, randn(size_t(N) * K, 370 + i), N, K));
    const auto x = randn(size_t(M) * K, 380);
    std::vector<uint8_t> act(activation_scratch_bytes(M, K));
    ThreadPool pool(2);
    Exec ex{pool, act.data(), act.size()};
    matmul_shared_x(nullptr, 0, x.data(), M, ex);
    std::vector<std::vector<float>> ref(5, std::vector<float>(size_t(M) * N)), y = ref;
    std::vector<MatmulOut> outs;
    for (int i = 0; i < 5; ++i) {
        matmul(ref[size_t(i)].data(), x.data(), w[size_t(i)]->m, nullptr, M, ex);
        outs.push_back({y[size_t(i)].data(), &w[size_t(i)]->m, nullptr});
    }
    matmul_shared_x(outs.data(), 5, x.data(), M, ex);
    for (int i = 0; i < 5; ++i)
        EXPECT_EQ(std::memcmp(ref[size_t(i)].data(), y[size_t(i)].data(), ref[0].size() * 4), 0)
            << "output " << i;
    std::vector<float> untouched(size_t(M) * N, 3.0f), g = untouched, u = untouched;
    for (auto &o : outs) o.y = g.data();
    matmul_shared_x(outs.data(), 3, x.data(), 0, ex);
    matmul_swiglu(g.data(), u.data(), x.data(), w[0]->m, w[1]->m, 0, ex);
    EXPECT_EQ(g, untouched);
    EXPECT_EQ(u, untouched);
}

namespace {
// gate := silu(gate) * up by `kernel` against a double reference, on the range activations take
// and past it (exp overflowing or underflowing), within 6 float ulps of the result or 1e-30 (below
// g = -88, e^-g overflows in float and the portable form gives -0 for about -1e-37); NaN stays NaN.
// And every value's result is the same at any position and in any length of call, the property
// that lets matmul_swiglu's blocks give silu_mul_inplace's bits.
void check_silu_mul(SiluMulFn kernel, const char *name) {
    std::vector<float> g;
    for (int i = -3000; i <= 3000; ++i) g.push_back(float(i) * 1e-2f);  // -30 .. 30
    for (float v : {0.0f, -0.0f, 1e-30f, -1e-30f, 87.0f, -87.0f, 89.0f, -89.0f, 100.0f, -100.0f,
                    1e4f, -1e4f, 1e30f, -1e30f})
        g.push_back(v);
    const size_t n = g.size();
    const auto u = randn(n, 360);
    std::vector<float> y = g;
    y.push_back(std::numeric_limits<float>::quiet_NaN());
    std::vector<float> up = u;
    up.push_back(1.0f);
    kernel(y.data(), up.data(), n + 1);
    double worst = 0;
    for (size_t i = 0; i < n; ++i) {
        const double v = g[i], ref = v / (1.0 + std::exp(-v)) * u[i];
        const double err = std::fabs(double(y[i]) - ref), bound = 6 * 6e-8 * std::fabs(ref) + 1e-30;
        worst = std::max(worst, err / bound);
        ASSERT_LE(err, bound) << name << ": g = " << v << ", u = " << u[i] << ": " << y[i]
                              << " against " << ref;
    }
    EXPECT_TRUE(std::isnan(y[n])) << name;
    // The same values one at a time, at other alignments, and in calls of every length to 40.
    for (size_t i = 0; i < n; i += 97) {
        float one[3] = {0, g[i], 0}, u1[3] = {0, u[i], 0};
        kernel(one + 1, u1 + 1, 1);
        ASSERT_EQ(std::memcmp(&one[1], &y[i], 4), 0) << name << " at " << i;
    }
    for (size_t len = 1; len <= 40; ++len) {  // and nothing written past the end
        std::vector<float> part(g.begin() + 1001, g.begin() + 1001 + long(len) + 1);
        part[len] = 7.0f;
        kernel(part.data(), up.data() + 1001, len);
        ASSERT_EQ(std::memcmp(part.data(), y.data() + 1001, len * 4), 0) << name << " " << len;
        ASSERT_EQ(part[len], 7.0f) << name << ": wrote past " << len << " values";
    }
    std::printf("[%s] worst error %.2f of the bound\n", name, worst);
}
}  // namespace

TEST(Ops, SiluMulPortableKernelMatchesADoubleReference) {
    check_silu_mul(ops_detail::silu_mul_generic, "portable");
}

TEST(Ops, SiluMulAvx2KernelMatchesADoubleReference) {
    if (kernel_path() != KernelPath::kAvx2)
        GTEST_SKIP() << "this CPU (or BH07_KERNEL) has no AVX2 path";
    check_silu_mul(ops_detail::silu_mul_avx2, "avx2");
}

TEST(Ops, SiluMulAvx512KernelMatchesADoubleReference) {
    if (!use_avx512()) GTEST_SKIP() << "this CPU (or BH07_KERNEL) has no AVX-512 path";
    check_silu_mul(ops_detail::silu_mul_avx512, "avx512");
}
