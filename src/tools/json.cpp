// JSON for the converter and the test tools, parsed by nlohmann/json (Debian's
// nlohmann-json3-dev, header-only, never part of the runtime library) and handed on as the small
// json::Value tree the readers walk. Two limits of ours come first: nesting deeper than
// kMaxDepth is refused before parsing (every later walk is recursive), and parse errors become
// FORMAT statuses with the byte offset, never exceptions.
#include "tools/json.h"

#include <nlohmann/json.hpp>

namespace bh07::json {

namespace {

constexpr int kMaxDepth = 64;

// The deepest [ / { nesting of the text, strings skipped (escapes included); stops counting past
// the limit. Malformed text is left for the parser to report.
int nesting(const char *p, const char *end) {
    int depth = 0, worst = 0;
    bool in_string = false;
    for (; p < end && worst <= kMaxDepth; ++p) {
        const char c = *p;
        if (in_string) {
            if (c == '\\')
                ++p;
            else if (c == '"')
                in_string = false;
        } else if (c == '"') {
            in_string = true;
        } else if (c == '[' || c == '{') {
            worst = ++depth > worst ? depth : worst;
        } else if (c == ']' || c == '}') {
            --depth;
        }
    }
    return worst;
}

void convert(const nlohmann::ordered_json &j, Value *out) {
    using T = nlohmann::ordered_json::value_t;
    switch (j.type()) {
        case T::null:
        case T::discarded:
            out->type = Value::kNull;
            break;
        case T::boolean:
            out->type = Value::kBool;
            out->b = j.get<bool>();
            break;
        case T::number_integer:
        case T::number_unsigned:
        case T::number_float:
            out->type = Value::kNumber;
            out->num = j.get<double>();
            break;
        case T::string:
            out->type = Value::kString;
            out->str = j.get_ref<const std::string &>();
            break;
        case T::array:
            out->type = Value::kArray;
            out->arr.resize(j.size());
            for (size_t i = 0; i < j.size(); ++i) convert(j[i], &out->arr[i]);
            break;
        case T::object:
            out->type = Value::kObject;
            out->obj.reserve(j.size());
            for (const auto &kv : j.items()) {
                out->obj.emplace_back(kv.key(), Value());
                convert(kv.value(), &out->obj.back().second);
            }
            break;
        case T::binary:
            out->type = Value::kNull;
            break;
    }
}

}  // namespace

const Value *Value::get(const std::string &key) const {
    if (type != kObject) return nullptr;
    for (const auto &kv : obj)
        if (kv.first == key) return &kv.second;
    return nullptr;
}

Status parse(const char *text, size_t size, Value *out) {
    if (nesting(text, text + size) > kMaxDepth)
        return make_error(BH07_ERR_FORMAT, "JSON: nesting deeper than %d", kMaxDepth);
    nlohmann::ordered_json j;
    try {
        j = nlohmann::ordered_json::parse(text, text + size);
    } catch (const nlohmann::ordered_json::exception &e) {  // parse_error, out_of_range (1e999)
        return make_error(BH07_ERR_FORMAT, "JSON: %s", e.what());
    }
    Value v;
    convert(j, &v);
    *out = std::move(v);
    return Status::Ok();
}

}  // namespace bh07::json
