// The torch.save reader on hand-made archives: what it accepts (state dicts of contiguous and
// strided tensors, anything else read past and never run) and, for each hostile shape, the status
// it refuses with (tests/fuzz/fuzz_torch_checkpoint.cpp explores the rest).
#include "tools/torch_checkpoint.h"

#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

using namespace bh07;

namespace {

void put(std::string &b, uint64_t v, int n) {
    for (int i = 0; i < n; ++i) b.push_back(char((v >> (8 * i)) & 0xff));
}

// A zip of stored entries (method 0, or `method` for the first), as torch.save lays them out.
std::string zip(const std::vector<std::pair<std::string, std::string>> &entries, int method = 0) {
    std::string out, cd;
    for (size_t i = 0; i < entries.size(); ++i) {
        const auto &e = entries[i];
        const uint64_t at = out.size(), m = i == 0 ? uint64_t(method) : 0;
        put(out, 0x04034b50, 4), put(out, 20, 2), put(out, 0, 2), put(out, m, 2);
        put(out, 0, 4), put(out, 0, 4), put(out, e.second.size(), 4), put(out, e.second.size(), 4);
        put(out, e.first.size(), 2), put(out, 0, 2);
        out += e.first + e.second;
        put(cd, 0x02014b50, 4), put(cd, 20, 2), put(cd, 20, 2), put(cd, 0, 2), put(cd, m, 2);
        put(cd, 0, 4), put(cd, 0, 4), put(cd, e.second.size(), 4), put(cd, e.second.size(), 4);
        put(cd, e.first.size(), 2), put(cd, 0, 2), put(cd, 0, 2), put(cd, 0, 2), put(cd, 0, 2);
        put(cd, 0, 4), put(cd, at, 4);
        cd += e.first;
    }
    const uint64_t cd_at = out.size();
    out += cd;
    put(out, 0x06054b50, 4), put(out, 0, 2), put(out, 0, 2), put(out, entries.size(), 2);
    put(out, entries.size(), 2), put(out, cd.size(), 4), put(out, cd_at, 4), put(out, 0, 2);
    return out;
}

// Pickle pieces (protocol 2, as torch.save writes them).
std::string ustr(const std::string &s) {
    std::string b = "X";
    put(b, s.size(), 4);
    return b + s;
}
std::string k1(int v) {
    return std::string("K") + char(v);
}
// _rebuild_tensor_v2(storage key, numel, offset, sizes, strides) of FloatStorage.
std::string tensor(const std::string &key, int numel, int offset, std::vector<int> sizes,
                   std::vector<int> strides) {
    std::string b = "ctorch._utils\n_rebuild_tensor_v2\n(";
    b += "(" + ustr("storage") + "ctorch\nFloatStorage\n" + ustr(key) + ustr("cpu") + k1(numel) +
         "tQ";
    b += k1(offset) + "(";
    for (int s : sizes) b += k1(s);
    b += "t(";
    for (int s : strides) b += k1(s);
    b += "t\x89" + std::string("ccollections\nOrderedDict\n)R") + "tR";
    return b;
}
std::string floats(std::vector<float> v) {
    std::string b(v.size() * 4, '\0');
    std::memcpy(&b[0], v.data(), b.size());
    return b;
}

Status parse(const std::string &bytes, std::unique_ptr<TorchCheckpoint> *out) {
    return TorchCheckpoint::parse_borrowed(reinterpret_cast<const uint8_t *>(bytes.data()),
                                           bytes.size(), "t.pt", out);
}

// {"sd": OrderedDict(w: [2, 3] contiguous, s: [2, 2] strided view), "epoch": 3,
//  "opt": os.system("rm -rf /") as a REDUCE of an unknown global (opaque: never run)}
std::string good_pickle() {
    return std::string("\x80\x02}(") + ustr("sd") + "ccollections\nOrderedDict\n)R(" + ustr("w") +
           tensor("0", 6, 0, {2, 3}, {3, 1}) + ustr("s") + tensor("1", 6, 1, {2, 2}, {1, 3}) + "u" +
           ustr("epoch") + k1(3) + ustr("opt") + "cos\nsystem\n(" + ustr("rm -rf /") + "tR" + "u.";
}

}  // namespace

TEST(TorchCheckpoint, StateDictsOfContiguousAndStridedTensors) {
    const std::string file = zip({{"a/data.pkl", good_pickle()},
                                  {"a/data/0", floats({1, 2, 3, 4, 5, 6})},
                                  {"a/data/1", floats({10, 11, 12, 13, 14, 15})},
                                  {"a/version", "3\n"}});
    std::unique_ptr<TorchCheckpoint> ck;
    Status st = parse(file, &ck);
    ASSERT_TRUE(st.ok()) << st.message;
    ASSERT_EQ(ck->state_dicts().size(), 1u);
    const auto &sd = ck->state_dicts().at("sd");
    const SafeTensor &w = sd.at("w"), &s = sd.at("s");
    EXPECT_EQ(w.shape, (std::vector<uint64_t>{2, 3}));
    std::vector<float> v(6);
    safetensor_to_f32(w, v.data());
    EXPECT_EQ(v, (std::vector<float>{1, 2, 3, 4, 5, 6}));
    // offset 1, sizes (2, 2), strides (1, 3): [[11, 14], [12, 15]]
    v.resize(4);
    safetensor_to_f32(s, v.data());
    EXPECT_EQ(v, (std::vector<float>{11, 14, 12, 15}));
}

TEST(TorchCheckpoint, HostileArchivesAreRefusedByWhatIsWrong) {
    const std::string pkl = good_pickle(), d0 = floats({1, 2, 3, 4, 5, 6});
    struct Case {
        const char *what;
        std::string file;
        bh07_status code;
        const char *message;
    };
    auto with_tensor = [&](const std::string &t) {
        return zip({{"a/data.pkl", "\x80\x02}(" + ustr("sd") + "}(" + ustr("w") + t + "uu."},
                    {"a/data/0", d0}});
    };
    const Case cases[] = {
        {"not a zip", "hello", BH07_ERR_FORMAT, "zip"},
        {"compressed", zip({{"a/data.pkl", pkl}, {"a/data/0", d0}}, 8), BH07_ERR_UNSUPPORTED,
         "compressed"},
        {"no data.pkl", zip({{"a/other", pkl}}), BH07_ERR_FORMAT, "data.pkl"},
        {"storage of another size", with_tensor(tensor("0", 5, 0, {5}, {1})), BH07_ERR_FORMAT,
         "storage of"},
        {"a view past its storage", with_tensor(tensor("0", 6, 1, {6}, {1})), BH07_ERR_FORMAT,
         "past its storage"},
        {"sizes past the storage", with_tensor(tensor("0", 6, 0, {255}, {1})), BH07_ERR_FORMAT,
         "out of range"},
        {"more elements than the storage (stride 0)",
         with_tensor(tensor("0", 6, 0, {7, 7}, {0, 0})), BH07_ERR_FORMAT,
         "larger than its storage"},
        {"a missing storage entry", with_tensor(tensor("7", 6, 0, {6}, {1})), BH07_ERR_FORMAT,
         "no data entry"},
        {"an opcode torch.save never writes (INST)",
         zip({{"a/data.pkl", "\x80\x02iposix\nsystem\n."}}), BH07_ERR_FORMAT, "opcode 0x69"},
        {"a memo entry never stored", zip({{"a/data.pkl", "\x80\x02h\x05."}}), BH07_ERR_FORMAT,
         "never stored"},
        {"a pop from an empty stack",
         zip({{"a/data.pkl",
               "\x80\x02"
               "0."}}),
         BH07_ERR_FORMAT, "empty stack"},
        {"no STOP", zip({{"a/data.pkl", "\x80\x02}"}}), BH07_ERR_FORMAT, "without STOP"},
        {"a string past the pickle", zip({{"a/data.pkl", "\x80\x02X\xff\xff\xff\x7f"}}),
         BH07_ERR_FORMAT, "runs past"},
        {"a list saved instead of a dict", zip({{"a/data.pkl", "\x80\x02]."}}), BH07_ERR_FORMAT,
         "not a dict"},
    };
    for (const Case &c : cases) {
        std::unique_ptr<TorchCheckpoint> ck;
        Status st = parse(c.file, &ck);
        EXPECT_EQ(st.code, c.code) << c.what << ": " << st.message;
        EXPECT_NE(std::string(st.message).find(c.message), std::string::npos)
            << c.what << ": " << st.message;
    }
    // Every prefix of a good archive: a status, never a crash.
    const std::string file = zip({{"a/data.pkl", pkl}, {"a/data/0", d0}, {"a/data/1", d0}});
    for (size_t n = 0; n < file.size(); ++n) {
        std::unique_ptr<TorchCheckpoint> ck;
        EXPECT_FALSE(parse(file.substr(0, n), &ck).ok()) << n;
    }
}
