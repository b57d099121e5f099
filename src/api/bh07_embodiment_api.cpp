// The embodiment calls of bh07.h: the model's table, the pure mappings, and the session's native
// state and action calls.
#include <cmath>

#include "api/handles.h"
#include "core/finite.h"

using bh07::Embodiment;
using bh07::make_error;
using bh07::Status;
using bh07::api::fail;
using bh07::api::guarded;
using bh07::api::null_arg;

namespace {

Status embodiment_at(const bh07_model *model, uint32_t index, const Embodiment **out) {
    if (!model) return null_arg("model");
    const auto &list = model->impl->embodiments();
    if (index >= list.size())
        return make_error(BH07_ERR_INVALID_ARGUMENT, "embodiment index %u (the model has %zu)",
                          index, list.size());
    *out = &list[index];
    return Status::Ok();
}

// The shared checks of the three mappings: NULL, rows of in_width in and of out_width out.
Status check_rows(const float *in, size_t n_in, uint32_t in_width, const float *out, size_t n_out,
                  uint32_t out_width, const char *in_name, uint32_t *rows) {
    if (!in) return null_arg(in_name);
    if (!out) return null_arg("output");
    if (n_in == 0 || n_in % in_width != 0 || n_out % out_width != 0 ||
        n_in / in_width != n_out / out_width)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "%s has %zu values and the output %zu: expected the same number of rows "
                          "of %u and %u",
                          in_name, n_in, n_out, in_width, out_width);
    if (n_in / in_width > UINT32_MAX)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "%zu rows is too many", n_in / in_width);
    *rows = uint32_t(n_in / in_width);
    const size_t bad = bh07::first_non_finite(in, n_in);
    if (bad < n_in)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "%s[%zu] = %g is not finite", in_name, bad,
                          double(in[bad]));
    return Status::Ok();
}

// Every value a mapping gives is checked before any is written (out is untouched on failure):
// the mappings are pure and cheap, so they run twice.
template <class Value>
Status all_finite_first(size_t n, Value &&value) {
    for (size_t i = 0; i < n; ++i)
        if (!std::isfinite(value(i)))
            return make_error(BH07_ERR_NUMERIC, "mapped value %zu overflows to Inf", i);
    return Status::Ok();
}

}  // namespace

extern "C" {

uint32_t bh07_model_n_embodiments(const bh07_model *model) {
    return model ? uint32_t(model->impl->embodiments().size()) : 0;
}

bh07_status bh07_model_get_embodiment(const bh07_model *model, uint32_t index,
                                      bh07_embodiment_info *out_info) {
    return guarded(nullptr, [&]() -> Status {
        if (!out_info) return null_arg("out_info");
        const Embodiment *e = nullptr;
        BH07_TRY(embodiment_at(model, index, &e));
        bh07_embodiment_info info;
        std::memset(&info, 0, sizeof(info));
        info.struct_size = sizeof(info);
        info.name = e->name.c_str();
        info.state_dim = e->state.dim();
        info.action_dim = e->action.dim();
        info.state_slots = e->state.slot.data();
        info.action_slots = e->action.slot.data();
        info.state_modes = e->state.mode.data();
        info.action_modes = e->action.mode.data();
        info.state_lo = e->state.lo.data();
        info.state_hi = e->state.hi.data();
        info.action_lo = e->action.lo.data();
        info.action_hi = e->action.hi.data();
        return bh07::api::write_struct(info, BH07_EMBODIMENT_INFO_MIN_SIZE, "bh07_embodiment_info",
                                       out_info);
    });
}

bh07_status bh07_model_find_embodiment(const bh07_model *model, const char *name,
                                       uint32_t *out_index) {
    return guarded(nullptr, [&]() -> Status {
        if (!model) return null_arg("model");
        if (!name) return null_arg("name");
        if (!out_index) return null_arg("out_index");
        const int i = model->impl->find_embodiment(name);
        if (i < 0)
            return make_error(BH07_ERR_NOT_FOUND, "the model has no embodiment \"%.64s\"", name);
        *out_index = uint32_t(i);
        return Status::Ok();
    });
}

bh07_status bh07_embodiment_state_to_unified(const bh07_model *model, uint32_t index,
                                             const float *native, size_t n_native, float *unified,
                                             size_t n_unified) {
    return guarded(nullptr, [&]() -> Status {
        const Embodiment *e = nullptr;
        BH07_TRY(embodiment_at(model, index, &e));
        const uint32_t S = model->impl->hp().state_dim, n = e->state.dim();
        uint32_t rows = 0;
        BH07_TRY(check_rows(native, n_native, n, unified, n_unified, S, "native", &rows));
        if (rows != 1)
            return make_error(BH07_ERR_INVALID_ARGUMENT,
                              "a state is one row: %zu native values (%u expected)", n_native, n);
        BH07_TRY(all_finite_first(
            n, [&](size_t i) { return e->state.forward(uint32_t(i), native[i]); }));
        e->state_to_unified(native, unified, S);
        return Status::Ok();
    });
}

bh07_status bh07_embodiment_actions_to_unified(const bh07_model *model, uint32_t index,
                                               const float *native, size_t n_native, float *unified,
                                               size_t n_unified) {
    return guarded(nullptr, [&]() -> Status {
        const Embodiment *e = nullptr;
        BH07_TRY(embodiment_at(model, index, &e));
        const uint32_t A = model->impl->hp().action_dim, n = e->action.dim();
        uint32_t rows = 0;
        BH07_TRY(check_rows(native, n_native, n, unified, n_unified, A, "native", &rows));
        BH07_TRY(all_finite_first(
            n_native, [&](size_t i) { return e->action.forward(uint32_t(i % n), native[i]); }));
        e->actions_to_unified(native, rows, unified, A);
        return Status::Ok();
    });
}

bh07_status bh07_embodiment_actions_to_native(const bh07_model *model, uint32_t index,
                                              const float *unified, size_t n_unified, float *native,
                                              size_t n_native) {
    return guarded(nullptr, [&]() -> Status {
        const Embodiment *e = nullptr;
        BH07_TRY(embodiment_at(model, index, &e));
        const uint32_t A = model->impl->hp().action_dim, n = e->action.dim();
        uint32_t rows = 0;
        BH07_TRY(check_rows(unified, n_unified, A, native, n_native, n, "unified", &rows));
        BH07_TRY(all_finite_first(n_native, [&](size_t i) {
            return e->action.inverse(uint32_t(i % n), unified[(i / n) * A + e->action.slot[i % n]]);
        }));
        e->actions_to_native(unified, rows, A, native);
        return Status::Ok();
    });
}

bh07_status bh07_session_set_embodiment(bh07_session *session, const char *name) {
    BH07_SESSION_CALL(session, s_->impl->set_embodiment(name));
}

bh07_status bh07_context_push_native_state(bh07_session *session, const float *state, size_t n) {
    BH07_SESSION_CALL(session, s_->impl->push_native_state(state, n));
}

bh07_status bh07_sample_native_actions(bh07_session *session, const bh07_sample_params *params,
                                       float *out_actions, size_t n) {
    BH07_SESSION_CALL(session, [&]() -> Status {
        bh07_sample_params p;
        bh07_sample_params_init(&p);
        if (params)
            BH07_TRY(bh07::api::read_struct(params, BH07_SAMPLE_PARAMS_MIN_SIZE,
                                            "bh07_sample_params", &p));
        return s_->impl->sample_native_actions(p.num_steps, p.seed, p.noise, p.prefix, p.prefix_len,
                                               out_actions, n);
    }());
}

}  // extern "C"
