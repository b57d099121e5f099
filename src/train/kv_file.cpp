#include "train/kv_file.h"

#include <fstream>

namespace bh07::train {

namespace {
std::string trim(const std::string &x) {
    const size_t a = x.find_first_not_of(" \t"), b = x.find_last_not_of(" \t\r");
    return a == std::string::npos ? std::string() : x.substr(a, b - a + 1);
}
}  // namespace

std::string split_kv(const std::string &text, std::string *key, std::string *value) {
    const size_t eq = text.find('=');
    if (eq == std::string::npos) return "'" + trim(text) + "' is not KEY=VALUE";
    *key = trim(text.substr(0, eq)), *value = trim(text.substr(eq + 1));
    if (key->empty()) return "'" + trim(text) + "' has no key";
    return "";
}

std::string read_kv_file(
    const std::string &path,
    const std::function<std::string(const std::string &, const std::string &)> &fn) {
    std::ifstream in(path);
    if (!in) return path + ": cannot open it";
    std::string line, key, value;
    for (int n = 1; std::getline(in, line); ++n) {
        const size_t hash = line.find('#');
        if (hash != std::string::npos) line.resize(hash);
        if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
        std::string err = split_kv(line, &key, &value);
        if (err.empty()) err = fn(key, value);
        if (!err.empty()) return path + ":" + std::to_string(n) + ": " + err;
    }
    return "";
}

}  // namespace bh07::train
