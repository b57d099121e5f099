// The C handles behind bh07.h and the plumbing every C call shares: status and message, and a
// catch-all so that no exception ever crosses into C.
#pragma once

#include <atomic>
#include <cstring>
#include <memory>
#include <new>

#include "api/struct_io.h"
#include "base/status.h"
#include "bh07.h"
#include "model/model.h"
#include "session/session.h"

// The model lives while its handle or any session made from it does: bh07_model_free drops the
// caller's reference and the last bh07_session_free drops the last one.
struct bh07_model {
    std::unique_ptr<bh07::Model> impl;
    bh07_log_fn log = nullptr;
    void *log_user_data = nullptr;
    std::atomic<uint32_t> refs{1};
};

namespace bh07::api {

inline void release(bh07_model *m) {
    if (m && m->refs.fetch_sub(1, std::memory_order_acq_rel) == 1) delete m;
}

}  // namespace bh07::api

struct bh07_session {
    bh07_model *owner = nullptr;  // holds one reference
    std::unique_ptr<bh07::Session> impl;
    char last_error[256] = {0};
    ~bh07_session() {
        impl.reset();  // uses the model: gone before the model may be
        bh07::api::release(owner);
    }
};

namespace bh07::api {

// bh07_last_error's text: one per thread, for the whole library.
inline thread_local char t_last_error[256] = {0};

// Records a failure (the thread's message, and the session's when there is one).
inline bh07_status fail(const Status &st, char *session_error = nullptr) {
    std::memcpy(t_last_error, st.message, sizeof(t_last_error));
    t_last_error[sizeof(t_last_error) - 1] = 0;
    if (session_error) std::memcpy(session_error, t_last_error, sizeof(t_last_error));
    return st.code;
}
inline bh07_status fail(const Status &st, bh07_session *s) {
    return fail(st, s ? s->last_error : nullptr);
}

// Runs f, turning its Status into a bh07_status and any escaping exception into one.
template <class F>
bh07_status guarded(char *session_error, F &&f) {
    try {
        const Status st = f();
        return st.ok() ? BH07_OK : fail(st, session_error);
    } catch (const std::bad_alloc &) {
        return fail(make_error(BH07_ERR_OUT_OF_MEMORY, "out of memory"), session_error);
    } catch (const std::exception &e) {
        return fail(make_error(BH07_ERR_INTERNAL, "internal error: %s", e.what()), session_error);
    } catch (...) {
        return fail(make_error(BH07_ERR_INTERNAL, "internal error"), session_error);
    }
}
template <class F>
bh07_status guarded(bh07_session *s, F &&f) {
    return guarded(s ? s->last_error : nullptr, std::forward<F>(f));
}
template <class F>
bh07_status guarded(std::nullptr_t, F &&f) {
    return guarded(static_cast<char *>(nullptr), std::forward<F>(f));
}

inline Status null_arg(const char *what) {
    return make_error(BH07_ERR_INVALID_ARGUMENT, "%s is NULL", what);
}

}  // namespace bh07::api

// A session call: NULL session refused, errors recorded on the session too.
#define BH07_SESSION_CALL(session, expr)                                             \
    do {                                                                             \
        if (!(session)) return ::bh07::api::fail(::bh07::api::null_arg("session"));  \
        bh07_session *s_ = (session);                                                \
        return ::bh07::api::guarded(s_, [&]() -> ::bh07::Status { return (expr); }); \
    } while (0)
