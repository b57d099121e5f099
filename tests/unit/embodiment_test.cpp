// Embodiments: the normalisation modes against Being-H0.5's formulas (hand values, edge cases),
// the table in a model file (and every way a file can get it wrong), and the session's native
// calls against the unified ones.
#include "model/embodiment.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "bh07.h"
#include "test_util.h"

using bh07::Embodiment;
using bh07::NativeMap;
using bh07::NormMode;

namespace {

NativeMap one(NormMode m, float lo, float hi, uint32_t slot = 0) {
    NativeMap n;
    n.slot = {slot};
    n.mode = {uint8_t(m)};
    n.lo = {lo};
    n.hi = {hi};
    return n;
}

// Two dims of state (min_max into slot 3, binary into 18), three of action (q99, mean_std,
// identity into 0, 1, 7).
Embodiment arm() {
    Embodiment e;
    e.name = "arm";
    e.state.slot = {3, 18};
    e.state.mode = {uint8_t(NormMode::kMinMax), uint8_t(NormMode::kBinary)};
    e.state.lo = {-2.0f, 0.0f};
    e.state.hi = {6.0f, 0.0f};
    e.action.slot = {0, 1, 7};
    e.action.mode = {uint8_t(NormMode::kQ99), uint8_t(NormMode::kMeanStd),
                     uint8_t(NormMode::kIdentity)};
    e.action.lo = {-0.5f, 10.0f, 0.0f};
    e.action.hi = {1.5f, 4.0f, 0.0f};
    return e;
}

std::string write_model(const char *name, const std::vector<Embodiment> &list,
                        const std::function<void(bh07::gguf::Writer &)> &raw = {}) {
    const std::string path = ::testing::TempDir() + name;
    bh07::Status st = bh07::test::write_random_model(path, bh07::test::tiny_hparams(), {},
                                                     [&](bh07::gguf::Writer &w) {
                                                         if (raw)
                                                             raw(w);
                                                         else
                                                             bh07::write_embodiments(w, list);
                                                     });
    EXPECT_TRUE(st.ok()) << st.message;
    return path;
}

bh07_status load(const std::string &path, bh07_model **m) {
    return bh07_model_load(path.c_str(), nullptr, m);
}

}  // namespace

TEST(Embodiment, ModesFollowTheOfficialFormulas) {
    // min_max: 2 (x - min) / (max - min) - 1, no clamp; 0 where min == max.
    EXPECT_EQ(one(NormMode::kMinMax, -2, 6).forward(0, 2.0f), 0.0f);
    EXPECT_EQ(one(NormMode::kMinMax, -2, 6).forward(0, 14.0f), 3.0f);
    EXPECT_EQ(one(NormMode::kMinMax, 5, 5).forward(0, 123.0f), 0.0f);
    EXPECT_EQ(one(NormMode::kMinMax, -2, 6).inverse(0, 3.0f), 14.0f);
    // q99: the same, clamped; where q01 == q99 the value itself, clamped.
    EXPECT_EQ(one(NormMode::kQ99, -0.5f, 1.5f).forward(0, 0.0f), -0.5f);
    EXPECT_EQ(one(NormMode::kQ99, -0.5f, 1.5f).forward(0, 9.0f), 1.0f);
    EXPECT_EQ(one(NormMode::kQ99, -0.5f, 1.5f).forward(0, -9.0f), -1.0f);
    EXPECT_EQ(one(NormMode::kQ99, 2, 2).forward(0, 0.25f), 0.25f);
    EXPECT_EQ(one(NormMode::kQ99, 2, 2).forward(0, 7.0f), 1.0f);
    EXPECT_EQ(one(NormMode::kQ99, -0.5f, 1.5f).inverse(0, -0.5f), 0.0f);
    // mean_std: (x - mean) / std; the value itself where std == 0.
    EXPECT_EQ(one(NormMode::kMeanStd, 10, 4).forward(0, 18.0f), 2.0f);
    EXPECT_EQ(one(NormMode::kMeanStd, 10, 0).forward(0, 18.0f), 18.0f);
    EXPECT_EQ(one(NormMode::kMeanStd, 10, 4).inverse(0, 2.0f), 18.0f);
    // binary: x > 0.5 both ways.
    EXPECT_EQ(one(NormMode::kBinary, 0, 0).forward(0, 0.5f), 0.0f);
    EXPECT_EQ(one(NormMode::kBinary, 0, 0).forward(0, 0.51f), 1.0f);
    EXPECT_EQ(one(NormMode::kBinary, 0, 0).inverse(0, 0.7f), 1.0f);
    EXPECT_EQ(one(NormMode::kIdentity, 0, 0).forward(0, -7.25f), -7.25f);
}

TEST(Embodiment, ValidateRefusesWhatCannotMap) {
    EXPECT_FALSE(one(NormMode::kMinMax, 3, 2).validate(200, "state").ok());  // lo > hi
    EXPECT_FALSE(one(NormMode::kQ99, 3, 2).validate(200, "state").ok());
    EXPECT_FALSE(one(NormMode::kMeanStd, 0, -1).validate(200, "state").ok());  // std < 0
    EXPECT_FALSE(one(NormMode::kMinMax, NAN, 2).validate(200, "state").ok());
    EXPECT_FALSE(one(NormMode::kMinMax, 0, INFINITY).validate(200, "state").ok());
    EXPECT_FALSE(one(NormMode::kMinMax, 0, 1, 200).validate(200, "state").ok());  // slot
    NativeMap twice = one(NormMode::kIdentity, 0, 0, 4);
    twice.slot.push_back(4);
    twice.mode.push_back(0);
    twice.lo.push_back(0);
    twice.hi.push_back(0);
    EXPECT_FALSE(twice.validate(200, "state").ok());
    NativeMap bad_mode = one(NormMode::kIdentity, 0, 0);
    bad_mode.mode[0] = 5;
    EXPECT_FALSE(bad_mode.validate(200, "state").ok());
    EXPECT_FALSE(NativeMap().validate(200, "state").ok());  // no dimension
    EXPECT_TRUE(one(NormMode::kMeanStd, 0, 0).validate(200, "state").ok());
}

TEST(Embodiment, ModelTableAndMappingsThroughTheApi) {
    const std::string path = write_model("emb_ok.gguf", {arm()});
    bh07_model *m = nullptr;
    ASSERT_EQ(load(path, &m), BH07_OK) << bh07_last_error();
    ASSERT_EQ(bh07_model_n_embodiments(m), 1u);
    bh07_embodiment_info e;
    e.struct_size = sizeof(e);
    ASSERT_EQ(bh07_model_get_embodiment(m, 0, &e), BH07_OK);
    EXPECT_STREQ(e.name, "arm");
    EXPECT_EQ(e.state_dim, 2u);
    EXPECT_EQ(e.action_dim, 3u);
    EXPECT_EQ(e.state_slots[1], 18u);
    EXPECT_EQ(e.action_modes[1], BH07_NORM_MEAN_STD);
    EXPECT_EQ(bh07_model_get_embodiment(m, 1, &e), BH07_ERR_INVALID_ARGUMENT);
    uint32_t idx = 99;
    EXPECT_EQ(bh07_model_find_embodiment(m, "arm", &idx), BH07_OK);
    EXPECT_EQ(idx, 0u);
    EXPECT_EQ(bh07_model_find_embodiment(m, "leg", &idx), BH07_ERR_NOT_FOUND);

    float native[2] = {2.0f, 0.9f}, unified[200];
    ASSERT_EQ(bh07_embodiment_state_to_unified(m, 0, native, 2, unified, 200), BH07_OK);
    for (int i = 0; i < 200; ++i)
        EXPECT_EQ(unified[i], i == 3 ? 0.0f : (i == 18 ? 1.0f : 0.0f)) << i;
    EXPECT_EQ(bh07_embodiment_state_to_unified(m, 0, native, 3, unified, 200),
              BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(bh07_embodiment_state_to_unified(m, 0, native, 2, unified, 199),
              BH07_ERR_INVALID_ARGUMENT);
    native[0] = NAN;
    EXPECT_EQ(bh07_embodiment_state_to_unified(m, 0, native, 2, unified, 200),
              BH07_ERR_INVALID_ARGUMENT);
    // Two rows of actions there and back (q99 clamps, so stay inside its range).
    const float acts[6] = {0.0f, 18.0f, -3.0f, 1.0f, 6.0f, 2.5f};
    float u[400], back[6];
    ASSERT_EQ(bh07_embodiment_actions_to_unified(m, 0, acts, 6, u, 400), BH07_OK);
    EXPECT_EQ(u[0], -0.5f);
    EXPECT_EQ(u[1], 2.0f);
    EXPECT_EQ(u[7], -3.0f);
    EXPECT_EQ(u[200 + 1], -1.0f);
    ASSERT_EQ(bh07_embodiment_actions_to_native(m, 0, u, 400, back, 6), BH07_OK);
    for (int i = 0; i < 6; ++i) EXPECT_FLOAT_EQ(back[i], acts[i]) << i;
    EXPECT_EQ(bh07_embodiment_actions_to_native(m, 0, u, 400, back, 5), BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(bh07_embodiment_actions_to_native(m, 0, u, 0, back, 0), BH07_ERR_INVALID_ARGUMENT);
    // An overflow is NUMERIC and leaves the output untouched.
    u[1] = 1e38f;
    back[0] = 42.0f;
    EXPECT_EQ(bh07_embodiment_actions_to_native(m, 0, u, 400, back, 6), BH07_ERR_NUMERIC);
    EXPECT_EQ(back[0], 42.0f);
    bh07_model_free(m);
}

TEST(Embodiment, HostileTablesAreRefusedAtLoad) {
    auto refused = [](const char *name, const std::vector<Embodiment> &list, bh07_status want) {
        bh07_model *m = nullptr;
        EXPECT_EQ(load(write_model(name, list), &m), want) << name << ": " << bh07_last_error();
        bh07_model_free(m);
    };
    Embodiment e = arm();
    e.state.slot[0] = 200;
    refused("emb_slot.gguf", {e}, BH07_ERR_FORMAT);
    e = arm();
    e.action.slot[2] = 0;  // slot 0 twice
    refused("emb_twice.gguf", {e}, BH07_ERR_FORMAT);
    e = arm();
    e.action.lo[0] = 3.0f;  // q01 over q99
    refused("emb_q99.gguf", {e}, BH07_ERR_FORMAT);
    e = arm();
    e.state.hi[0] = std::numeric_limits<float>::quiet_NaN();
    refused("emb_nan.gguf", {e}, BH07_ERR_FORMAT);
    e = arm();
    e.name = "two words";
    refused("emb_name.gguf", {e}, BH07_ERR_FORMAT);
    refused("emb_dup.gguf", {arm(), arm()}, BH07_ERR_FORMAT);
    std::vector<Embodiment> many(65, arm());
    for (size_t i = 0; i < many.size(); ++i) many[i].name = "e" + std::to_string(i);
    refused("emb_many.gguf", many, BH07_ERR_UNSUPPORTED);
    e = arm();
    e.state.lo.pop_back();  // arrays of different lengths
    bh07_model *m = nullptr;
    EXPECT_EQ(load(write_model("emb_len.gguf", {},
                               [&](bh07::gguf::Writer &w) { bh07::write_embodiments(w, {e}); }),
                   &m),
              BH07_ERR_FORMAT);
    // A mode id out of range, a negative slot, and a count with no entries behind it.
    EXPECT_EQ(load(write_model("emb_mode.gguf", {},
                               [&](bh07::gguf::Writer &w) {
                                   Embodiment x = arm();
                                   x.state.mode[0] = 9;
                                   bh07::write_embodiments(w, {x});
                               }),
                   &m),
              BH07_ERR_FORMAT);
    EXPECT_EQ(
        load(write_model("emb_count.gguf", {},
                         [&](bh07::gguf::Writer &w) { w.add_u32("beingh07.embodiment.count", 3); }),
             &m),
        BH07_ERR_FORMAT);
    bh07_model_free(m);
}

TEST(Embodiment, NativeSessionCallsMatchTheUnifiedOnes) {
    const std::string path = write_model("emb_session.gguf", {arm()});
    bh07_model *m = nullptr;
    ASSERT_EQ(load(path, &m), BH07_OK) << bh07_last_error();
    bh07_model_info info;
    info.struct_size = sizeof(info);
    ASSERT_EQ(bh07_model_get_info(m, &info), BH07_OK);
    bh07_session *s = nullptr;
    bh07_session_params sp;
    bh07_session_params_init(&sp);
    sp.n_threads = 1;
    ASSERT_EQ(bh07_session_create(m, &sp, &s), BH07_OK);
    const float native_state[2] = {4.0f, 1.0f};
    EXPECT_EQ(bh07_context_push_native_state(s, native_state, 2), BH07_ERR_STATE);  // none set
    EXPECT_EQ(bh07_session_set_embodiment(s, "leg"), BH07_ERR_NOT_FOUND);
    EXPECT_NE(std::strstr(bh07_session_last_error(s), "\"arm\""), nullptr);
    ASSERT_EQ(bh07_session_set_embodiment(s, "arm"), BH07_OK);
    EXPECT_EQ(bh07_context_push_native_state(s, native_state, 3), BH07_ERR_INVALID_ARGUMENT);
    const float nan_state[2] = {NAN, 0.0f};
    EXPECT_EQ(bh07_context_push_native_state(s, nan_state, 2), BH07_ERR_INVALID_ARGUMENT);
    const float far_state[2] = {1e30f, 0.0f};  // normalises beyond BH07_MAX_INPUT_MAGNITUDE
    EXPECT_EQ(bh07_context_push_native_state(s, far_state, 2), BH07_ERR_INVALID_ARGUMENT);

    std::vector<uint8_t> px(20 * 30 * 3, 90);
    for (uint32_t v = 0; v < info.n_views; ++v) {
        bh07_image img = {sizeof(bh07_image), v, 30, 20, 0, px.data()};
        ASSERT_EQ(bh07_context_push_image(s, &img), BH07_OK);
    }
    ASSERT_EQ(bh07_context_push_native_state(s, native_state, 2), BH07_OK);
    ASSERT_EQ(bh07_forward_latents(s), BH07_OK);
    const size_t T = info.chunk_len, A = info.action_dim;
    std::vector<float> uni(T * A), nat(T * 3), want(T * 3);
    bh07_sample_params p;
    bh07_sample_params_init(&p);
    p.seed = 9;
    ASSERT_EQ(bh07_sample_actions(s, &p, uni.data(), uni.size()), BH07_OK);
    ASSERT_EQ(bh07_sample_native_actions(s, &p, nat.data(), nat.size()), BH07_OK);
    ASSERT_EQ(
        bh07_embodiment_actions_to_native(m, 0, uni.data(), uni.size(), want.data(), want.size()),
        BH07_OK);
    EXPECT_EQ(std::memcmp(nat.data(), want.data(), want.size() * sizeof(float)), 0);
    EXPECT_EQ(bh07_sample_native_actions(s, &p, nat.data(), nat.size() - 1),
              BH07_ERR_INVALID_ARGUMENT);
    // The same state pushed in unified form gives the same chunk.
    float unified_state[200];
    ASSERT_EQ(bh07_embodiment_state_to_unified(m, 0, native_state, 2, unified_state, 200), BH07_OK);
    ASSERT_EQ(bh07_context_push_state(s, unified_state, info.state_dim), BH07_OK);
    ASSERT_EQ(bh07_forward_latents(s), BH07_OK);
    std::vector<float> uni2(T * A);
    ASSERT_EQ(bh07_sample_actions(s, &p, uni2.data(), uni2.size()), BH07_OK);
    EXPECT_EQ(std::memcmp(uni.data(), uni2.data(), uni.size() * sizeof(float)), 0);
    // A native prefix comes back as given (mean_std and identity invert exactly here; q99 too
    // inside its range).
    const float prefix[6] = {0.25f, 14.0f, -2.0f, 0.5f, 6.0f, 1.0f};
    p.prefix = prefix;
    p.prefix_len = 2;
    ASSERT_EQ(bh07_sample_native_actions(s, &p, nat.data(), nat.size()), BH07_OK);
    for (int i = 0; i < 6; ++i) EXPECT_FLOAT_EQ(nat[size_t(i)], prefix[i]) << i;
    const float bad_prefix[6] = {0, INFINITY, 0, 0, 0, 0};
    p.prefix = bad_prefix;
    EXPECT_EQ(bh07_sample_native_actions(s, &p, nat.data(), nat.size()), BH07_ERR_INVALID_ARGUMENT);
    // Back to no embodiment: the native calls refuse, the unified ones work.
    ASSERT_EQ(bh07_session_set_embodiment(s, nullptr), BH07_OK);
    p.prefix = nullptr;
    p.prefix_len = 0;
    EXPECT_EQ(bh07_sample_native_actions(s, &p, nat.data(), nat.size()), BH07_ERR_STATE);
    EXPECT_EQ(bh07_sample_actions(s, &p, uni.data(), uni.size()), BH07_OK);
    bh07_session_free(s);
    bh07_model_free(m);
}
