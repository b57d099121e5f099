// The C ABI: argument checks, status/message plumbing, and a catch-all so that no exception ever
// crosses into C. Everything else is delegated to the session and model layers.
#include <cstring>
#include <new>

#include "base/status.h"
#include "bh07.h"
#include "model/model.h"
#include "session/session.h"

#ifndef BH07_VERSION_STRING
#define BH07_VERSION_STRING "0.0.0"
#endif

struct bh07_model {
    std::unique_ptr<bh07::Model> impl;
    bh07_log_fn log = nullptr;
    void *log_user_data = nullptr;
};

struct bh07_session {
    std::unique_ptr<bh07::Session> impl;
    char last_error[256] = {0};
};

namespace {

thread_local char t_last_error[256] = {0};

bh07_status fail(const bh07::Status &st, bh07_session *s = nullptr) {
    std::memcpy(t_last_error, st.message, sizeof(t_last_error));
    t_last_error[sizeof(t_last_error) - 1] = 0;
    if (s) std::memcpy(s->last_error, t_last_error, sizeof(s->last_error));
    return st.code;
}

bh07_status finish(const bh07::Status &st, bh07_session *s) {
    return st.ok() ? BH07_OK : fail(st, s);
}

// Runs f, turning any escaping exception into a status.
template <class F>
bh07_status guarded(bh07_session *s, F &&f) {
    try {
        return finish(f(), s);
    } catch (const std::bad_alloc &) {
        return fail(bh07::make_error(BH07_ERR_OUT_OF_MEMORY, "out of memory"), s);
    } catch (const std::exception &e) {
        return fail(bh07::make_error(BH07_ERR_INTERNAL, "internal error: %s", e.what()), s);
    } catch (...) {
        return fail(bh07::make_error(BH07_ERR_INTERNAL, "internal error"), s);
    }
}

bh07::Status null_arg(const char *what) {
    return bh07::make_error(BH07_ERR_INVALID_ARGUMENT, "%s is NULL", what);
}

void log_to(const bh07_model *m, bh07_log_level level, const char *msg) {
    if (m && m->log) m->log(level, msg, m->log_user_data);
}

}  // namespace

extern "C" {

uint32_t bh07_abi_version(void) {
    return BH07_ABI_VERSION;
}
const char *bh07_version_string(void) {
    return BH07_VERSION_STRING;
}

const char *bh07_status_string(bh07_status status) {
    switch (status) {
        case BH07_OK:
            return "ok";
        case BH07_ERR_INVALID_ARGUMENT:
            return "invalid argument";
        case BH07_ERR_IO:
            return "i/o error";
        case BH07_ERR_FORMAT:
            return "bad model file";
        case BH07_ERR_UNSUPPORTED:
            return "unsupported";
        case BH07_ERR_OUT_OF_MEMORY:
            return "out of memory";
        case BH07_ERR_CAPACITY:
            return "capacity exceeded";
        case BH07_ERR_STATE:
            return "call out of order";
        case BH07_ERR_INTERNAL:
            return "internal error";
    }
    return "unknown status";
}

const char *bh07_last_error(void) {
    return t_last_error;
}

void bh07_model_params_init(bh07_model_params *params) {
    if (!params) return;
    std::memset(params, 0, sizeof(*params));
    params->struct_size = sizeof(*params);
    params->use_mmap = 1;
}

bh07_status bh07_model_load(const char *path, const bh07_model_params *params,
                            bh07_model **out_model) {
    return guarded(nullptr, [&]() -> bh07::Status {
        if (!path) return null_arg("path");
        if (!out_model) return null_arg("out_model");
        bh07_model_params p;
        bh07_model_params_init(&p);
        if (params) {
            if (params->struct_size < sizeof(uint32_t) * 2 || params->struct_size > sizeof(p))
                return bh07::make_error(
                    BH07_ERR_INVALID_ARGUMENT,
                    "bh07_model_params.struct_size %u: use bh07_model_params_init",
                    params->struct_size);
            std::memcpy(&p, params, params->struct_size);
        }
        std::unique_ptr<bh07_model> m(new bh07_model());
        m->log = p.log;
        m->log_user_data = p.log_user_data;
        bh07::Status st = bh07::Model::load(path, p.use_mmap != 0, &m->impl);
        if (!st.ok()) {
            log_to(m.get(), BH07_LOG_ERROR, st.message);
            return st;
        }
        char msg[256];
        std::snprintf(msg, sizeof(msg), "loaded '%s': %llu parameters, %llu weight bytes", path,
                      (unsigned long long)m->impl->n_params(),
                      (unsigned long long)m->impl->weights_bytes());
        log_to(m.get(), BH07_LOG_INFO, msg);
        *out_model = m.release();
        return bh07::Status::Ok();
    });
}

void bh07_model_free(bh07_model *model) {
    delete model;
}

bh07_status bh07_model_get_info(const bh07_model *model, bh07_model_info *out_info) {
    return guarded(nullptr, [&]() -> bh07::Status {
        if (!model) return null_arg("model");
        if (!out_info) return null_arg("out_info");
        const uint32_t min_size = offsetof(bh07_model_info, n_params) + sizeof(uint64_t);
        if (out_info->struct_size < min_size)
            return bh07::make_error(BH07_ERR_INVALID_ARGUMENT,
                                    "bh07_model_info.struct_size %u < %u: set it to sizeof",
                                    out_info->struct_size, min_size);
        const bh07::HParams &hp = model->impl->hp();
        bh07_model_info info;
        std::memset(&info, 0, sizeof(info));
        info.struct_size =
            out_info->struct_size < sizeof(info) ? out_info->struct_size : uint32_t(sizeof(info));
        info.action_dim = hp.action_dim;
        info.state_dim = hp.state_dim;
        info.chunk_len = hp.chunk_len;
        info.n_latents = hp.n_latents;
        info.latent_dim = hp.llm.und_dim;
        info.n_views = hp.n_views;
        info.n_frames = hp.n_frames;
        info.image_size = hp.vit.image_size;
        info.default_steps = hp.default_steps;
        info.n_layers = hp.llm.n_layers;
        info.has_tokenizer = 0;
        info.n_params = model->impl->n_params();
        info.vocab_size = hp.llm.vocab_size;
        info.max_text_tokens = hp.max_text_tokens;
        std::memcpy(out_info, &info, info.struct_size);
        return bh07::Status::Ok();
    });
}

void bh07_session_params_init(bh07_session_params *params) {
    if (!params) return;
    std::memset(params, 0, sizeof(*params));
    params->struct_size = sizeof(*params);
}

bh07_status bh07_session_create(const bh07_model *model, const bh07_session_params *params,
                                bh07_session **out_session) {
    return guarded(nullptr, [&]() -> bh07::Status {
        if (!model) return null_arg("model");
        if (!out_session) return null_arg("out_session");
        bh07_session_params p;
        bh07_session_params_init(&p);
        if (params) {
            if (params->struct_size < sizeof(uint32_t) || params->struct_size > sizeof(p))
                return bh07::make_error(
                    BH07_ERR_INVALID_ARGUMENT,
                    "bh07_session_params.struct_size %u: use bh07_session_params_init",
                    params->struct_size);
            std::memcpy(&p, params, params->struct_size);
        }
        std::unique_ptr<bh07_session> s(new bh07_session());
        BH07_TRY(bh07::Session::create(*model->impl, p.n_threads, p.max_text_tokens, &s->impl));
        char msg[160];
        std::snprintf(msg, sizeof(msg), "session: %d threads, arena %zu bytes",
                      s->impl->n_threads(), s->impl->arena_bytes());
        log_to(model, BH07_LOG_INFO, msg);
        *out_session = s.release();
        return bh07::Status::Ok();
    });
}

void bh07_session_free(bh07_session *session) {
    delete session;
}

const char *bh07_session_last_error(const bh07_session *session) {
    return session ? session->last_error : "";
}

bh07_status bh07_session_get_memory(const bh07_session *session, bh07_memory_info *out_info) {
    return guarded(nullptr, [&]() -> bh07::Status {
        if (!session) return null_arg("session");
        if (!out_info) return null_arg("out_info");
        if (out_info->struct_size < sizeof(bh07_memory_info))
            return bh07::make_error(BH07_ERR_INVALID_ARGUMENT,
                                    "bh07_memory_info.struct_size %u: set it to sizeof",
                                    out_info->struct_size);
        out_info->struct_size = sizeof(bh07_memory_info);
        out_info->arena_bytes = session->impl->arena_bytes();
        out_info->weights_bytes = session->impl->model().weights_bytes();
        return bh07::Status::Ok();
    });
}

#define BH07_SESSION_CALL(session, expr)                              \
    do {                                                              \
        if (!(session)) return fail(null_arg("session"));             \
        bh07_session *s_ = (session);                                 \
        return guarded(s_, [&]() -> bh07::Status { return (expr); }); \
    } while (0)

bh07_status bh07_context_reset(bh07_session *session) {
    BH07_SESSION_CALL(session, s_->impl->reset());
}

bh07_status bh07_context_push_tokens(bh07_session *session, const int32_t *ids, size_t n_ids) {
    BH07_SESSION_CALL(session, s_->impl->push_tokens(ids, n_ids));
}

bh07_status bh07_context_push_text(bh07_session *session, const char *utf8) {
    BH07_SESSION_CALL(session, utf8 == nullptr ? null_arg("utf8")
                                               : bh07::make_error(BH07_ERR_UNSUPPORTED,
                                                                  "this model has no tokenizer: "
                                                                  "use bh07_context_push_tokens"));
}

bh07_status bh07_context_push_image(bh07_session *session, const bh07_image *image) {
    BH07_SESSION_CALL(session, [&]() -> bh07::Status {
        if (!image) return null_arg("image");
        if (image->struct_size < sizeof(bh07_image))
            return bh07::make_error(BH07_ERR_INVALID_ARGUMENT,
                                    "bh07_image.struct_size %u: set it to sizeof(bh07_image)",
                                    image->struct_size);
        return s_->impl->push_image(image->view, image->width, image->height, image->stride_bytes,
                                    image->rgb);
    }());
}

bh07_status bh07_context_push_state(bh07_session *session, const float *state, size_t n) {
    BH07_SESSION_CALL(session, s_->impl->push_state(state, n));
}

bh07_status bh07_forward_latents(bh07_session *session) {
    BH07_SESSION_CALL(session, s_->impl->forward_latents());
}

bh07_status bh07_get_latents(const bh07_session *session, float *out, size_t n) {
    // The session's error text is per-session state: a const call still records it.
    BH07_SESSION_CALL(const_cast<bh07_session *>(session), s_->impl->get_latents(out, n));
}

void bh07_sample_params_init(bh07_sample_params *params) {
    if (!params) return;
    std::memset(params, 0, sizeof(*params));
    params->struct_size = sizeof(*params);
}

bh07_status bh07_sample_actions(bh07_session *session, const bh07_sample_params *params,
                                float *out_actions, size_t n) {
    BH07_SESSION_CALL(session, [&]() -> bh07::Status {
        bh07_sample_params p;
        bh07_sample_params_init(&p);
        if (params) {
            if (params->struct_size < sizeof(bh07_sample_params))
                return bh07::make_error(
                    BH07_ERR_INVALID_ARGUMENT,
                    "bh07_sample_params.struct_size %u: use bh07_sample_params_init",
                    params->struct_size);
            p = *params;
        }
        return s_->impl->sample_actions(p.num_steps, p.seed, p.noise, p.prefix, p.prefix_len,
                                        out_actions, n);
    }());
}

}  // extern "C"
