// The GGUF naming scheme: every tensor of every preset (at any layer index this build allows) has
// a unique short name that ggml's readers accept; the writer refuses longer names; files from
// writers that drop trailing dimensions of size 1 load as the same shape; quantised files must
// say which block layout version they use.
#include "model/tensor_names.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <set>
#include <string>

#include "format/gguf.h"
#include "model/model.h"
#include "session/session.h"
#include "test_util.h"

using namespace bh07;
using namespace bh07::test;

TEST(TensorNames, EveryTensorHasAUniqueShortName) {
    for (const char *preset :
         {"micro", "tiny", "toy", "wide", "full", "tiny_vjepa", "wide_vjepa", "full_vjepa"}) {
        HParams hp;
        ASSERT_TRUE(preset_hparams(preset, &hp));
        hp.llm.n_layers = hp.vit.n_layers = BH07_MAX_LAYERS;  // the longest layer indices
        std::set<std::string> seen;
        for (const PlannedTensor &t : planned_tensors(hp)) {
            const std::string g = gguf_tensor_name(t.name);
            ASSERT_FALSE(g.empty()) << t.name << " has no GGUF name";
            EXPECT_LE(g.size(), gguf::kMaxNameLength) << g;
            EXPECT_TRUE(seen.insert(g).second) << g << " twice";
        }
    }
    EXPECT_EQ(gguf_tensor_name("language_model.model.layers.7.self_attn.q_proj_mot_gen.weight"),
              "blk.7.act.attn_q.weight");
    EXPECT_EQ(gguf_tensor_name("vit_model.encoder.layers.23.attn.qkv.bias"),
              "v.blk.23.attn_qkv.bias");
    EXPECT_EQ(gguf_tensor_name("language_model.lm_head.weight"), "");
    EXPECT_EQ(gguf_tensor_name("language_model.model.layers.x.mlp.up_proj.weight"), "");
}

TEST(TensorNames, WriterRefusesNamesGgmlCannotRead) {
    gguf::Writer w;
    EXPECT_TRUE(w.add_tensor(std::string(63, 'a'), gguf::GGML_F32, {4}).ok());
    EXPECT_EQ(w.add_tensor(std::string(64, 'b'), gguf::GGML_F32, {4}).code,
              BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(w.add_tensor("", gguf::GGML_F32, {4}).code, BH07_ERR_INVALID_ARGUMENT);
}

TEST(TensorNames, TrailingDimensionsOfSizeOneMayBeDropped) {
    // (1, 1, D) and (1, N, D) stored as (D) and (N, D), as another GGUF writer may store them:
    // the same values, the same model, the same actions.
    const HParams hp = tiny_hparams();
    const std::string id = std::to_string(getpid());
    const std::string a = "/tmp/bh07_names_full_" + id + ".gguf",
                      b = "/tmp/bh07_names_dropped_" + id + ".gguf";
    ASSERT_TRUE(write_random_model(a, hp).ok());
    ASSERT_TRUE(write_random_model(b, hp, [](std::vector<PlannedTensor> &list) {
                    for (PlannedTensor &t : list)
                        while (t.shape.size() > 1 && t.shape[0] == 1)
                            t.shape.erase(t.shape.begin());
                }).ok());
    std::vector<std::vector<float>> out;
    for (const std::string &path : {a, b}) {
        std::unique_ptr<Model> m;
        Status st = Model::load(path.c_str(), false, &m);
        std::remove(path.c_str());
        ASSERT_TRUE(st.ok()) << path << ": " << st.message;
        std::unique_ptr<Session> s;
        ASSERT_TRUE(Session::create(*m, 1, 0, &s).ok());
        std::vector<uint8_t> px(30 * 20 * 3, 50);
        for (uint32_t v = 0; v < hp.n_views; ++v)
            ASSERT_TRUE(s->push_image(v, 30, 20, 0, px.data()).ok());
        std::vector<float> state(hp.state_dim, 0.2f);
        ASSERT_TRUE(s->push_state(state.data(), state.size()).ok());
        ASSERT_TRUE(s->forward_latents().ok());
        out.emplace_back(size_t(hp.chunk_len) * hp.action_dim);
        ASSERT_TRUE(
            s->sample_actions(0, 4, nullptr, nullptr, 0, out.back().data(), out.back().size())
                .ok());
    }
    EXPECT_EQ(std::memcmp(out[0].data(), out[1].data(), out[0].size() * 4), 0);
}

TEST(TensorNames, QuantisedFilesMustStateTheirQuantizationVersion) {
    auto b = read_all(model_path("tiny_q8_0.gguf"));
    std::unique_ptr<Model> m;
    ASSERT_TRUE(Model::load_borrowed(b.data(), b.size(), &m).ok());
    const std::string key = "general.quantization_version";
    auto it = std::search(b.begin(), b.end(), key.begin(), key.end());
    ASSERT_NE(it, b.end());
    *(it + long(key.size()) - 1) = 'X';  // the key is gone, renamed
    Status st = Model::load_borrowed(b.data(), b.size(), &m);
    EXPECT_EQ(st.code, BH07_ERR_FORMAT) << st.message;
    EXPECT_NE(std::strstr(st.message, "quantization_version"), nullptr) << st.message;
}

// The action heads' types: a q8_0 model quantises the action encoder's and decoder's matrices
// by default (--keep-f32 keeps them f32), a q4_0 model keeps them f32 unless --quantize-heads.
// In each pair the files differ in those matrices alone; the proprio head stays f32 in all.
TEST(TensorNames, ActionHeadsAreQuantisedInQ8_0AndOnRequestInQ4_0) {
    struct Pair {
        const char *quantised, *f32;
        uint32_t type;
    };
    const Pair pairs[] = {{"tiny_q8_0.gguf", "tiny_q8_0_f32_heads.gguf", gguf::GGML_Q8_0},
                          {"tiny_q4_0_heads.gguf", "tiny_q4_0.gguf", gguf::GGML_Q4_0}};
    for (const Pair &pr : pairs) {
        std::unique_ptr<gguf::File> f32, heads;
        ASSERT_TRUE(gguf::File::open(model_path(pr.f32).c_str(), true, &f32).ok()) << pr.f32;
        ASSERT_TRUE(gguf::File::open(model_path(pr.quantised).c_str(), true, &heads).ok());
        int quantised = 0;
        for (const gguf::TensorInfo &t : heads->tensors()) {
            const gguf::TensorInfo *p = f32->tensor(t.name);
            ASSERT_NE(p, nullptr) << t.name;
            const bool action =
                t.name.rfind("act_enc.", 0) == 0 || t.name.rfind("act_dec.", 0) == 0;
            if (action && t.type == pr.type) {
                EXPECT_EQ(p->type, uint32_t(gguf::GGML_F32)) << pr.f32 << " " << t.name;
                ++quantised;
            } else {
                EXPECT_EQ(t.type, p->type) << pr.quantised << " " << t.name;  // all else alike
            }
            if (t.name.rfind("state_enc.", 0) == 0) {
                EXPECT_EQ(t.type, uint32_t(gguf::GGML_F32)) << pr.quantised << " " << t.name;
            }
        }
        EXPECT_GE(quantised, 2) << pr.quantised;
    }
}
