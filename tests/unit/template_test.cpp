// Sequence templates (fixed token runs, obs order, the instruction template) and the model's
// tokenizer as the file holds them: what they compute, and every malformed form refused at load.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>

#include "model/model.h"
#include "session/session.h"
#include "test_util.h"
#include "text/tokenizer.h"
#include "text/utf8.h"

using namespace bh07;
using namespace bh07::test;

namespace {

// GPT-2's byte-level alphabet, written out again here (not taken from the library under test).
std::string byte_char(int b) {
    int cp = b, extra = 0;
    bool printable = (b >= '!' && b <= '~') || (b >= 0xA1 && b <= 0xAC) || b >= 0xAE;
    if (!printable) {
        for (int c = 0; c < b; ++c)
            extra += !((c >= '!' && c <= '~') || (c >= 0xA1 && c <= 0xAC) || c >= 0xAE);
        cp = 256 + extra;
    }
    uint8_t u[4];
    int n = utf8_encode(cp, u);
    return std::string(reinterpret_cast<char *>(u), size_t(n));
}

// 256 bytes, "ab" and "abc" by two merges, and three added tokens: ids 256..261.
TokenizerData small_tokenizer() {
    TokenizerData d;
    for (int b = 0; b < 256; ++b) {
        d.tokens.push_back(byte_char(b));
        d.types.push_back(kTokenNormal);
    }
    d.tokens.push_back("ab");
    d.types.push_back(kTokenNormal);
    d.tokens.push_back("abc");
    d.types.push_back(kTokenNormal);
    d.merges = {"a b", "ab c"};
    for (const char *t : {"<|im_start|>", "<a>", "<ab>"}) {
        d.tokens.push_back(t);
        d.types.push_back(kTokenControl);
    }
    return d;
}

HParams tok_hparams() {
    HParams hp = tiny_hparams();
    hp.llm.vocab_size = 300;
    return hp;
}

Status load_written(const HParams &hp, const TokenizerData *tok, std::unique_ptr<Model> *m,
                    const std::function<void(gguf::Writer &)> &extra = {}) {
    // One file per process: ctest runs these tests in parallel processes.
    const std::string path =
        testing::TempDir() + "bh07_template_test_" + std::to_string(getpid()) + ".gguf";
    BH07_TRY(write_random_model(path, hp, {}, [&](gguf::Writer &w) {
        if (tok) tok->write(w);
        if (extra) extra(w);
    }));
    Status st = Model::load(path.c_str(), false, m);
    std::remove(path.c_str());
    return st;
}

void observe(Session &s, const Model &m) {
    std::vector<uint8_t> px(40 * 30 * 3);
    for (size_t i = 0; i < px.size(); ++i) px[i] = uint8_t(i * 7);
    for (uint32_t v = 0; v < m.hp().n_views; ++v)
        ASSERT_TRUE(s.push_image(v, 40, 30, 0, px.data()).ok());
    std::vector<float> state(m.hp().state_dim, 0.25f);
    ASSERT_TRUE(s.push_state(state.data(), state.size()).ok());
}

struct Outputs {
    std::vector<float> latents, actions;
};

Outputs run(const Model &m, const std::vector<int32_t> &text) {
    std::unique_ptr<Session> s;
    EXPECT_TRUE(Session::create(m, 2, 0, &s).ok());
    EXPECT_TRUE(s->push_tokens(text.data(), text.size()).ok());
    observe(*s, m);
    EXPECT_TRUE(s->forward_latents().ok());
    Outputs o;
    o.latents.resize(size_t(m.hp().n_latents) * m.hp().llm.und_dim);
    o.actions.resize(size_t(m.hp().chunk_len) * m.hp().action_dim);
    EXPECT_TRUE(s->get_latents(o.latents.data(), o.latents.size()).ok());
    EXPECT_TRUE(
        s->sample_actions(3, 5, nullptr, nullptr, 0, o.actions.data(), o.actions.size()).ok());
    return o;
}

float max_diff(const std::vector<float> &a, const std::vector<float> &b) {
    float d = 0;
    for (size_t i = 0; i < a.size(); ++i) d = std::max(d, std::fabs(a[i] - b[i]));
    return d;
}

}  // namespace

// A fixed run before the instruction computes what the same ids pushed as instruction compute:
// same slots' content, same positions. The two layouts differ only in how slots are planned.
TEST(Template, AFixedRunIsTheSameAsThoseTokensPushed) {
    HParams paper = tiny_hparams();
    HParams fixed = paper;
    fixed.sequence.insert(fixed.sequence.begin(), Segment::kFixed);
    fixed.fixed = {{11, 12, 13}};
    std::unique_ptr<Model> a, b;
    ASSERT_TRUE(load_written(paper, nullptr, &a).ok());
    ASSERT_TRUE(load_written(fixed, nullptr, &b).ok());
    Outputs want = run(*a, {11, 12, 13, 4, 5});
    Outputs got = run(*b, {4, 5});
    EXPECT_LT(max_diff(want.latents, got.latents), 1e-5f);
    EXPECT_LT(max_diff(want.actions, got.actions), 1e-5f);
    Outputs other = run(*b, {11, 12, 13, 4, 5});  // the run really is in the sequence
    EXPECT_GT(max_diff(want.actions, other.actions), 1e-3f);
}

// Two fixed runs and the instruction after the per-step segments (the official shape).
TEST(Template, FixedRunsAroundTheStepSegments) {
    HParams paper = tiny_hparams();
    paper.sequence = {Segment::kText, Segment::kObs, Segment::kState, Segment::kLatents,
                      Segment::kActions};
    HParams official = paper;
    official.sequence = {Segment::kFixed, Segment::kObs,   Segment::kFixed,   Segment::kState,
                         Segment::kText,  Segment::kFixed, Segment::kLatents, Segment::kActions};
    official.fixed = {{1, 2}, {3}, {4, 5, 6}};
    official.obs_order = ObsOrder::kViewMajor;
    std::unique_ptr<Model> m;
    ASSERT_TRUE(load_written(official, nullptr, &m).ok());
    EXPECT_EQ(m->hp().fixed.size(), 3u);
    EXPECT_EQ(m->hp().fixed[2][1], 5);
    EXPECT_EQ(m->hp().obs_order, ObsOrder::kViewMajor);
    Outputs a = run(*m, {7, 8}), b = run(*m, {7, 8}), c = run(*m, {7, 9});
    EXPECT_EQ(max_diff(a.actions, b.actions), 0.0f);
    EXPECT_GT(max_diff(a.actions, c.actions), 0.0f);  // the instruction after the state counts
}

TEST(Template, MalformedTemplatesAreFormatErrors) {
    struct Case {
        const char *what;
        std::function<void(HParams &)> edit;
        std::function<void(gguf::Writer &)> extra;
    };
    const Case cases[] = {
        {"fixed entry without its run",
         [](HParams &h) { h.sequence.insert(h.sequence.begin(), Segment::kFixed); },
         {}},
        {"fixed run id outside the vocabulary",
         [](HParams &h) {
             h.sequence.insert(h.sequence.begin(), Segment::kFixed);
             h.fixed = {{1, int32_t(h.llm.vocab_size)}};
         },
         {}},
        {"negative fixed id",
         [](HParams &h) {
             h.sequence.insert(h.sequence.begin(), Segment::kFixed);
             h.fixed = {{-1}};
         },
         {}},
        {"33 segments",
         [](HParams &h) {
             for (int i = 0; i < 28; ++i) {
                 h.sequence.insert(h.sequence.begin(), Segment::kFixed);
                 h.fixed.push_back({1});
             }
         },
         {}},
        {"instruction template without the placeholder",
         [](HParams &h) { h.instruction_template = "no task here"; },
         {}},
        {"instruction template with it twice",
         [](HParams &h) { h.instruction_template = "{task_description} {task_description}"; },
         {}},
        {"instruction template not UTF-8",
         [](HParams &h) { h.instruction_template = "\xff {task_description}"; },
         {}},
    };
    for (const Case &c : cases) {
        HParams hp = tiny_hparams();
        c.edit(hp);
        std::unique_ptr<Model> m;
        Status st = load_written(hp, nullptr, &m, c.extra);
        EXPECT_EQ(st.code, BH07_ERR_FORMAT) << c.what << ": " << st.message;
    }
    // More fixed tokens than this build plans for: UNSUPPORTED.
    HParams hp = tiny_hparams();
    hp.llm.vocab_size = 300;
    hp.sequence.insert(hp.sequence.begin(), Segment::kFixed);
    hp.fixed = {std::vector<int32_t>(kMaxFixedTokens + 1, 3)};
    std::unique_ptr<Model> m;
    EXPECT_EQ(load_written(hp, nullptr, &m).code, BH07_ERR_UNSUPPORTED);
}

TEST(Template, ObsOrderAndFixedKeysAreChecked) {
    for (const char *order : {"time_major", ""}) {
        std::unique_ptr<Model> m;
        // A second sequence.obs_order would be a duplicate key: replace it via a fresh writer.
        HParams hp = tiny_hparams();
        const std::string path =
            testing::TempDir() + "bh07_obs_order_" + std::to_string(getpid()) + ".gguf";
        ASSERT_TRUE(write_random_model(path, hp, {}, {}).ok());
        auto bytes = read_all(path);
        const std::string key = "beingh07.sequence.obs_order";
        auto at = std::search(bytes.begin(), bytes.end(), key.begin(), key.end());
        ASSERT_NE(at, bytes.end());
        // value: u32 type (8 = string), u64 length, bytes; "frame_major" is 11 bytes
        size_t v = size_t(at - bytes.begin()) + key.size() + 4 + 8;
        std::string repl = std::string(order) + std::string(11 - std::strlen(order), 'x');
        std::memcpy(&bytes[v], repl.data(), 11);
        std::remove(path.c_str());
        Status st = Model::load_borrowed(bytes.data(), bytes.size(), &m);
        EXPECT_EQ(st.code, BH07_ERR_FORMAT) << order << ": " << st.message;
    }
}

// ---------------------------------------------------------------------------- tokenizer

TEST(Tokenizer, EncodesByRankAndMatchesAddedTokensLeftmostLongest) {
    std::unique_ptr<Tokenizer> t;
    ASSERT_TRUE(Tokenizer::build(small_tokenizer(), 300, &t).ok());
    auto ids = [&](const std::string &s) {
        std::vector<int32_t> out(s.size() + 1);
        size_t n = 0;
        Status st = t->encode_allocating(s.data(), s.size(), out.data(), out.size(), &n);
        EXPECT_TRUE(st.ok()) << st.message;
        out.resize(n);
        return out;
    };
    EXPECT_EQ(ids("abc"), (std::vector<int32_t>{257}));
    EXPECT_EQ(ids("abd"), (std::vector<int32_t>{256, 'd'}));
    EXPECT_EQ(ids("<ab>"), (std::vector<int32_t>{260}));       // longest added token
    EXPECT_EQ(ids("<a>b"), (std::vector<int32_t>{259, 'b'}));  // then the text after it
    EXPECT_EQ(ids("x<|im_start|>"), (std::vector<int32_t>{'x', 258}));
    EXPECT_EQ(ids(""), (std::vector<int32_t>{}));
    EXPECT_EQ(t->added_token("<ab>"), 260);
    EXPECT_EQ(t->added_token("<nope>"), -1);
}

TEST(Tokenizer, InvalidUtf8AndCapacityAreStatuses) {
    std::unique_ptr<Tokenizer> t;
    ASSERT_TRUE(Tokenizer::build(small_tokenizer(), 300, &t).ok());
    int32_t ids[64];
    size_t n = 0;
    for (const char *bad : {"\xc0\x80", "\xe0\x80\x80", "\xed\xa0\x80", "\xf4\x90\x80\x80", "\x80",
                            "ab\xe4\xb8", "\xf8\x88\x80\x80\x80", "\xff"}) {
        Status st = t->encode_allocating(bad, std::strlen(bad), ids, 64, &n);
        EXPECT_EQ(st.code, BH07_ERR_INVALID_ARGUMENT) << st.message;
    }
    Status st = t->encode_allocating("a b c d e", 9, ids, 2, &n);
    EXPECT_EQ(st.code, BH07_ERR_CAPACITY);
    EXPECT_EQ(n, 9u);  // the whole count ("a" and " b" .. " e" of two bytes), for one who measures
    Arena counting;
    TokenizerScratch small;
    small.plan(counting, 4);
    Arena arena;
    ASSERT_TRUE(arena.allocate(counting.used()));
    small.plan(arena, 4);
    EXPECT_EQ(t->encode("abcde", 5, small, ids, 64, &n).code, BH07_ERR_CAPACITY);
}

TEST(Tokenizer, MalformedTokenizersAreRefusedAtLoad) {
    struct Case {
        const char *what;
        std::function<void(TokenizerData &)> edit;
        bh07_status want;
    };
    const Case cases[] = {
        {"types and tokens disagree", [](TokenizerData &d) { d.types.pop_back(); },
         BH07_ERR_FORMAT},
        {"merge of an unknown token", [](TokenizerData &d) { d.merges.push_back("a zz"); },
         BH07_ERR_FORMAT},
        {"merge whose result is not a token", [](TokenizerData &d) { d.merges.push_back("b c"); },
         BH07_ERR_FORMAT},
        {"merge without a space", [](TokenizerData &d) { d.merges.push_back("abc"); },
         BH07_ERR_FORMAT},
        {"a byte without its token", [](TokenizerData &d) { d.tokens[7] = "zy"; }, BH07_ERR_FORMAT},
        {"ordinary token outside the byte alphabet",
         [](TokenizerData &d) { d.tokens[256] = "a b"; }, BH07_ERR_FORMAT},
        {"token type 2", [](TokenizerData &d) { d.types[257] = 2; }, BH07_ERR_FORMAT},
        {"more tokens than embedding rows",
         [](TokenizerData &d) {
             for (int i = 0; i < 60; ++i) {
                 d.tokens.push_back("<x" + std::to_string(i) + ">");
                 d.types.push_back(kTokenUserDefined);
             }
         },
         BH07_ERR_FORMAT},
        {"added token not UTF-8", [](TokenizerData &d) { d.tokens[258] = "\xff"; },
         BH07_ERR_FORMAT},
        {"another pre-tokeniser", [](TokenizerData &d) { d.pre = "llama3"; }, BH07_ERR_UNSUPPORTED},
        {"another model", [](TokenizerData &d) { d.model = "llama"; }, BH07_ERR_UNSUPPORTED},
    };
    for (const Case &c : cases) {
        TokenizerData d = small_tokenizer();
        c.edit(d);
        std::unique_ptr<Tokenizer> t;
        Status st = Tokenizer::build(d, 300, &t);
        EXPECT_EQ(st.code, c.want) << c.what << ": " << st.message;
        // In a model file: a malformed tokenizer fails the load; one this build does not run
        // leaves a model without a tokenizer whose push_text says why.
        std::unique_ptr<Model> m;
        st = load_written(tok_hparams(), &d, &m);
        if (c.want == BH07_ERR_FORMAT) {
            EXPECT_EQ(st.code, BH07_ERR_FORMAT) << c.what << ": " << st.message;
            continue;
        }
        ASSERT_TRUE(st.ok()) << c.what << ": " << st.message;
        EXPECT_EQ(m->tokenizer(), nullptr);
        std::unique_ptr<Session> s;
        ASSERT_TRUE(Session::create(*m, 1, 0, &s).ok());
        st = s->push_text("pick up the cup");
        EXPECT_EQ(st.code, BH07_ERR_UNSUPPORTED);
        EXPECT_NE(std::string(st.message).find("tokenizer.ggml"), std::string::npos) << st.message;
    }
}

TEST(Tokenizer, PushTextFillsTheInstructionTemplate) {
    HParams hp = tok_hparams();
    hp.instruction_template = "<a>{task_description}<ab>";
    TokenizerData d = small_tokenizer();
    std::unique_ptr<Model> m;
    ASSERT_TRUE(load_written(hp, &d, &m).ok());
    ASSERT_NE(m->tokenizer(), nullptr);
    Outputs want = run(*m, {259, 257, 'd', 260});  // <a> abc d <ab>
    std::unique_ptr<Session> s;
    ASSERT_TRUE(Session::create(*m, 2, 0, &s).ok());
    ASSERT_TRUE(s->push_text("abcd").ok());
    observe(*s, *m);
    ASSERT_TRUE(s->forward_latents().ok());
    std::vector<float> actions(want.actions.size());
    ASSERT_TRUE(s->sample_actions(3, 5, nullptr, nullptr, 0, actions.data(), actions.size()).ok());
    EXPECT_EQ(max_diff(want.actions, actions), 0.0f);
}

// ---------------------------------------------------------------------------------- MPG

TEST(Mpg, RefinementIsDeterministicAndChangesTheActions) {
    HParams hp = tiny_hparams();
    hp.mpg.present = true;
    hp.mpg.lambda = 0.5f;
    std::unique_ptr<Model> m;
    ASSERT_TRUE(load_written(hp, nullptr, &m).ok());
    HParams off = hp;
    off.mpg.lambda = 0.0f;  // same tensors, refinement not run (as the official code skips it)
    std::unique_ptr<Model> m_off;
    ASSERT_TRUE(load_written(off, nullptr, &m_off).ok());
    auto sample = [&](const Model &model, int threads, uint64_t seed) {
        std::unique_ptr<Session> s;
        EXPECT_TRUE(Session::create(model, threads, 0, &s).ok());
        int32_t ids[3] = {4, 5, 6};
        EXPECT_TRUE(s->push_tokens(ids, 3).ok());
        observe(*s, model);
        EXPECT_TRUE(s->forward_latents().ok());
        std::vector<float> a(size_t(model.hp().chunk_len) * model.hp().action_dim);
        Status st = s->sample_actions(3, seed, nullptr, nullptr, 0, a.data(), a.size());
        EXPECT_TRUE(st.ok()) << st.message;
        return a;
    };
    std::vector<float> a1 = sample(*m, 1, 9), a3 = sample(*m, 3, 9), b = sample(*m, 1, 10);
    EXPECT_EQ(max_diff(a1, a3), 0.0f);  // any thread count, bit for bit
    EXPECT_GT(max_diff(a1, b), 0.0f);   // the seed reaches the refinement's noise
    EXPECT_GT(max_diff(a1, sample(*m_off, 1, 9)), 1e-3f);
}

TEST(Mpg, ParametersAreBounded) {
    struct Case {
        const char *what;
        std::function<void(MpgParams &)> edit;
        bh07_status want;
    };
    const Case cases[] = {
        {"no projections", [](MpgParams &g) { g.projections = 0; }, BH07_ERR_UNSUPPORTED},
        {"2^31 projections", [](MpgParams &g) { g.projections = 1u << 31; }, BH07_ERR_UNSUPPORTED},
        {"1000 passes", [](MpgParams &g) { g.refinement_iters = 1000; }, BH07_ERR_UNSUPPORTED},
        {"NaN lambda", [](MpgParams &g) { g.lambda = std::nanf(""); }, BH07_ERR_FORMAT},
        {"zero temperature", [](MpgParams &g) { g.temperature = 0; }, BH07_ERR_FORMAT},
        {"infinite epsilon", [](MpgParams &g) { g.ln_eps = INFINITY; }, BH07_ERR_FORMAT},
    };
    for (const Case &c : cases) {
        HParams hp = tiny_hparams();
        hp.mpg.present = true;
        c.edit(hp.mpg);
        std::unique_ptr<Model> m;
        Status st = load_written(hp, nullptr, &m);
        EXPECT_EQ(st.code, c.want) << c.what << ": " << st.message;
    }
}

// ------------------------------------------------------------------------ time buckets, cameras

TEST(TimeBucket, ExactOnThePlainPathAndBf16OnTheRtcPath) {
    HParams hp = tiny_hparams();
    for (uint32_t n = 1; n <= 64; ++n)
        for (uint32_t i = 0; i <= n; ++i)
            EXPECT_EQ(hp.time_bucket(i, n, true), int32_t(1000 * i / n));
    hp.prefix_bucket = PrefixBucket::kBf16;
    EXPECT_EQ(hp.time_bucket(1, 3, false), 333);  // no prefix: the official plain path
    EXPECT_EQ(hp.time_bucket(1, 3, true), 334);   // bf16(1/3) = 0.333984375, * 1000 -> 334
    EXPECT_EQ(hp.time_bucket(2, 3, true), 668);   // bf16(2/3) * 1000 = 667.97 -> bf16 668
    EXPECT_EQ(hp.time_bucket(3, 3, true), 1000);  // t = 1 is exact
    hp.time_buckets = 500;
    hp.prefix_bucket = PrefixBucket::kExact;
    EXPECT_EQ(hp.time_bucket(1, 3, true), 166);
}

TEST(Cameras, NamesAreStoredPerViewAndChecked) {
    HParams hp = tiny_hparams();  // 2 views
    hp.camera_names = {"agentview", "wrist"};
    std::unique_ptr<Model> m;
    ASSERT_TRUE(load_written(hp, nullptr, &m).ok());
    EXPECT_EQ(m->hp().camera_names[1], "wrist");
    for (auto names : {std::vector<std::string>{"only_one"}, std::vector<std::string>{"a", ""},
                       std::vector<std::string>{"a", std::string(65, 'x')},
                       std::vector<std::string>{"a", "\xff"}}) {
        hp.camera_names = names;
        EXPECT_EQ(load_written(hp, nullptr, &m).code, BH07_ERR_FORMAT);
    }
}
