// The block-sparse mask (CXSparse) and attention over it, against dense references.
#include "core/attention.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <tuple>
#include <vector>

#include "base/half.h"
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
void masked_matches_dense_reference(int Hq, int Hkv, int D, const std::vector<int32_t> &slots);

// The masked tests' sequence: S slots, a variable segment over slots 0..9, actions from
// action_begin to the end (bidirectional), blocks of 16.
Status mask_of(int S, int action_begin, BlockMask *m) {
    MaskLayout l;
    l.n_slots = S;
    l.variable_begin = 0;
    l.variable_end = 10;
    l.action_begin = action_begin;
    l.action_end = S;
    l.action_bidirectional = true;
    return m->build(l, 16);
}
}  // namespace

// D 8 takes the portable row kernels, 32 the widest the CPU has (on AVX-512 with heads in pairs:
// groups of 2, and of 3 where the third head goes alone). At D 128, 132 (portable on x86) and 256
// the 70 slots are 3, 3 and 5 spans of 16 KiB of key rows, so each row's scores and sums are
// made in pieces.
// The rows each thread attends with the tasks dealt in turn (kv head-major, task t to thread
// t % threads, the order the pool hands them out when every task takes the same time): near
// equal, so no thread waits on another. Chunks of 16 and 4 for a 20-row denoising step over 8 kv
// heads gave one of two threads 80 % of the rows when the pool dealt tasks that way.
TEST(Attention, ChunksShareTheRowsEvenlyAmongThreads) {
    struct Case {
        int n_q, n_kv, threads;
    };
    const Case cases[] = {{20, 8, 2},   {20, 8, 4}, {20, 8, 16}, {50, 8, 2},  {37, 2, 3},
                          {1250, 8, 2}, {64, 4, 2}, {21, 1, 2},  {100, 8, 3}, {300, 2, 2}};
    for (const Case &c : cases) {
        const AttentionChunks split = attention_chunks(c.n_q, c.n_kv, c.threads);
        ASSERT_GE(split.chunks, 1);
        ASSERT_GE(split.per, 1);
        EXPECT_LE(split.per, 16);
        EXPECT_GE(split.chunks * split.per, c.n_q);        // every row in a chunk
        EXPECT_LT((split.chunks - 1) * split.per, c.n_q);  // and no chunk empty
        std::vector<int> rows(size_t(c.threads), 0);
        for (int t = 0; t < split.chunks * c.n_kv; ++t) {
            const int r0 = t % split.chunks * split.per;
            rows[size_t(t % c.threads)] += std::min(split.per, c.n_q - r0);
        }
        const int most = *std::max_element(rows.begin(), rows.end());
        const int least = *std::min_element(rows.begin(), rows.end());
        EXPECT_LE(most, least + least / 4 + 2)
            << c.n_q << " rows, " << c.n_kv << " kv heads, " << c.threads << " threads";
    }
    EXPECT_EQ(attention_chunks(0, 8, 2).chunks, 0);  // no rows: nothing to split
    EXPECT_EQ(attention_chunks(20, 8, 2).per, 10);
}

// 37 query rows (many lane chunks: the rows come from cache) and 8 (few: the rows are fetched
// ahead), on every path (D 8 and 132 go a row at a time on any CPU; 16-lane groups of 2 and 3).
TEST(Attention, MaskedMatchesDenseReference) {
    std::vector<int32_t> slots = {0, 5, 10, 31, 59, 60, 65, 69};
    const std::vector<int32_t> few = slots;
    for (int s = 11; slots.size() < 37; s += 2) slots.push_back(s);
    for (auto [Hq, Hkv, D] : std::vector<std::tuple<int, int, int>>{
             {4, 2, 8}, {4, 2, 32}, {6, 2, 32}, {4, 2, 128}, {2, 1, 132}, {3, 1, 256}}) {
        masked_matches_dense_reference(Hq, Hkv, D, slots);
        masked_matches_dense_reference(Hq, Hkv, D, few);
    }
}

namespace {
void masked_matches_dense_reference(int Hq, int Hkv, int D, const std::vector<int32_t> &slots) {
    const int S = 70;
    BlockMask m;
    ASSERT_TRUE(mask_of(S, 60, &m).ok());  // slots 6..9 absent
    std::vector<uint8_t> present(S, 1);
    for (int i = 6; i < 10; ++i) present[i] = 0;
    auto kc = randn(size_t(S) * Hkv * D, 12), vc = randn(size_t(S) * Hkv * D, 13);
    auto q = randn(slots.size() * Hq * D, 14);
    std::vector<float> out(q.size()), again(q.size());
    size_t per = masked_attention_scratch_floats(S, Hq, Hkv, D);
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
    {  // each row alone: its bits whatever rows share its task
        ThreadPool pool(2);
        std::vector<float> scratch(per * 2), alone(size_t(Hq) * D);
        const size_t row = size_t(Hq) * D;
        for (size_t r = 0; r < slots.size(); ++r) {
            masked_attention(alone.data(), q.data() + r * row, 1, &slots[r], kc.data(), vc.data(),
                             Hq, Hkv, D, m, present.data(), scratch.data(), per, pool);
            ASSERT_EQ(std::memcmp(alone.data(), out.data() + r * row, row * 4), 0)
                << "row " << r << " of " << slots.size() << ", D " << D;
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

// masked_attention_bf16 against a double softmax over the bf16-rounded queries, keys and values,
// within the rounding of the probabilities to bf16 (relative 2^-9 each): 71 slots (an odd count:
// the last value pair's second slot is the pad), slots 5..9 absent with NaN in their value rows
// and the pad's (a pair half absent, a pair wholly absent), 37 rows and 8, heads in groups of 2
// and 3, D 32 and 128; the same bits for any thread count and for each row alone.
TEST(Attention, MaskedBf16MatchesDenseReference) {
    if (!bf16_attention_available(4, 2, 32, 71))
        GTEST_SKIP() << "no AVX-512 BF16 on this CPU (or this build's kernel path lacks it)";
    const int S = 71, P = 36;
    BlockMask m;
    ASSERT_TRUE(mask_of(S, 61, &m).ok());
    std::vector<uint8_t> present(S, 1);
    for (int i = 5; i < 10; ++i) present[size_t(i)] = 0;
    std::vector<int32_t> few = {0, 4, 10, 31, 59, 61, 65, 70}, many = few;
    for (int s = 11; many.size() < 37; s += 2) many.push_back(s);
    auto bf = [](float x) { return double(bf16_to_f32(f32_to_bf16(x))); };
    for (auto [Hq, Hkv, D] :
         std::vector<std::tuple<int, int, int>>{{4, 2, 32}, {6, 2, 32}, {4, 2, 128}}) {
        auto kc = randn(size_t(S) * Hkv * D, 32), vc = randn(size_t(S) * Hkv * D, 33);
        std::vector<uint16_t> k16(kc.size()), v16(size_t(Hkv) * P * 2 * D, 0x7fc0);  // NaN
        for (int g = 0; g < Hkv; ++g)
            for (int s = 0; s < S; ++s)
                for (int d = 0; d < D; ++d) {
                    const float kx = kc[(size_t(g) * S + s) * D + d];
                    const float vx = vc[(size_t(g) * S + s) * D + d];
                    k16[(size_t(g) * S + s) * D + d] = f32_to_bf16(kx);
                    if (present[size_t(s)])
                        v16[(size_t(g) * P + s / 2) * 2 * D + 2 * d + s % 2] = f32_to_bf16(vx);
                }
        for (const auto &slots : {many, few}) {
            const int n = int(slots.size());
            const size_t row = size_t(Hq) * D;
            auto q = randn(size_t(n) * row, 34);
            std::vector<float> out(q.size()), again(q.size());
            const size_t per = masked_attention_scratch_floats(S, Hq, Hkv, D);
            for (int threads : {2, 1, 3}) {
                ThreadPool pool(threads);
                std::vector<float> scratch(per * size_t(threads));
                std::fill(again.begin(), again.end(), NAN);
                masked_attention_bf16(threads == 2 ? out.data() : again.data(), q.data(), n,
                                      slots.data(), k16.data(), v16.data(), Hq, Hkv, D, m,
                                      present.data(), scratch.data(), per, pool);
                if (threads != 2) {
                    ASSERT_EQ(std::memcmp(out.data(), again.data(), out.size() * 4), 0) << threads;
                }
            }
            {
                ThreadPool pool(2);
                std::vector<float> scratch(per * 2), alone(row);
                for (int r = 0; r < n; ++r) {
                    masked_attention_bf16(alone.data(), q.data() + size_t(r) * row, 1,
                                          &slots[size_t(r)], k16.data(), v16.data(), Hq, Hkv, D, m,
                                          present.data(), scratch.data(), per, pool);
                    ASSERT_EQ(std::memcmp(alone.data(), out.data() + size_t(r) * row, row * 4), 0)
                        << "row " << r << " of " << n << ", D " << D;
                }
            }
            for (int r = 0; r < n; ++r)
                for (int h = 0; h < Hq; ++h) {
                    const int g = h / (Hq / Hkv), qs = slots[size_t(r)];
                    std::vector<double> p(S, 0.0);
                    double mx = -1e300, sum = 0;
                    auto sees = [&](int k) {
                        return present[size_t(k)] && (k <= qs || (qs >= 61 && k >= 61));
                    };
                    for (int k = 0; k < S; ++k) {
                        if (!sees(k)) continue;
                        double d = 0;
                        for (int i = 0; i < D; ++i)
                            d += bf(q[size_t(r) * row + size_t(h) * D + i]) *
                                 bf(kc[(size_t(g) * S + k) * D + i]);
                        p[size_t(k)] = d / std::sqrt(double(D));
                        mx = std::max(mx, p[size_t(k)]);
                    }
                    for (int k = 0; k < S; ++k) {
                        p[size_t(k)] = sees(k) ? std::exp(p[size_t(k)] - mx) : 0.0;
                        sum += p[size_t(k)];
                    }
                    for (int i = 0; i < D; ++i) {
                        double o = 0, mag = 0;
                        for (int k = 0; k < S; ++k) {
                            const double x =
                                p[size_t(k)] / sum * bf(vc[(size_t(g) * S + k) * D + i]);
                            o += x;
                            mag += std::fabs(x);
                        }
                        EXPECT_NEAR(out[size_t(r) * row + size_t(h) * D + i], o, mag / 256 + 1e-5)
                            << "row " << r << " head " << h << " of " << Hq << "/" << Hkv << ", D "
                            << D;
                    }
                }
        }
    }
}

// The ViT's attention: every row over every key of a fused qkv [n, 3, H, D], rows two at a time
// through the pair kernels (the last alone at odd n), against a double softmax; the same bits for
// any thread count. D 8 takes the portable kernels, 64 the widest the CPU has.
TEST(Attention, DenseMatchesADoubleReference) {
    for (int D : {8, 64})
        for (int n : {1, 2, 7, 40}) {
            const int H = 3;
            const size_t d = size_t(H) * D, row = 3 * d;
            auto qkv = randn(size_t(n) * row, 20 + n);
            std::vector<float> out(size_t(n) * d), again(out.size());
            const size_t per = attention_scratch_floats(n);
            for (int threads : {2, 1, 3}) {
                ThreadPool pool(threads);
                std::vector<float> scratch(per * size_t(threads), NAN);
                std::fill(again.begin(), again.end(), NAN);  // every output written each time
                dense_attention(threads == 2 ? out.data() : again.data(), qkv.data(), n, H, D,
                                scratch.data(), per, pool);
                if (threads != 2) {
                    ASSERT_EQ(std::memcmp(out.data(), again.data(), out.size() * 4), 0)
                        << threads << " threads, D " << D << ", n " << n;
                }
            }
            for (int r = 0; r < n; ++r)
                for (int h = 0; h < H; ++h) {
                    std::vector<double> p(static_cast<size_t>(n));
                    double mx = -1e300, sum = 0;
                    for (int k = 0; k < n; ++k) {
                        double s = 0;
                        for (int i = 0; i < D; ++i)
                            s += double(qkv[size_t(r) * row + size_t(h) * D + i]) *
                                 qkv[size_t(k) * row + d + size_t(h) * D + i];
                        p[size_t(k)] = s / std::sqrt(double(D));
                        mx = std::max(mx, p[size_t(k)]);
                    }
                    for (auto &v : p) sum += v = std::exp(v - mx);
                    for (int i = 0; i < D; ++i) {
                        double o = 0;
                        for (int k = 0; k < n; ++k)
                            o += p[size_t(k)] / sum *
                                 qkv[size_t(k) * row + 2 * d + size_t(h) * D + i];
                        ASSERT_NEAR(out[size_t(r) * d + size_t(h) * D + i], o, 1e-5)
                            << "row " << r << " head " << h << ", D " << D << ", n " << n;
                    }
                }
        }
}
