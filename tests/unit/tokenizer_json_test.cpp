// tokenizer.json -> the tokenizer keys: the fixture converts, and hostile added-token ids are
// refused with a message (an id past size_t's range once reached an undefined float-to-int cast).
#include "tools/tokenizer_json.h"

#include <gtest/gtest.h>

#include <string>

namespace {

using bh07::TokenizerData;
namespace json = bh07::json;

std::string fixture_text() {
    std::string text;
    bh07::Status st =
        json::read_file(BH07_FIXTURES_DIR "/qwen3_296.tokenizer.json", 1 << 20, &text);
    EXPECT_TRUE(st.ok()) << st.message;
    return text;
}

// The fixture with its last added token's id replaced by `id` (JSON text).
bh07::Status convert_with_added_id(const std::string &id, TokenizerData *out) {
    std::string text = fixture_text();
    const std::string from = "{\"id\": 303,";
    const size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos);
    if (at == std::string::npos) return bh07::make_error(BH07_ERR_INTERNAL, "fixture changed");
    text.replace(at, from.size(), "{\"id\": " + id + ",");
    json::Value v;
    bh07::Status st = json::parse(text.data(), text.size(), &v);
    EXPECT_TRUE(st.ok()) << st.message;
    return bh07::tokenizer_from_json(v, out);
}

TEST(TokenizerJson, TheFixtureConverts) {
    TokenizerData d;
    bh07::Status st = convert_with_added_id("303", &d);
    ASSERT_TRUE(st.ok()) << st.message;
    EXPECT_EQ(d.tokens.size(), 304u);
    EXPECT_EQ(d.tokens[303], "<IMG_CONTEXT>");
}

TEST(TokenizerJson, HostileAddedTokenIdsAreRefused) {
    for (const char *id : {"3e81", "1e300", "-1", "-1e300", "302.5", "4294967296"}) {
        TokenizerData d;
        bh07::Status st = convert_with_added_id(id, &d);
        EXPECT_EQ(st.code, BH07_ERR_FORMAT) << id;
        EXPECT_NE(std::string(st.message).find("token id"), std::string::npos) << st.message;
    }
    // An added token that repeats the vocabulary's entry at its id stays that entry, but only at
    // an integral id: 64.5 is not 'a''s id.
    std::string text = fixture_text();
    for (const char *id : {"64", "64.5"}) {
        std::string edited = text;
        const std::string from = "{\"id\": 303, \"content\": \"<IMG_CONTEXT>\"";
        const size_t at = edited.find(from);
        ASSERT_NE(at, std::string::npos);
        edited.replace(at, from.size(), std::string("{\"id\": ") + id + ", \"content\": \"a\"");
        json::Value v;
        ASSERT_TRUE(json::parse(edited.data(), edited.size(), &v).ok());
        TokenizerData d;
        bh07::Status st = bh07::tokenizer_from_json(v, &d);
        if (std::string(id) == "64") {
            // It stays 'a' (no second entry), and the vocabulary ends before 303.
            ASSERT_TRUE(st.ok()) << st.message;
            EXPECT_EQ(d.tokens.size(), 303u);
            EXPECT_EQ(d.tokens[64], "a");
        } else {
            EXPECT_EQ(st.code, BH07_ERR_FORMAT);
            EXPECT_NE(std::string(st.message).find("token id 64.5"), std::string::npos)
                << st.message;
        }
    }
}

}  // namespace
