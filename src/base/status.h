// Status: the one error type inside bh07. It carries a bh07_status code and a fixed-size message,
// so reporting an error never allocates (errors can happen inside the control loop).
#pragma once

#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <initializer_list>

#include "bh07.h"

namespace bh07 {

struct Status {
    bh07_status code = BH07_OK;
    char message[256] = {0};

    bool ok() const { return code == BH07_OK; }
    static Status Ok() { return Status(); }
};

#if defined(__GNUC__)
__attribute__((format(printf, 2, 3)))
#endif
inline Status
make_error(bh07_status code, const char *fmt, ...) {
    Status s;
    s.code = code;
    va_list ap;
    va_start(ap, fmt);
    std::vsnprintf(s.message, sizeof(s.message), fmt, ap);
    va_end(ap);
    return s;
}

// Prepends context ("loading tensor x: ") to an error, keeping its code; cuts what does not fit.
inline Status with_context(const Status &inner, const char *context) {
    if (inner.ok()) return inner;
    Status s;
    s.code = inner.code;
    size_t cap = sizeof(s.message) - 1, n = 0;
    for (const char *part : {context, ": ", static_cast<const char *>(inner.message)})
        for (const char *c = part; *c && n < cap; ++c) s.message[n++] = *c;
    s.message[n] = 0;
    return s;
}

}  // namespace bh07

#define BH07_TRY(expr)               \
    do {                             \
        ::bh07::Status _st = (expr); \
        if (!_st.ok()) return _st;   \
    } while (0)
