// Inputs an attacker would choose: small edits of a valid model file that ask for absurd sizes,
// out-of-range floats or misaligned data; paths that would block; strides past 2^31; weights that
// turn every output into NaN. Each case was a crash, a hang, a giant allocation or a silent
// garbage result before the hardening issue; each must now be a status and a message.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>

#include "model/model.h"
#include "session/session.h"
#include "test_util.h"

using namespace bh07;
using namespace bh07::test;

namespace {

std::vector<uint8_t> tiny_bytes() {
    auto b = read_all(model_path("tiny.gguf"));
    EXPECT_GT(b.size(), 1000u);
    return b;
}

Status load_bytes(const std::vector<uint8_t> &b, std::unique_ptr<Model> *m) {
    return Model::load_borrowed(b.data(), b.size(), m);
}

// Byte offset of the value of metadata key `key` (just after its u32 type), or 0.
size_t value_offset(const std::vector<uint8_t> &b, const std::string &key) {
    std::string needle(8, '\0');
    const uint64_t n = key.size();
    std::memcpy(&needle[0], &n, 8);
    needle += key;
    auto it = std::search(b.begin(), b.end(), needle.begin(), needle.end());
    if (it == b.end()) return 0;
    return size_t(it - b.begin()) + needle.size() + 4;
}

// Rewrites a scalar metadata value in place: the "few bytes edit" of a valid file.
template <class T>
void patch(std::vector<uint8_t> &b, const std::string &key, T value, size_t index = 0) {
    size_t at = value_offset(b, key);
    ASSERT_NE(at, 0u) << key;
    std::string full = key;
    // Arrays: u32 element type + u64 count before the elements.
    uint32_t type;
    std::memcpy(&type, &b[at - 4], 4);
    if (type == uint32_t(gguf::ValueType::ARRAY)) at += 12 + index * sizeof(T);
    std::memcpy(&b[at], &value, sizeof(T));
}

// Fills every value of f32 tensor `name` with v.
void fill_tensor(std::vector<uint8_t> &b, const std::string &name, float v) {
    std::unique_ptr<gguf::File> f;
    ASSERT_TRUE(gguf::File::parse_borrowed(b.data(), b.size(), &f).ok());
    const gguf::TensorInfo *t = f->tensor(gguf_tensor_name(name));
    ASSERT_NE(t, nullptr) << name;
    ASSERT_EQ(t->type, uint32_t(gguf::GGML_F32));
    const size_t at = size_t(t->data - b.data());
    for (uint64_t i = 0; i < t->n_elems; ++i) std::memcpy(&b[at + 4 * i], &v, 4);
}

void expect_refused(const std::vector<uint8_t> &b, bh07_status want, const char *what) {
    std::unique_ptr<Model> m;
    const auto t0 = std::chrono::steady_clock::now();
    Status st = load_bytes(b, &m);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(st.code, want) << what << ": " << st.message;
    EXPECT_NE(st.message[0], 0) << what;
    EXPECT_LT(s, 5.0) << what << " took " << s << " s to refuse";
}

void observe(Session &s, const Model &m, std::vector<uint8_t> &px) {
    px.assign(40 * 30 * 3, 0);
    for (size_t i = 0; i < px.size(); ++i) px[i] = uint8_t(i * 7);
    for (uint32_t v = 0; v < m.hp().n_views; ++v)
        ASSERT_TRUE(s.push_image(v, 40, 30, 0, px.data()).ok());
    std::vector<float> state(m.hp().state_dim, 0.25f);
    ASSERT_TRUE(s.push_state(state.data(), state.size()).ok());
}

}  // namespace

TEST(Hostile, HeadCountThatWrapsUint32IsRefusedAtLoad) {
    // 2^28 + 4 heads of 16: n_heads * head_dim wraps uint32_t to 64, which matched the tensors.
    auto b = tiny_bytes();
    patch<uint32_t>(b, "beingh07.llm.head_count", (1u << 28) + 4);
    expect_refused(b, BH07_ERR_UNSUPPORTED, "head_count 2^28+4");
}

TEST(Hostile, WindowOfSixtyFourViewsTimes256FramesIsRefused) {
    auto b = tiny_bytes();
    patch<uint32_t>(b, "beingh07.obs.view_count", 64);
    patch<uint32_t>(b, "beingh07.obs.frame_count", 256);
    expect_refused(b, BH07_ERR_UNSUPPORTED, "64 views x 256 frames");
}

TEST(Hostile, EverySizeIsBoundedByTheBuildMaxima) {
    // One over each maximum, on the hyper-parameters (the file's shapes then never get checked).
    struct Case {
        const char *what;
        std::function<void(HParams &)> edit;
    };
    const Case cases[] = {
        {"views", [](HParams &h) { h.n_views = BH07_MAX_VIEWS + 1; }},
        {"frames", [](HParams &h) { h.n_frames = BH07_MAX_FRAMES + 1; }},
        {"image", [](HParams &h) { h.vit.image_size = 14 * 80; }},
        {"patches", [](HParams &h) { h.vit.patch_size = 1, h.vit.image_size = 66; }},
        {"obs window",
         [](HParams &h) {
             h.vit.image_size = 14 * 64, h.vit.shuffle = 1, h.n_frames = 4;  // 4096 x 4 x 2
         }},
        {"chunk", [](HParams &h) { h.chunk_len = BH07_MAX_CHUNK + 1; }},
        {"latents", [](HParams &h) { h.n_latents = BH07_MAX_LATENTS + 1; }},
        {"layers", [](HParams &h) { h.llm.n_layers = BH07_MAX_LAYERS + 1; }},
        {"vit layers", [](HParams &h) { h.vit.n_layers = BH07_MAX_LAYERS + 1; }},
        {"width", [](HParams &h) { h.llm.und_dim = BH07_MAX_WIDTH + 1; }},
        {"mlp", [](HParams &h) { h.llm.act_mlp = BH07_MAX_MLP + 1; }},
        {"heads", [](HParams &h) { h.llm.n_heads = BH07_MAX_HEADS * 2, h.llm.n_kv_heads = 2; }},
        {"head dim", [](HParams &h) { h.llm.head_dim = BH07_MAX_HEAD_DIM + 2; }},
        {"vocab", [](HParams &h) { h.llm.vocab_size = BH07_MAX_VOCAB + 1; }},
        {"action dim", [](HParams &h) { h.action_dim = BH07_MAX_ACTION_DIM + 1; }},
        {"text", [](HParams &h) { h.max_text_tokens = BH07_MAX_TEXT_TOKENS + 1; }},
        {"steps", [](HParams &h) { h.default_steps = BH07_MAX_STEPS + 1; }},
    };
    for (const Case &c : cases) {
        HParams hp = tiny_hparams();
        ASSERT_TRUE(hp.validate().ok());
        c.edit(hp);
        Status st = hp.validate();
        EXPECT_EQ(st.code, BH07_ERR_UNSUPPORTED) << c.what << ": " << st.message;
    }
}

TEST(Hostile, VisionLayoutsRefuseFeaturesTheyDoNotHave) {
    // Each layout's features are tied together; every other mix is refused by name, and sizes
    // the rotary positions or the tubelets cannot use are FORMAT errors.
    HParams vjepa;
    ASSERT_TRUE(preset_hparams("tiny_vjepa", &vjepa));
    ASSERT_TRUE(vjepa.validate().ok()) << vjepa.validate().message;
    struct Case {
        const char *what;
        bool from_vjepa;
        bh07_status code;
        std::function<void(HParams &)> edit;
    };
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const Case cases[] = {
        {"internvit + rope3d", false, BH07_ERR_UNSUPPORTED,
         [](HParams &h) { h.vit.position_embedding = "rope3d"; }},
        {"internvit + tubelets", false, BH07_ERR_UNSUPPORTED,
         [](HParams &h) { h.vit.tubelet = 2; }},
        {"internvit + final norm", false, BH07_ERR_UNSUPPORTED,
         [](HParams &h) { h.vit.final_norm = true; }},
        {"vjepa + learned", true, BH07_ERR_UNSUPPORTED,
         [](HParams &h) { h.vit.position_embedding = "learned"; }},
        {"vjepa + cls", true, BH07_ERR_UNSUPPORTED, [](HParams &h) { h.vit.use_cls = true; }},
        {"vjepa + layer scale", true, BH07_ERR_UNSUPPORTED,
         [](HParams &h) { h.vit.layer_scale = true; }},
        {"tubelet 0", true, BH07_ERR_UNSUPPORTED, [](HParams &h) { h.vit.tubelet = 0; }},
        {"tubelet 2^32-1", true, BH07_ERR_UNSUPPORTED,
         [](HParams &h) { h.vit.tubelet = 0xffffffffu; }},
        {"frames not whole tubelets", true, BH07_ERR_FORMAT, [](HParams &h) { h.vit.tubelet = 3; }},
        {"head of 4", true, BH07_ERR_FORMAT, [](HParams &h) { h.vit.dim = 8, h.vit.n_heads = 2; }},
        {"rope grid 1", true, BH07_ERR_FORMAT, [](HParams &h) { h.vit.rope_grid = 1; }},
        {"rope grid huge", true, BH07_ERR_FORMAT,
         [](HParams &h) { h.vit.rope_grid = 0xffffffffu; }},
        {"rope grid on a 1-patch grid", true, BH07_ERR_FORMAT,
         [](HParams &h) { h.vit.image_size = 16, h.vit.shuffle = 1; }},
        {"rope theta NaN", true, BH07_ERR_FORMAT, [nan](HParams &h) { h.vit.rope_theta = nan; }},
        {"rope theta 1", true, BH07_ERR_FORMAT, [](HParams &h) { h.vit.rope_theta = 1.0f; }},
    };
    for (const Case &c : cases) {
        HParams hp = c.from_vjepa ? vjepa : tiny_hparams();
        c.edit(hp);
        Status st = hp.validate();
        EXPECT_EQ(st.code, c.code) << c.what << ": " << st.message;
    }
}

TEST(Hostile, MetadataFloatsOutOfTheirRangeAreFormatErrors) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    struct Case {
        const char *key;
        float value;
        size_t index;
    };
    const Case cases[] = {
        {"beingh07.vit.image_mean", nan, 1},
        {"beingh07.vit.image_std", 1e-45f, 0},
        {"beingh07.vit.image_std", -1.0f, 2},
        {"beingh07.vit.image_mean", 1e30f, 0},
        {"beingh07.llm.rms_norm_epsilon", nan, 0},
        {"beingh07.llm.rms_norm_epsilon", 0.0f, 0},
        {"beingh07.vit.layer_norm_epsilon", std::numeric_limits<float>::infinity(), 0},
        {"beingh07.llm.rope.freq_base", nan, 0},
        {"beingh07.llm.rope.freq_base", 1e30f, 0},
        {"beingh07.connector.layer_norm_epsilon", 5.0f, 0},
    };
    for (const Case &c : cases) {
        auto b = tiny_bytes();
        patch<float>(b, c.key, c.value, c.index);
        expect_refused(b, BH07_ERR_FORMAT, c.key);
    }
}

TEST(Hostile, AlignmentMustBeAMultipleOfEight) {
    for (uint32_t al : {1u, 2u, 4u, 12u}) {
        auto b = tiny_bytes();
        patch<uint32_t>(b, "general.alignment", al);
        expect_refused(b, BH07_ERR_FORMAT, "general.alignment");
    }
    // A whole, consistent file written with alignment 1 and a header of odd length: every tensor
    // at an odd address (it loaded before; q8_0 blocks there were undefined behaviour).
    const std::string path = "/tmp/bh07_hostile_align1_" + std::to_string(getpid()) + ".gguf";
    ASSERT_TRUE(write_random_model(path, tiny_hparams(), {}, [](gguf::Writer &w) {
                    w.set_alignment(1);
                    w.add_string("x.odd", "abc");
                }).ok());
    {
        auto odd = read_all(path);
        std::remove(path.c_str());
        expect_refused(odd, BH07_ERR_FORMAT, "a consistent file with alignment 1");
    }
    // A borrowed buffer must itself be aligned, or blocks would sit at odd addresses.
    auto b = tiny_bytes();
    std::vector<uint8_t> shifted(b.size() + 8);
    std::memcpy(shifted.data() + 1, b.data(), b.size());
    std::unique_ptr<Model> m;
    Status st = Model::load_borrowed(shifted.data() + 1, b.size(), &m);
    EXPECT_EQ(st.code, BH07_ERR_INVALID_ARGUMENT) << st.message;
}

TEST(Hostile, AFifoAsTheModelPathFailsAtOnce) {
    const std::string path = "/tmp/bh07_hostile_fifo_" + std::to_string(getpid());
    ::unlink(path.c_str());
    ASSERT_EQ(mkfifo(path.c_str(), 0600), 0);
    for (bool mmap : {true, false}) {
        std::unique_ptr<Model> m;
        Status st = Model::load(path.c_str(), mmap, &m);  // blocked forever before the fix
        EXPECT_EQ(st.code, BH07_ERR_IO) << st.message;
    }
    ::unlink(path.c_str());
    std::unique_ptr<Model> m;
    EXPECT_EQ(Model::load("/tmp", true, &m).code, BH07_ERR_IO);
    EXPECT_EQ(Model::load("/dev/null", true, &m).code, BH07_ERR_IO);
}

TEST(Hostile, FiniteButHugeNormWeightGivesNumericNotNaNLatents) {
    auto b = tiny_bytes();
    fill_tensor(b, "language_model.model.layers.0.input_layernorm.weight", 3e38f);
    std::unique_ptr<Model> m;
    ASSERT_TRUE(load_bytes(b, &m).ok());  // finite weights: the file itself is valid
    std::unique_ptr<Session> s;
    ASSERT_TRUE(Session::create(*m, 1, 0, &s).ok());
    std::vector<uint8_t> px;
    observe(*s, *m, px);
    Status st = s->forward_latents();
    EXPECT_EQ(st.code, BH07_ERR_NUMERIC) << st.message;
    std::vector<float> lat(size_t(m->hp().n_latents) * m->hp().llm.und_dim);
    EXPECT_EQ(s->get_latents(lat.data(), lat.size()).code, BH07_ERR_STATE);
    std::vector<float> act(size_t(m->hp().chunk_len) * m->hp().action_dim, 7.0f);
    EXPECT_EQ(s->sample_actions(0, 1, nullptr, nullptr, 0, act.data(), act.size()).code,
              BH07_ERR_STATE);
    EXPECT_EQ(act[0], 7.0f);                                 // untouched
    EXPECT_EQ(s->forward_latents().code, BH07_ERR_NUMERIC);  // again: still a status
}

TEST(Hostile, NonFiniteVisionOutputLeavesTheWindowUnchanged) {
    auto bad = tiny_bytes();
    fill_tensor(bad, "vit_model.encoder.layers.0.norm1.weight", 3e38f);
    std::unique_ptr<Model> mb;
    ASSERT_TRUE(load_bytes(bad, &mb).ok());
    std::unique_ptr<Session> s;
    ASSERT_TRUE(Session::create(*mb, 1, 0, &s).ok());
    std::vector<uint8_t> px(40 * 30 * 3, 100);
    Status st = s->push_image(0, 40, 30, 0, px.data());
    EXPECT_EQ(st.code, BH07_ERR_NUMERIC) << st.message;
    EXPECT_EQ(s->window_frame(0, 0), nullptr);  // no frame entered
}

TEST(Hostile, HugeStateNoiseAndPrefixAreInvalid) {
    std::unique_ptr<Model> m;
    auto b = tiny_bytes();
    ASSERT_TRUE(load_bytes(b, &m).ok());
    std::unique_ptr<Session> s;
    ASSERT_TRUE(Session::create(*m, 1, 0, &s).ok());
    std::vector<uint8_t> px;
    observe(*s, *m, px);
    std::vector<float> state(m->hp().state_dim, 0.0f);
    state[7] = 3e38f;
    EXPECT_EQ(s->push_state(state.data(), state.size()).code, BH07_ERR_INVALID_ARGUMENT);
    ASSERT_TRUE(s->forward_latents().ok());
    const size_t n = size_t(m->hp().chunk_len) * m->hp().action_dim;
    std::vector<float> big(n, 2e6f), out(n);
    EXPECT_EQ(s->sample_actions(0, 0, big.data(), nullptr, 0, out.data(), n).code,
              BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(s->sample_actions(0, 0, nullptr, big.data(), 2, out.data(), n).code,
              BH07_ERR_INVALID_ARGUMENT);
    EXPECT_TRUE(s->sample_actions(0, 0, nullptr, nullptr, 0, out.data(), n).ok());
}

TEST(Hostile, StrideAbove2To31ReadsForwardFromTheBuffer) {
    // A legal uint32_t stride whose buffer is really that long: two rows 2^31 + 120 bytes apart.
    // Reserved, not committed: only the touched pages become memory.
    const uint32_t W = 40, H = 2;
    const size_t stride = (size_t(1) << 31) + 120;
    const size_t bytes = stride * (H - 1) + W * 3;
    void *p = mmap(nullptr, bytes, PROT_READ | PROT_WRITE,
                   MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
    if (p == MAP_FAILED) GTEST_SKIP() << "cannot reserve " << bytes << " bytes of address space";
    uint8_t *rgb = static_cast<uint8_t *>(p);
    std::vector<uint8_t> compact(size_t(W) * H * 3);
    for (size_t i = 0; i < compact.size(); ++i) compact[i] = uint8_t(i * 5 + 1);
    for (uint32_t y = 0; y < H; ++y) std::memcpy(rgb + y * stride, &compact[y * W * 3], W * 3);

    auto b = tiny_bytes();
    std::unique_ptr<Model> m;
    ASSERT_TRUE(load_bytes(b, &m).ok());
    std::unique_ptr<Session> a, c;
    ASSERT_TRUE(Session::create(*m, 1, 0, &a).ok());
    ASSERT_TRUE(Session::create(*m, 1, 0, &c).ok());
    Status st = a->push_image(0, W, H, uint32_t(stride), rgb);  // SIGSEGV before the fix
    ASSERT_TRUE(st.ok()) << st.message;
    ASSERT_TRUE(c->push_image(0, W, H, 0, compact.data()).ok());
    const size_t frame = size_t(m->hp().vit.tokens_per_frame()) * m->hp().llm.und_dim;
    EXPECT_EQ(std::memcmp(a->window_frame(0, 0), c->window_frame(0, 0), frame * 4), 0);
    munmap(p, bytes);
}

TEST(Hostile, SessionMaximaAreChecked) {
    auto b = tiny_bytes();
    std::unique_ptr<Model> m;
    ASSERT_TRUE(load_bytes(b, &m).ok());
    std::unique_ptr<Session> s;
    EXPECT_EQ(Session::create(*m, 1, BH07_MAX_TEXT_TOKENS + 1, &s).code, BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(Session::create(*m, BH07_MAX_THREADS + 1, 0, &s).code, BH07_ERR_INVALID_ARGUMENT);
    SessionPlan plan;
    ASSERT_TRUE(Session::estimate(*m, 2, 0, &plan).ok());
    EXPECT_GT(plan.arena_bytes, 0u);
    EXPECT_GT(plan.work.flops_image, 0u);
    EXPECT_GT(plan.work.flops_forward, plan.work.flops_step);
    EXPECT_EQ(plan.work.flops_sample, plan.work.flops_step * m->hp().default_steps);
    ASSERT_TRUE(Session::create(*m, 2, 0, &s).ok());
    EXPECT_EQ(plan.arena_bytes, s->arena_bytes());
}

TEST(Hostile, NumericInSamplingLeavesTheSessionUsable) {
    // A decoder weight that overflows every velocity: the forward and its latents are fine, each
    // sample is a NUMERIC status with the output untouched, and the session keeps working.
    auto b = tiny_bytes();
    fill_tensor(b, "action_decoder.layer2.weight", 3e38f);
    std::unique_ptr<Model> m;
    ASSERT_TRUE(load_bytes(b, &m).ok());
    std::unique_ptr<Session> s;
    ASSERT_TRUE(Session::create(*m, 2, 0, &s).ok());
    std::vector<uint8_t> px;
    observe(*s, *m, px);
    ASSERT_TRUE(s->forward_latents().ok());
    const size_t n = size_t(m->hp().chunk_len) * m->hp().action_dim;
    std::vector<float> out(n, 5.0f), lat(size_t(m->hp().n_latents) * m->hp().llm.und_dim);
    for (int i = 0; i < 2; ++i) {
        Status st = s->sample_actions(0, uint64_t(i), nullptr, nullptr, 0, out.data(), n);
        EXPECT_EQ(st.code, BH07_ERR_NUMERIC) << st.message;
        EXPECT_EQ(out[0], 5.0f);
    }
    EXPECT_TRUE(s->get_latents(lat.data(), lat.size()).ok());
    observe(*s, *m, px);
    EXPECT_TRUE(s->forward_latents().ok());
    // A prefix covering the whole chunk sees no velocity it keeps: that chunk is finite.
    std::vector<float> prefix(n, 0.5f);
    Status st = s->sample_actions(0, 0, nullptr, prefix.data(), m->hp().chunk_len, out.data(), n);
    EXPECT_EQ(st.code, BH07_ERR_NUMERIC) << "velocities are still checked: " << st.message;
}

TEST(Hostile, ImageSizeOverTheMaximumIsRefusedFromTheFile) {
    auto b = tiny_bytes();
    patch<uint32_t>(b, "beingh07.vit.image_size", 14 * 256);  // 65536 patches per frame
    expect_refused(b, BH07_ERR_UNSUPPORTED, "vit.image_size 3584");
}
