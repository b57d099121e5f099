// A small JSON reader for config.json and safetensors headers (the converter's only parser).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "base/status.h"

namespace bh07::json {

struct Value {
    enum Type { kNull, kBool, kNumber, kString, kArray, kObject } type = kNull;
    bool b = false;
    double num = 0;
    std::string str;
    std::vector<Value> arr;
    std::vector<std::pair<std::string, Value>> obj;

    const Value *get(const std::string &key) const;  // nullptr if absent or not an object
    bool is_number() const { return type == kNumber; }
};

Status parse(const char *text, size_t size, Value *out);
// A whole file as text (IO naming the path; FORMAT when it is over max_bytes).
Status read_file(const std::string &path, size_t max_bytes, std::string *out);
// read_file, then parse.
Status parse_file(const std::string &path, size_t max_bytes, Value *out);

}  // namespace bh07::json
