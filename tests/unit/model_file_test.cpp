// Hostile and broken model files: every one must give a status and a message, never a crash.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <random>
#include <string>

#include "model/model.h"
#include "test_util.h"

using namespace bh07;
using namespace bh07::test;

namespace {
Status load_bytes(const std::vector<uint8_t> &b) {
    std::unique_ptr<Model> m;
    return Model::load_borrowed(b.data(), b.size(), &m);
}

Status load_written(const HParams &hp,
                    const std::function<void(std::vector<PlannedTensor> &)> &edit,
                    const std::function<void(gguf::Writer &)> &kv = {}) {
    std::string p = "/tmp/bh07_model_file_test_" + std::to_string(getpid()) + ".gguf";
    Status st = write_random_model(p, hp, edit, kv);
    if (!st.ok()) return st;
    std::unique_ptr<Model> m;
    st = Model::load(p.c_str(), true, &m);
    std::remove(p.c_str());
    return st;
}
}  // namespace

TEST(ModelFile, LoadsTheTinyModels) {
    for (const char *name : {"tiny.gguf", "tiny_f16.gguf"}) {
        std::unique_ptr<Model> m;
        Status st = Model::load(model_path(name).c_str(), true, &m);
        ASSERT_TRUE(st.ok()) << name << ": " << st.message;
        EXPECT_EQ(m->hp().chunk_len, 8u);
        EXPECT_GT(m->n_params(), 100000u);
    }
}

TEST(ModelFile, TruncatedAtEveryOffsetIsAFormatError) {
    auto good = read_all(model_path("tiny_f16.gguf"));
    ASSERT_GT(good.size(), 1000u);
    ASSERT_TRUE(load_bytes(good).ok());
    std::unique_ptr<gguf::File> f;
    ASSERT_TRUE(gguf::File::parse_borrowed(good.data(), good.size(), &f).ok());
    const size_t header = size_t(f->tensors().front().data - good.data());
    for (size_t n = 0; n < good.size(); ++n) {
        // Every cut as a view of the file's first n bytes...
        std::unique_ptr<Model> m;
        Status st = Model::load_borrowed(good.data(), n, &m);
        ASSERT_EQ(st.code, BH07_ERR_FORMAT) << "cut at " << n << ": " << st.message;
        ASSERT_NE(st.message[0], 0);
        // ...and, through the header and at a stride after it, as an exact-size heap copy, so
        // that a sanitizer build sees any read past the end.
        if (n <= header + 64 || n % 4099 == 0) {
            std::unique_ptr<uint8_t[]> cut(new uint8_t[n ? n : 1]);
            std::memcpy(cut.get(), good.data(), n);
            ASSERT_EQ(Model::load_borrowed(cut.get(), n, &m).code, BH07_ERR_FORMAT) << n;
        }
    }
}

TEST(ModelFile, CorruptedHeaderBytesNeverCrash) {
    auto good = read_all(model_path("tiny.gguf"));
    std::unique_ptr<gguf::File> f;
    ASSERT_TRUE(gguf::File::parse_borrowed(good.data(), good.size(), &f).ok());
    size_t header = size_t(f->tensors().front().data - good.data());
    std::mt19937 rng(123);
    int rejected = 0;
    for (int trial = 0; trial < 4000; ++trial) {
        auto bad = good;
        int flips = 1 + int(rng() % 4);
        for (int k = 0; k < flips; ++k) bad[rng() % header] ^= uint8_t(1u << (rng() % 8));
        Status st = load_bytes(bad);
        if (!st.ok()) {
            ++rejected;
            EXPECT_NE(st.message[0], 0);
        }
    }
    EXPECT_GT(rejected, 1000);  // most flips in names, counts and types are caught
}

TEST(ModelFile, NonFiniteWeightsAreRejected) {
    auto bad = read_all(model_path("tiny.gguf"));
    std::unique_ptr<gguf::File> f;
    ASSERT_TRUE(gguf::File::parse_borrowed(bad.data(), bad.size(), &f).ok());
    size_t at =
        size_t(f->tensor(gguf_tensor_name("action_decoder.layer2.weight"))->data - bad.data());
    float nan = NAN;
    std::memcpy(&bad[at + 8], &nan, 4);
    Status st = load_bytes(bad);
    EXPECT_EQ(st.code, BH07_ERR_FORMAT);
    EXPECT_NE(std::string(st.message).find("non-finite"), std::string::npos) << st.message;
}

TEST(ModelFile, NonFiniteHalfWeightMatricesAreRejected) {
    // 16-bit weight matrices are kept 16-bit on x86 and checked on their own bits: an f16 inf
    // and a bf16 NaN in a Linear weight (the path depends on the CPU; either must reject).
    for (auto [name, bits] : {std::pair<const char *, uint16_t>{"tiny_f16.gguf", 0x7c00},
                              std::pair<const char *, uint16_t>{"tiny_bf16.gguf", 0x7fc0}}) {
        auto bad = read_all(model_path(name));
        std::unique_ptr<gguf::File> f;
        ASSERT_TRUE(gguf::File::parse_borrowed(bad.data(), bad.size(), &f).ok());
        const gguf::TensorInfo *t = nullptr;
        for (const auto &ti : f->tensors())
            if (ti.n_dims == 2 && ti.name.find("ffn_down.weight") != std::string::npos) t = &ti;
        ASSERT_NE(t, nullptr) << name;
        const size_t at = size_t(t->data - bad.data()) + 2 * 37;
        std::memcpy(&bad[at], &bits, 2);
        Status st = load_bytes(bad);
        EXPECT_EQ(st.code, BH07_ERR_FORMAT) << name;
        EXPECT_NE(std::string(st.message).find("non-finite"), std::string::npos) << st.message;
    }
}

TEST(ModelFile, WrongArchitectureMissingAndMisshapenTensors) {
    HParams hp = tiny_hparams();
    ASSERT_TRUE(load_written(hp, {}).ok());

    Status st = load_written(hp, [](auto &l) { l.erase(l.begin() + 5); });
    EXPECT_EQ(st.code, BH07_ERR_FORMAT);
    EXPECT_NE(std::string(st.message).find("missing"), std::string::npos) << st.message;

    st = load_written(hp, [](auto &l) {
        for (auto &t : l)
            if (t.name == "action_encoder.W2.weight") t.shape[1] += 1;
    });
    EXPECT_EQ(st.code, BH07_ERR_FORMAT);
    EXPECT_NE(std::string(st.message).find("shape"), std::string::npos) << st.message;

    // A wrong architecture: the writer's key is replaced by a second, conflicting one -> the
    // reader rejects the duplicate before it even looks at the value.
    st = load_written(hp, {},
                      [](gguf::Writer &w) { w.add_string("general.architecture", "llama"); });
    EXPECT_EQ(st.code, BH07_ERR_FORMAT);

    HParams other = hp;
    other.vit.position_embedding = "rotary";
    st = load_written(other, {});
    EXPECT_EQ(st.code, BH07_ERR_UNSUPPORTED);

    HParams bad_seq = hp;
    bad_seq.sequence = {Segment::kText, Segment::kActions, Segment::kObs, Segment::kState,
                        Segment::kLatents};
    st = load_written(bad_seq, {});
    EXPECT_EQ(st.code, BH07_ERR_FORMAT);
}

TEST(ModelFile, ArchitectureNameIsChecked) {
    // Write a file whose only metadata is a foreign architecture.
    gguf::Writer w;
    w.add_string("general.architecture", "llama");
    std::string p = "/tmp/bh07_arch_test_" + std::to_string(getpid()) + ".gguf";
    ASSERT_TRUE(w.write(p, [](size_t, uint8_t *, size_t) { return Status::Ok(); }).ok());
    std::unique_ptr<Model> m;
    Status st = Model::load(p.c_str(), true, &m);
    std::remove(p.c_str());
    EXPECT_EQ(st.code, BH07_ERR_FORMAT);
    EXPECT_NE(std::string(st.message).find("llama"), std::string::npos) << st.message;
}
