// KEY = VALUE files, the trainer CLI's one configuration format (bh07-train --config, the
// dataset mapping): one pair per line, '#' starts a comment, blank lines are skipped, spaces
// around the key and the value are trimmed.
#pragma once

#include <functional>
#include <string>

namespace bh07::train {

// Calls fn(key, value) for each pair of the file in order; fn returns "" or what is wrong.
// Returns "" or "PATH:LINE: what is wrong" (a line without '=', an empty key, fn's message).
std::string read_kv_file(
    const std::string &path,
    const std::function<std::string(const std::string &, const std::string &)> &fn);
// One "KEY=VALUE" string (a --set argument): "" or what is wrong.
std::string split_kv(const std::string &text, std::string *key, std::string *value);

}  // namespace bh07::train
