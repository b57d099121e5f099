// GGUF container: round trip through writer and reader, and rejection of malformed headers.
#include "format/gguf.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "base/half.h"

using namespace bh07;

namespace {

std::vector<uint8_t> read_all(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

std::string tmp_path(const char *name) {
    // per process: ctest runs the cases of this file side by side
    return "/tmp/bh07_gguf_test_" + std::to_string(getpid()) + "_" + name;
}

std::vector<uint8_t> small_file() {
    gguf::Writer w;
    w.add_string("general.architecture", "test");
    w.add_u32("a.u32", 7);
    w.add_f32("a.f32", 1.5f);
    w.add_bool("a.bool", true);
    w.add_f32_array("a.arr", {1, 2, 3});
    w.add_string_array("a.strs", {"x", "yz"});
    EXPECT_TRUE(w.add_tensor("t0", gguf::GGML_F32, {2, 3}).ok());
    EXPECT_TRUE(w.add_tensor("t1", gguf::GGML_F16, {5}).ok());
    std::string p = tmp_path("small.gguf");
    Status st = w.write(p, [](size_t i, uint8_t *dst, size_t n) {
        if (i == 0) {
            float v[6] = {0, 1, 2, 3, 4, 5};
            std::memcpy(dst, v, n);
        } else {
            for (size_t j = 0; j < n / 2; ++j) {
                uint16_t h = f32_to_f16(float(j) * 0.5f);
                std::memcpy(dst + 2 * j, &h, 2);
            }
        }
        return Status::Ok();
    });
    EXPECT_TRUE(st.ok()) << st.message;
    auto bytes = read_all(p);
    std::remove(p.c_str());
    return bytes;
}

Status parse(const std::vector<uint8_t> &b) {
    std::unique_ptr<gguf::File> f;
    return gguf::File::parse_borrowed(b.data(), b.size(), &f);
}

}  // namespace

TEST(Gguf, RoundTrip) {
    auto b = small_file();
    std::unique_ptr<gguf::File> f;
    Status st = gguf::File::parse_borrowed(b.data(), b.size(), &f);
    ASSERT_TRUE(st.ok()) << st.message;
    uint32_t u = 0;
    float x = 0;
    bool flag = false;
    std::string s;
    std::vector<float> arr;
    std::vector<std::string> strs;
    EXPECT_TRUE(f->get_u32("a.u32", &u).ok());
    EXPECT_EQ(u, 7u);
    EXPECT_TRUE(f->get_f32("a.f32", &x).ok());
    EXPECT_EQ(x, 1.5f);
    EXPECT_TRUE(f->get_bool("a.bool", &flag).ok());
    EXPECT_TRUE(flag);
    EXPECT_TRUE(f->get_string("general.architecture", &s).ok());
    EXPECT_EQ(s, "test");
    EXPECT_TRUE(f->get_f32_array("a.arr", &arr).ok());
    EXPECT_EQ(arr, (std::vector<float>{1, 2, 3}));
    EXPECT_TRUE(f->get_string_array("a.strs", &strs).ok());
    EXPECT_EQ(strs, (std::vector<std::string>{"x", "yz"}));
    EXPECT_FALSE(f->get_u32("a.f32", &u).ok());  // wrong type is an error, not a coercion
    EXPECT_EQ(f->get_u32("missing", &u).code, BH07_ERR_FORMAT);

    const gguf::TensorInfo *t0 = f->tensor("t0");
    ASSERT_NE(t0, nullptr);
    EXPECT_EQ(t0->n_dims, 2u);
    EXPECT_EQ(t0->ne[0], 3u);  // innermost first
    EXPECT_EQ(t0->ne[1], 2u);
    EXPECT_EQ(t0->offset % 32, 0u);
    float v[6];
    std::memcpy(v, t0->data, sizeof(v));
    EXPECT_EQ(v[5], 5.0f);
    const gguf::TensorInfo *t1 = f->tensor("t1");
    ASSERT_NE(t1, nullptr);
    EXPECT_EQ(t1->type, uint32_t(gguf::GGML_F16));
    EXPECT_EQ(t1->n_bytes, 10u);
    EXPECT_EQ(t1->offset % 32, 0u);
}

TEST(Gguf, RejectsBadHeaders) {
    auto good = small_file();
    ASSERT_TRUE(parse(good).ok());
    auto bad = good;
    bad[0] = 'X';
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);  // magic
    bad = good;
    bad[4] = 2;
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);  // version
    bad = good;
    bad[8 + 7] = 0x40;  // absurd tensor count
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);
    bad = good;
    bad[16 + 7] = 0x40;  // absurd kv count
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);
    bad = good;
    bad[24 + 5] = 0x7f;  // absurd key length
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);
    EXPECT_EQ(parse(std::vector<uint8_t>()).code, BH07_ERR_FORMAT);
}

TEST(Gguf, RejectsBadTensorTable) {
    auto good = small_file();
    // Find t0's info: name "t0" (u64 len 2) then n_dims u32.
    const uint8_t pat[] = {2, 0, 0, 0, 0, 0, 0, 0, 't', '0'};
    auto it = std::search(good.begin(), good.end(), std::begin(pat), std::end(pat));
    ASSERT_NE(it, good.end());
    size_t at = size_t(it - good.begin()) + sizeof(pat);  // -> n_dims
    auto bad = good;
    bad[at] = 9;  // too many dims
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);
    bad = good;
    std::memset(&bad[at + 4], 0, 8);  // a zero dim
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);
    bad = good;
    bad[at + 4 + 16] = 77;  // unknown type id
    EXPECT_EQ(parse(bad).code, BH07_ERR_UNSUPPORTED);
    bad = good;
    bad[at + 4 + 16 + 4] = 3;  // misaligned offset
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);
    bad = good;
    bad[at + 4 + 16 + 4 + 6] = 1;  // offset far past the end
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);
    bad = good;
    bad[at + 4] = 200;  // extent past the end of the file
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);
    bad = good;
    bad[at - 1] = '1';  // duplicate name "t1"
    EXPECT_EQ(parse(bad).code, BH07_ERR_FORMAT);
}

TEST(Gguf, CountsAndNamesAreBoundedWhateverTheFileSize) {
    // Counts a big file could "afford" (13 bytes per kv) would still make the reader's tables a
    // multiple of the file: they are bounded by fixed maxima instead.
    std::vector<uint8_t> b(24 + (size_t(1) << 20) * 13, 0);
    const uint32_t magic = 0x46554747u, version = 3;
    uint64_t n_tensors = 0, n_kv = (1u << 16) + 1;
    std::memcpy(&b[0], &magic, 4);
    std::memcpy(&b[4], &version, 4);
    std::memcpy(&b[8], &n_tensors, 8);
    std::memcpy(&b[16], &n_kv, 8);
    Status st = parse(b);
    EXPECT_EQ(st.code, BH07_ERR_FORMAT) << st.message;
    EXPECT_NE(std::strstr(st.message, "kv count"), nullptr) << st.message;
    n_kv = 0;
    n_tensors = (1u << 16) + 1;
    std::memcpy(&b[8], &n_tensors, 8);
    std::memcpy(&b[16], &n_kv, 8);
    st = parse(b);
    EXPECT_NE(std::strstr(st.message, "tensor count"), nullptr) << st.message;
    // A key of 1000 bytes.
    n_tensors = 0;
    n_kv = 1;
    std::memcpy(&b[8], &n_tensors, 8);
    std::memcpy(&b[16], &n_kv, 8);
    const uint64_t len = 1000;
    std::memcpy(&b[24], &len, 8);
    std::memset(&b[32], 'k', 1000);
    st = parse(b);
    EXPECT_NE(std::strstr(st.message, "metadata key of 1000"), nullptr) << st.message;
}

TEST(Gguf, TruncatedAnywhereIsAnError) {
    auto good = small_file();
    for (size_t n = 0; n < good.size(); ++n) {
        std::vector<uint8_t> cut(good.begin(), good.begin() + long(n));
        EXPECT_FALSE(parse(cut).ok()) << "accepted a file cut at " << n;
    }
}

TEST(Half, ConversionsRoundTrip) {
    for (float f : {0.0f, -0.0f, 1.0f, -2.5f, 65504.0f, 6.1035156e-05f, 5.9604645e-08f, 3.14159f}) {
        EXPECT_EQ(f16_to_f32(f32_to_f16(f)), f16_to_f32(f32_to_f16(f16_to_f32(f32_to_f16(f)))));
        EXPECT_NEAR(f16_to_f32(f32_to_f16(f)), f, std::fabs(f) * 1e-3f + 6e-8f);
        EXPECT_NEAR(bf16_to_f32(f32_to_bf16(f)), f, std::fabs(f) * 8e-3f);
    }
    for (uint32_t h = 0; h < 0x10000; ++h) {  // every finite half survives f16 -> f32 -> f16
        if (((h >> 10) & 0x1f) == 0x1f) continue;
        EXPECT_EQ(f32_to_f16(f16_to_f32(uint16_t(h))), h);
    }
    EXPECT_TRUE(std::isinf(f16_to_f32(f32_to_f16(1e6f))));
    EXPECT_TRUE(std::isnan(f16_to_f32(f32_to_f16(NAN))));
}

// A q4_k tensor's rows must be whole super-blocks of 256: the writer refuses 288 (a multiple of
// q4_0's 32, not of 256), and a file whose row was edited to 288 or 128 is a format error; a good
// one gets 144 bytes per super-block.
TEST(Gguf, Q4KRowsMustBeWholeSuperBlocks) {
    {
        gguf::Writer w;
        EXPECT_FALSE(w.add_tensor("bad", gguf::GGML_Q4_K, {2, 288}).ok());
    }
    gguf::Writer w;
    w.add_string("general.architecture", "test");
    ASSERT_TRUE(w.add_tensor("q", gguf::GGML_Q4_K, {2, 512}).ok());
    const std::string p = tmp_path("q4k.gguf");
    ASSERT_TRUE(w.write(p, [](size_t, uint8_t *dst, size_t n) {
                     std::memset(dst, 0, n);
                     return Status::Ok();
                 }).ok());
    auto good = read_all(p);
    std::remove(p.c_str());
    std::unique_ptr<gguf::File> f;
    ASSERT_TRUE(gguf::File::parse_borrowed(good.data(), good.size(), &f).ok());
    ASSERT_EQ(f->tensor("q")->n_bytes, 2u * 2u * 144u);
    const uint8_t pat[] = {1, 0, 0, 0, 0, 0, 0, 0, 'q'};
    auto it = std::search(good.begin(), good.end(), std::begin(pat), std::end(pat));
    ASSERT_NE(it, good.end());
    const size_t ne0 = size_t(it - good.begin()) + sizeof(pat) + 4;  // after n_dims
    for (uint64_t row : {uint64_t(288), uint64_t(128), uint64_t(1) << 41}) {
        auto bad = good;
        std::memcpy(&bad[ne0], &row, 8);
        Status st = parse(bad);
        EXPECT_EQ(st.code, BH07_ERR_FORMAT) << row;
        EXPECT_NE(st.message[0], 0);
    }
}
