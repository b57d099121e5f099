// The asynchronous chunker's C calls (bh07.h), over session/chunker.h.
#include "api/handles.h"
#include "session/chunker.h"

using bh07::Status;
using bh07::api::fail;
using bh07::api::guarded;
using bh07::api::null_arg;

struct bh07_chunker {
    std::unique_ptr<bh07::Chunker> impl;
};

extern "C" {

void bh07_chunker_params_init(bh07_chunker_params *params) {
    if (!params) return;
    std::memset(params, 0, sizeof(*params));
    params->struct_size = sizeof(*params);
}

bh07_status bh07_chunker_create(bh07_session *session, const bh07_chunker_params *params,
                                bh07_chunker **out_chunker) {
    return guarded(session, [&]() -> Status {
        if (!session) return null_arg("session");
        if (!params) return null_arg("params");
        if (!out_chunker) return null_arg("out_chunker");
        bh07_chunker_params p;
        bh07_chunker_params_init(&p);
        BH07_TRY(bh07::api::read_struct(params, BH07_CHUNKER_PARAMS_MIN_SIZE, "bh07_chunker_params",
                                        &p));
        if (p.native > 1 || p.prefix_mode > BH07_PREFIX_STITCH)
            return bh07::make_error(BH07_ERR_INVALID_ARGUMENT,
                                    "native %u (0 or 1), prefix_mode %u (0 .. 2)", p.native,
                                    p.prefix_mode);
        bh07::ChunkerConfig c;
        c.handle = session;
        c.period_ns = p.control_period_ns;
        c.threshold = p.refill_threshold;
        c.max_delay = p.max_delay;
        c.window = p.latency_window;
        c.num_steps = p.num_steps;
        c.seed = p.seed;
        c.native = p.native == 1;
        c.prefix_mode = p.prefix_mode;
        c.observe = p.observe;
        c.observe_user = p.observe_user_data;
        c.clock = p.clock;
        c.clock_user = p.clock_user_data;
        c.on_chunk = p.on_chunk;
        c.on_chunk_user = p.on_chunk_user_data;
        std::unique_ptr<bh07_chunker> ch(new bh07_chunker());
        BH07_TRY(bh07::Chunker::create(*session->impl, c, &ch->impl));
        *out_chunker = ch.release();
        return Status::Ok();
    });
}

void bh07_chunker_free(bh07_chunker *chunker) {
    delete chunker;  // ~Chunker joins its thread
}

bh07_status bh07_chunker_pop(bh07_chunker *chunker, float *action, size_t n, uint32_t *out_flags) {
    // No guarded(): pop throws nothing and must stay free of anything but its own work.
    if (!chunker) return fail(null_arg("chunker"));
    const Status st = chunker->impl->pop(action, n, out_flags);
    return st.ok() ? BH07_OK : fail(st);
}

bh07_status bh07_chunker_step(bh07_chunker *chunker, int *out_ran) {
    return guarded(nullptr, [&]() -> Status {
        if (!chunker) return null_arg("chunker");
        return chunker->impl->step(out_ran);
    });
}

bh07_status bh07_chunker_start(bh07_chunker *chunker) {
    return guarded(nullptr, [&]() -> Status {
        if (!chunker) return null_arg("chunker");
        return chunker->impl->start();
    });
}

void bh07_chunker_stop(bh07_chunker *chunker) {
    if (chunker) chunker->impl->stop();
}

bh07_status bh07_chunker_get_stats(const bh07_chunker *chunker, bh07_chunker_stats *out_stats) {
    return guarded(nullptr, [&]() -> Status {
        if (!chunker) return null_arg("chunker");
        if (!out_stats) return null_arg("out_stats");
        bh07_chunker_stats st;
        chunker->impl->stats(&st);
        return bh07::api::write_struct(st, BH07_CHUNKER_STATS_MIN_SIZE, "bh07_chunker_stats",
                                       out_stats);
    });
}

}  // extern "C"
