// Session semantics beyond the C API test: the frame window, the instruction K/V reuse, template
// orders and the bidirectional action block.
#include "session/session.h"

#include <gtest/gtest.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "core/attention.h"
#include "core/cpu.h"
#include "core/thread_pool.h"
#include "model/image_preprocess.h"
#include "model/model.h"
#include "model/vision.h"
#include "pinned_thread.h"
#include "test_util.h"

using namespace bh07;
using namespace bh07::test;

namespace {

std::vector<uint8_t> image(int w, int h, int seed) {
    std::vector<uint8_t> px(size_t(w) * h * 3);
    for (size_t i = 0; i < px.size(); ++i) px[i] = uint8_t((i * 13 + size_t(seed) * 71) % 251);
    return px;
}

std::unique_ptr<Model> load(const std::string &path) {
    std::unique_ptr<Model> m;
    Status st = Model::load(path.c_str(), true, &m);
    EXPECT_TRUE(st.ok()) << st.message;
    return m;
}

void observe(Session &s, const Model &m, int seed) {
    for (uint32_t v = 0; v < m.hp().n_views; ++v) {
        auto px = image(50 + int(v), 40, seed + int(v));
        ASSERT_TRUE(s.push_image(v, 50 + v, 40, 0, px.data()).ok());
    }
    std::vector<float> state(m.hp().state_dim);
    for (size_t i = 0; i < state.size(); ++i) state[i] = float(std::sin(double(i) + seed));
    ASSERT_TRUE(s.push_state(state.data(), state.size()).ok());
}

std::vector<float> actions(Session &s, const Model &m, uint64_t seed) {
    std::vector<float> a(size_t(m.hp().chunk_len) * m.hp().action_dim);
    Status st = s.sample_actions(0, seed, nullptr, nullptr, 0, a.data(), a.size());
    EXPECT_TRUE(st.ok()) << st.message;
    return a;
}

double max_diff(const std::vector<float> &a, const std::vector<float> &b) {
    double d = 0;
    for (size_t i = 0; i < a.size(); ++i) d = std::fmax(d, std::fabs(double(a[i]) - b[i]));
    return d;
}

}  // namespace

TEST(Session, WindowRepeatsTheOldestFrameThenSlides) {
    auto m = load(model_path("tiny.gguf"));
    std::unique_ptr<Session> s;
    ASSERT_TRUE(Session::create(*m, 2, 0, &s).ok());
    const size_t n = size_t(m->hp().vit.tokens_per_frame()) * m->hp().llm.und_dim;
    EXPECT_EQ(s->window_frame(0, 0), nullptr);
    auto a = image(60, 60, 1), b = image(60, 60, 2), c = image(60, 60, 3);
    ASSERT_TRUE(s->push_image(0, 60, 60, 0, a.data()).ok());
    std::vector<float> fa(s->window_frame(0, 1), s->window_frame(0, 1) + n);
    EXPECT_EQ(std::memcmp(s->window_frame(0, 0), fa.data(), n * 4), 0);  // H=2: [a, a]
    ASSERT_TRUE(s->push_image(0, 60, 60, 0, b.data()).ok());
    std::vector<float> fb(s->window_frame(0, 1), s->window_frame(0, 1) + n);
    EXPECT_EQ(std::memcmp(s->window_frame(0, 0), fa.data(), n * 4), 0);  // [a, b]
    EXPECT_NE(std::memcmp(fa.data(), fb.data(), n * 4), 0);
    ASSERT_TRUE(s->push_image(0, 60, 60, 0, c.data()).ok());
    EXPECT_EQ(std::memcmp(s->window_frame(0, 0), fb.data(), n * 4), 0);  // [b, c]
    EXPECT_EQ(s->window_frame(1, 0), nullptr);
}

TEST(Session, TubeletWindowEncodesEachPushOnceAndSlidesByFrames) {
    // V-JEPA layout, H = 4 frames in tubelets of 2: each push encodes the tubelet of the view's
    // previous frame and this one, and the window is the last H frames (oldest repeated in
    // front) cut into tubelets. Each entry must be, bit for bit, the encoder run directly on the
    // frames it stands for.
    auto m = load(model_path("tiny_vjepa.gguf"));
    const HParams &hp = m->hp();
    ASSERT_EQ(hp.vit.tubelet, 2u);
    ASSERT_EQ(hp.window_tubelets(), 2u);
    std::unique_ptr<Session> s;
    ASSERT_TRUE(Session::create(*m, 2, 0, &s).ok());

    Arena counting;
    VisionScratch vs;
    ResizeScratch rs;
    vs.plan(counting, hp, 2, 0);
    rs.plan(counting, hp.vit);
    counting.plan_scratch();
    Arena arena;
    ASSERT_TRUE(arena.allocate(counting.used()));
    arena.use_plan(counting);
    vs.plan(arena, hp, 2, 0);
    rs.plan(arena, hp.vit);
    ThreadPool pool(2);
    Exec ex{pool, nullptr, 0};
    const size_t side = hp.vit.image_size, img = 3 * side * side;
    const size_t n = size_t(hp.vit.tokens_per_frame()) * hp.llm.und_dim;
    std::vector<std::vector<float>> pre;  // each pushed frame, preprocessed
    auto expected = [&](int first, int second) {
        std::vector<float> out(n);
        const float *frames[2] = {pre[size_t(first)].data(), pre[size_t(second)].data()};
        encode_tubelet(*m, vs, frames, out.data(), ex);
        return out;
    };
    // The window after each push, as (first, second) frame of each tubelet, oldest first.
    const int want[5][2][2] = {
        {{0, 0}, {0, 0}}, {{0, 0}, {0, 1}}, {{0, 0}, {1, 2}}, {{0, 1}, {2, 3}}, {{1, 2}, {3, 4}}};
    for (int k = 0; k < 5; ++k) {
        auto px = image(70 + k, 66, 10 + k);
        pre.emplace_back(img);
        preprocess_image(px.data(), 70 + k, 66, size_t(70 + k) * 3, hp.vit, rs, pre.back().data());
        ASSERT_TRUE(s->push_image(0, 70 + k, 66, 0, px.data()).ok());
        for (int j = 0; j < 2; ++j) {
            const std::vector<float> e = expected(want[k][j][0], want[k][j][1]);
            ASSERT_NE(s->window_frame(0, uint32_t(j)), nullptr);
            EXPECT_EQ(std::memcmp(s->window_frame(0, uint32_t(j)), e.data(), n * 4), 0)
                << "push " << k << ", tubelet " << j;
        }
    }
    EXPECT_EQ(s->window_frame(0, 2), nullptr);  // only H / 2 entries
    // The frame order inside a tubelet matters (a conv over time): (b, a) is not (a, b).
    EXPECT_NE(expected(3, 4), expected(4, 3));
}

TEST(Session, ArenaStaysWithinItsRecordedSize) {
    // The arena as planned on this commit's models (bytes; the tiny models' default session,
    // two threads). A change that grows one by more than 3 % fails here: re-record it only with
    // the reason. wide also keeps the lifetime planner's saving: at least 25 % below what the
    // same buffers take unshared.
    struct Recorded {
        const char *model;
        size_t bytes;
    };
    const Recorded recorded[] = {{"tiny.gguf", 145792},
                                 {"tiny_vjepa.gguf", 320064},
                                 {"tiny_q8_0.gguf", 188160},
                                 {"wide.gguf", 61366848}};
    for (const Recorded &r : recorded) {
        const std::string path = model_path(r.model);
        if (std::string(r.model) == "wide.gguf" && access(path.c_str(), R_OK) != 0) {
            if (std::getenv("BH07_REQUIRE_WIDE")) FAIL() << path << " is missing";
            std::printf("[  NOTE    ] %s missing (made by the slow fixture): skipped\n",
                        path.c_str());
            continue;
        }
        auto m = load(path);
        ASSERT_TRUE(m);
        std::unique_ptr<Session> s;
        ASSERT_TRUE(Session::create(*m, 2, 0, &s).ok());
        const Session::MemoryBreakdown &b = s->memory_breakdown();
        const size_t unshared = s->arena_bytes() - b.scratch + b.scratch_unshared;
        std::printf(
            "%-16s arena %zu (kv %zu, window %zu, scratch %zu of %zu unshared: %.1f %% "
            "below unshared)\n",
            r.model, s->arena_bytes(), b.kv_cache, b.window, b.scratch, b.scratch_unshared,
            100.0 * (1.0 - double(s->arena_bytes()) / double(unshared)));
        EXPECT_LE(double(s->arena_bytes()), 1.03 * double(r.bytes)) << r.model << " grew";
        EXPECT_LE(b.kv_cache + b.window + b.scratch, s->arena_bytes()) << r.model;
        if (std::string(r.model) == "wide.gguf") {
            EXPECT_LE(double(s->arena_bytes()), 0.75 * double(unshared)) << "the planner's saving";
        }
    }
}

TEST(Session, ReusedInstructionCacheMatchesRecomputation) {
    auto m = load(model_path("tiny.gguf"));
    std::unique_ptr<Session> a, b;
    ASSERT_TRUE(Session::create(*m, 2, 0, &a).ok());
    ASSERT_TRUE(Session::create(*m, 2, 0, &b).ok());
    const int32_t ids[] = {5, 9, 200, 3};
    ASSERT_TRUE(a->push_tokens(ids, 4).ok());
    observe(*a, *m, 1);
    ASSERT_TRUE(a->forward_latents().ok());  // computes and keeps the instruction K/V
    observe(*a, *m, 2);
    ASSERT_TRUE(a->push_tokens(ids, 4).ok());  // same instruction: still cached
    ASSERT_TRUE(a->forward_latents().ok());
    ASSERT_TRUE(b->push_tokens(ids, 4).ok());
    observe(*b, *m, 1);
    observe(*b, *m, 2);
    ASSERT_TRUE(b->forward_latents().ok());  // computes everything at once
    EXPECT_LT(max_diff(actions(*a, *m, 7), actions(*b, *m, 7)), 1e-5);

    const int32_t other[] = {1, 2};
    ASSERT_TRUE(a->push_tokens(other, 2).ok());  // a new instruction invalidates the forward
    std::vector<float> out(size_t(m->hp().chunk_len) * m->hp().action_dim);
    EXPECT_EQ(a->sample_actions(0, 1, nullptr, nullptr, 0, out.data(), out.size()).code,
              BH07_ERR_STATE);
    ASSERT_TRUE(a->forward_latents().ok());
    auto with_other = actions(*a, *m, 7);
    EXPECT_GT(max_diff(with_other, actions(*b, *m, 7)), 1e-4);  // the instruction matters
}

TEST(Session, CapacityOfTheInstruction) {
    auto m = load(model_path("tiny.gguf"));
    std::unique_ptr<Session> s;
    ASSERT_TRUE(Session::create(*m, 1, 3, &s).ok());
    EXPECT_EQ(s->max_text_tokens(), 3u);
    const int32_t ids[] = {1, 2, 3, 4};
    EXPECT_EQ(s->push_tokens(ids, 4).code, BH07_ERR_CAPACITY);
    EXPECT_TRUE(s->push_tokens(ids, 3).ok());
    EXPECT_TRUE(s->push_tokens(ids, 0).ok());  // clearing works too
    observe(*s, *m, 0);
    EXPECT_TRUE(s->forward_latents().ok());
}

#if defined(__linux__)
// n_threads = 0 is one thread per core the process may use (its affinity), not per core the
// machine has: a robot stack that pins the controller to two cores gets two threads.
TEST(Session, DefaultThreadsAreTheCoresItMayUse) {
    auto m = load(model_path("tiny.gguf"));
    cpu_set_t all;
    ASSERT_EQ(sched_getaffinity(0, sizeof(all), &all), 0);
    int pinned_threads = -1, plan_threads = -1;
    ASSERT_TRUE(test::run_pinned_to_one_cpu([&] {
        std::unique_ptr<Session> s;
        if (Session::create(*m, 0, 0, &s).ok()) pinned_threads = s->n_threads();
        SessionPlan plan;
        if (Session::estimate(*m, 0, 0, &plan).ok()) plan_threads = plan.n_threads;
    }));
    EXPECT_EQ(pinned_threads, 1);
    EXPECT_EQ(plan_threads, 1);
    std::unique_ptr<Session> s;
    ASSERT_TRUE(Session::create(*m, 0, 0, &s).ok());
    EXPECT_EQ(s->n_threads(), std::min(CPU_COUNT(&all), int(BH07_MAX_THREADS)));
}
#endif

TEST(Session, BeingH05TemplateOrderAndBidirectionalActions) {
    HParams hp = tiny_hparams();
    hp.n_latents = 0;
    hp.sequence = {Segment::kObs, Segment::kState, Segment::kText, Segment::kActions};
    std::string p = "/tmp/bh07_h05_template_" + std::to_string(getpid()) + ".gguf";
    ASSERT_TRUE(write_random_model(p, hp).ok());
    hp.action_bidirectional = true;
    std::string pb = "/tmp/bh07_h05_bidir_" + std::to_string(getpid()) + ".gguf";
    ASSERT_TRUE(write_random_model(pb, hp).ok());
    auto causal = load(p), bidir = load(pb);
    std::remove(p.c_str());
    std::remove(pb.c_str());
    std::vector<float> res[2];
    int i = 0;
    for (const Model *m : {causal.get(), bidir.get()}) {
        std::unique_ptr<Session> s;
        ASSERT_TRUE(Session::create(*m, 2, 0, &s).ok());
        const int32_t ids[] = {4, 8, 15};
        ASSERT_TRUE(s->push_tokens(ids, 3).ok());
        observe(*s, *m, 3);
        ASSERT_TRUE(s->forward_latents().ok());
        float lat[4];
        EXPECT_EQ(s->get_latents(lat, 4).code, BH07_ERR_INVALID_ARGUMENT);  // no latent queries
        res[i] = actions(*s, *m, 11);
        for (float x : res[i]) ASSERT_TRUE(std::isfinite(x));
        // Twice in a row: text after obs is recomputed every step, same answer.
        observe(*s, *m, 3);
        ASSERT_TRUE(s->forward_latents().ok());
        i++;
    }
    EXPECT_GT(max_diff(res[0], res[1]), 1e-4);  // the action block's mask matters
}

// q4_k end to end: the tiny model with MLPs of 256 (so its down projections are q4_k; rows of the
// stock tiny model are all shorter than a super-block), against the same weights in f32, at 1
// and 2 threads (the same bits); and a non-finite super-block scale or min refused at load.
TEST(Session, Q4KModelRunsNearItsF32Original) {
    HParams hp = tiny_hparams();
    hp.llm.und_mlp = hp.llm.act_mlp = 256;
    const std::string base = "/tmp/bh07_q4k_" + std::to_string(getpid());
    ASSERT_TRUE(write_random_model(base + "_f32.gguf", hp).ok());
    ASSERT_TRUE(write_random_model(base + "_q4k.gguf", hp, {}, {}, gguf::GGML_Q4_K).ok());
    auto run = [&](const std::string &path, int threads) {
        auto m = load(path);
        std::unique_ptr<Session> s;
        EXPECT_TRUE(Session::create(*m, threads, 0, &s).ok());
        const int32_t ids[] = {5, 9, 200, 3};
        EXPECT_TRUE(s->push_tokens(ids, 4).ok());
        observe(*s, *m, 1);
        EXPECT_TRUE(s->forward_latents().ok());
        return actions(*s, *m, 7);
    };
    const auto f = run(base + "_f32.gguf", 1), q = run(base + "_q4k.gguf", 1),
               q2 = run(base + "_q4k.gguf", 2);
    EXPECT_EQ(q, q2);
    double fq = 0, ff = 0, qq = 0;
    for (size_t i = 0; i < f.size(); ++i) fq += double(f[i]) * q[i], ff += double(f[i]) * f[i];
    for (float v : q) qq += double(v) * v;
    const double cosine = fq / std::sqrt(ff * qq);
    std::printf("q4_k vs f32 action cosine: %.6f\n", cosine);
    EXPECT_GT(cosine, 0.99);
    EXPECT_LT(cosine, 1.0);  // it did run quantised

    auto bytes = read_all(base + "_q4k.gguf");
    std::unique_ptr<gguf::File> file;
    ASSERT_TRUE(gguf::File::parse_borrowed(bytes.data(), bytes.size(), &file).ok());
    const gguf::TensorInfo *t = nullptr;
    for (const auto &ti : file->tensors())
        if (ti.type == gguf::GGML_Q4_K) t = &ti;
    ASSERT_NE(t, nullptr);
    const size_t at = size_t(t->data - bytes.data()) + 3 * sizeof(BlockQ4K);
    for (auto [offset, bits] : {std::pair<size_t, uint16_t>{0, 0x7c00},     // d = inf
                                std::pair<size_t, uint16_t>{2, 0x7e00}}) {  // dmin = NaN
        auto bad = bytes;
        std::memcpy(&bad[at + offset], &bits, 2);
        std::unique_ptr<Model> m;
        Status st = Model::load_borrowed(bad.data(), bad.size(), &m);
        EXPECT_EQ(st.code, BH07_ERR_FORMAT) << offset;
        EXPECT_NE(std::string(st.message).find("super-block 3 has a non-finite"), std::string::npos)
            << st.message;
    }
    std::remove((base + "_f32.gguf").c_str());
    std::remove((base + "_q4k.gguf").c_str());
}

// bh07_session_params.attention: AUTO runs bf16 operands for a block-quantised model where the CPU
// and the heads allow and f32 for an f32 model; F32 and BF16 override; other values are refused.
// In bf16 the K/V cache takes half the bytes, the actions stay within bf16's rounding of the f32
// attention's (cosine over 0.9999) without being its bits, and any thread count gives one answer.
TEST(Session, AttentionRunsInBf16WhereThePolicyAndTheCpuAllow) {
    auto f32 = load(model_path("tiny.gguf")), q8 = load(model_path("tiny_q8_0.gguf"));
    ASSERT_TRUE(f32 && q8);
    std::unique_ptr<Session> s;
    SessionPlan plan;
    EXPECT_EQ(Session::create(*q8, 1, 0, &s, nullptr, 0, 3).code, BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(Session::estimate(*q8, 1, 0, &plan, 3).code, BH07_ERR_INVALID_ARGUMENT);
    auto make = [&](const Model &m, uint32_t attention, int threads) {
        std::unique_ptr<Session> made;
        EXPECT_TRUE(Session::create(m, threads, 0, &made, nullptr, 0, attention).ok());
        SessionPlan p;
        EXPECT_TRUE(Session::estimate(m, threads, 0, &p, attention).ok());
        EXPECT_EQ(p.attention_bf16, made->attention_bf16());
        EXPECT_EQ(p.arena_bytes, made->arena_bytes());
        return made;
    };
    EXPECT_FALSE(make(*f32, BH07_ATTENTION_AUTO, 1)->attention_bf16());
    EXPECT_FALSE(make(*q8, BH07_ATTENTION_F32, 1)->attention_bf16());
    const LlmParams &p = q8->hp().llm;
    ASSERT_TRUE(Session::estimate(*q8, 1, 0, &plan, BH07_ATTENTION_F32).ok());
    if (!bf16_attention_available(int(p.n_heads), int(p.n_kv_heads), int(p.head_dim),
                                  int(plan.n_slots)))
        GTEST_SKIP() << "no AVX-512 BF16 on this CPU, or tiny's heads do not fit the lane kernels";
    EXPECT_TRUE(make(*q8, BH07_ATTENTION_AUTO, 1)->attention_bf16());
    EXPECT_TRUE(make(*f32, BH07_ATTENTION_BF16, 1)->attention_bf16());
    const size_t kv32 = make(*q8, BH07_ATTENTION_F32, 1)->memory_breakdown().kv_cache;
    const size_t kv16 = make(*q8, BH07_ATTENTION_AUTO, 1)->memory_breakdown().kv_cache;
    const size_t pad = size_t(p.n_layers) * p.n_kv_heads * p.head_dim * 2 + 2 * Arena::kAlign;
    EXPECT_LE(kv16, kv32 / 2 + pad);
    EXPECT_GE(kv16, kv32 / 2);
    auto run = [&](const Model &m, uint32_t attention, int threads) {
        auto ses = make(m, attention, threads);
        const int32_t ids[] = {5, 9, 200, 3};
        EXPECT_TRUE(ses->push_tokens(ids, 4).ok());
        observe(*ses, m, 1);
        EXPECT_TRUE(ses->forward_latents().ok());
        return actions(*ses, m, 7);
    };
    for (const Model *m : {q8.get(), f32.get()}) {
        const auto exact = run(*m, BH07_ATTENTION_F32, 2), bf = run(*m, BH07_ATTENTION_BF16, 2);
        EXPECT_EQ(bf, run(*m, BH07_ATTENTION_BF16, 1));
        EXPECT_EQ(bf, run(*m, BH07_ATTENTION_BF16, 3));
        EXPECT_NE(bf, exact);  // it did run in bf16
        double fb = 0, ff = 0, bb = 0;
        for (size_t i = 0; i < bf.size(); ++i)
            fb += double(exact[i]) * bf[i], ff += double(exact[i]) * exact[i],
                bb += double(bf[i]) * bf[i];
        const double cosine = fb / std::sqrt(ff * bb);
        std::printf("%s: bf16 against f32 attention, action cosine %.7f, max |diff| %.3g\n",
                    m == q8.get() ? "tiny_q8_0" : "tiny", cosine, max_diff(bf, exact));
        EXPECT_GT(cosine, 0.9999);
    }
}

// BH07_ATTENTION's values: only the exact names f32 and bf16 choose; unset, empty, other case,
// prefixes, trailing bytes and any other text are auto, which a session then resolves by the
// model and the CPU (the policy is read once per process, so the rule is tested on its values).
TEST(Session, AttentionPolicyTakesOnlyItsExactNames) {
    EXPECT_EQ(parse_attention_policy("f32"), unsigned(BH07_ATTENTION_F32));
    EXPECT_EQ(parse_attention_policy("bf16"), unsigned(BH07_ATTENTION_BF16));
    const std::string long_value(100000, 'b');
    for (const char *v : {static_cast<const char *>(nullptr), "", "auto", "BF16", "F32", "bf1",
                          "bf16 ", "f32\n", "2", "-1", long_value.c_str()})
        EXPECT_EQ(parse_attention_policy(v), unsigned(BH07_ATTENTION_AUTO)) << (v ? v : "(unset)");
    const unsigned now = attention_policy();  // whatever this process was started with
    EXPECT_LE(now, unsigned(BH07_ATTENTION_BF16));
    EXPECT_EQ(now, parse_attention_policy(std::getenv("BH07_ATTENTION")));
}
