#include "tools/json.h"

#include <cstdlib>
#include <cstring>

namespace bh07::json {

const Value *Value::get(const std::string &key) const {
    if (type != kObject) return nullptr;
    for (const auto &kv : obj)
        if (kv.first == key) return &kv.second;
    return nullptr;
}

namespace {

struct Parser {
    const char *p, *end, *begin;
    int depth = 0;

    Status err(const char *what) {
        return make_error(BH07_ERR_FORMAT, "JSON: %s at byte %zu", what, size_t(p - begin));
    }
    void ws() {
        while (p < end && (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')) ++p;
    }
    bool lit(const char *s) {
        size_t n = std::strlen(s);
        if (size_t(end - p) < n || std::memcmp(p, s, n) != 0) return false;
        p += n;
        return true;
    }
    static void utf8(std::string &o, unsigned cp) {
        if (cp < 0x80)
            o += char(cp);
        else if (cp < 0x800) {
            o += char(0xC0 | (cp >> 6));
            o += char(0x80 | (cp & 0x3F));
        } else if (cp < 0x10000) {
            o += char(0xE0 | (cp >> 12));
            o += char(0x80 | ((cp >> 6) & 0x3F));
            o += char(0x80 | (cp & 0x3F));
        } else {
            o += char(0xF0 | (cp >> 18));
            o += char(0x80 | ((cp >> 12) & 0x3F));
            o += char(0x80 | ((cp >> 6) & 0x3F));
            o += char(0x80 | (cp & 0x3F));
        }
    }
    Status hex4(unsigned *cp) {
        if (end - p < 4) return err("short \\u escape");
        unsigned v = 0;
        for (int i = 0; i < 4; ++i) {
            char c = *p++;
            v <<= 4;
            if (c >= '0' && c <= '9')
                v |= unsigned(c - '0');
            else if (c >= 'a' && c <= 'f')
                v |= unsigned(c - 'a' + 10);
            else if (c >= 'A' && c <= 'F')
                v |= unsigned(c - 'A' + 10);
            else
                return err("bad \\u escape");
        }
        *cp = v;
        return Status::Ok();
    }
    Status string(std::string *o) {
        ++p;  // opening quote
        while (p < end && *p != '"') {
            char c = *p++;
            if (c != '\\') {
                *o += c;
                continue;
            }
            if (p >= end) return err("unterminated escape");
            char e = *p++;
            switch (e) {
                case '"':
                    *o += '"';
                    break;
                case '\\':
                    *o += '\\';
                    break;
                case '/':
                    *o += '/';
                    break;
                case 'b':
                    *o += '\b';
                    break;
                case 'f':
                    *o += '\f';
                    break;
                case 'n':
                    *o += '\n';
                    break;
                case 'r':
                    *o += '\r';
                    break;
                case 't':
                    *o += '\t';
                    break;
                case 'u': {
                    unsigned cp = 0;
                    BH07_TRY(hex4(&cp));
                    if (cp >= 0xD800 && cp < 0xDC00 && end - p >= 6 && p[0] == '\\' &&
                        p[1] == 'u') {
                        p += 2;
                        unsigned lo = 0;
                        BH07_TRY(hex4(&lo));
                        cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
                    }
                    utf8(*o, cp);
                    break;
                }
                default:
                    return err("bad escape");
            }
        }
        if (p >= end) return err("unterminated string");
        ++p;
        return Status::Ok();
    }
    Status value(Value *v) {
        if (++depth > 64) return err("nesting too deep");
        ws();
        if (p >= end) return err("unexpected end");
        Status st;
        if (*p == '{') {
            v->type = Value::kObject;
            ++p;
            ws();
            if (p < end && *p == '}') {
                ++p;
                --depth;
                return st;
            }
            for (;;) {
                ws();
                if (p >= end || *p != '"') return err("expected a key");
                std::string key;
                BH07_TRY(string(&key));
                ws();
                if (p >= end || *p != ':') return err("expected ':'");
                ++p;
                Value child;
                BH07_TRY(value(&child));
                v->obj.emplace_back(std::move(key), std::move(child));
                ws();
                if (p < end && *p == ',') {
                    ++p;
                    continue;
                }
                if (p < end && *p == '}') {
                    ++p;
                    break;
                }
                return err("expected ',' or '}'");
            }
        } else if (*p == '[') {
            v->type = Value::kArray;
            ++p;
            ws();
            if (p < end && *p == ']') {
                ++p;
                --depth;
                return st;
            }
            for (;;) {
                Value child;
                BH07_TRY(value(&child));
                v->arr.push_back(std::move(child));
                ws();
                if (p < end && *p == ',') {
                    ++p;
                    continue;
                }
                if (p < end && *p == ']') {
                    ++p;
                    break;
                }
                return err("expected ',' or ']'");
            }
        } else if (*p == '"') {
            v->type = Value::kString;
            BH07_TRY(string(&v->str));
        } else if (lit("true")) {
            v->type = Value::kBool;
            v->b = true;
        } else if (lit("false")) {
            v->type = Value::kBool;
            v->b = false;
        } else if (lit("null")) {
            v->type = Value::kNull;
        } else {
            std::string num;
            while (p < end && (std::strchr("+-.eE", *p) || (*p >= '0' && *p <= '9'))) num += *p++;
            if (num.empty()) return err("unexpected character");
            char *e = nullptr;
            v->num = std::strtod(num.c_str(), &e);
            if (e != num.c_str() + num.size()) return err("bad number");
            v->type = Value::kNumber;
        }
        --depth;
        return st;
    }
};

}  // namespace

Status parse(const char *text, size_t size, Value *out) {
    Parser ps{text, text + size, text};
    Value v;
    BH07_TRY(ps.value(&v));
    ps.ws();
    if (ps.p != ps.end) return ps.err("trailing characters");
    *out = std::move(v);
    return Status::Ok();
}

}  // namespace bh07::json
