// The GGUF loader over a caller's buffer (bh07_model_load_from_memory), then, for models small
// enough to run quickly, one whole control step: any file that loads must also run, or fail
// with a status.
#include <cstdint>
#include <vector>

#include "bh07.h"
#include "fuzz_common.h"

namespace {
void control_step(bh07_model *m) {
    bh07_model_info info;
    info.struct_size = sizeof(info);
    if (bh07_model_get_info(m, &info) != BH07_OK) __builtin_trap();
    bh07_session_params sp;
    bh07_session_params_init(&sp);
    sp.n_threads = 1;
    bh07_plan_info plan;
    plan.struct_size = sizeof(plan);
    if (bh07_session_plan(m, &sp, &plan) != BH07_OK) return;
    // The planning call is what a real caller uses to refuse a costly model: so do we.
    if (plan.arena_bytes > (64u << 20) || plan.flops_image + plan.flops_forward > 200000000ull ||
        plan.flops_step > 50000000ull)
        return;
    bh07_session *s = nullptr;
    if (bh07_session_create(m, &sp, &s) != BH07_OK) return;
    std::vector<uint8_t> px(17 * 13 * 3, 90);
    for (uint32_t v = 0; v < info.n_views; ++v) {
        bh07_image img = {sizeof(bh07_image), v, 17, 13, 0, px.data()};
        bh07_context_push_image(s, &img);
    }
    std::vector<float> state(info.state_dim, 0.5f);
    bh07_context_push_state(s, state.data(), state.size());
    if (bh07_forward_latents(s) == BH07_OK) {
        std::vector<float> act(size_t(info.chunk_len) * info.action_dim);
        bh07_sample_params p;
        bh07_sample_params_init(&p);
        p.num_steps = 1;
        if (bh07_sample_actions(s, &p, act.data(), act.size()) == BH07_OK)
            for (float a : act)
                if (!(a == a) || a - a != 0) __builtin_trap();  // OK means finite
    }
    bh07_session_free(s);
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    bh07::fuzz::AlignedCopy copy(data, size);
    bh07_model *m = nullptr;
    bh07_status st = bh07_model_load_from_memory(copy.data, copy.size, nullptr, &m);
    if (st == BH07_OK) {
        control_step(m);
        bh07_model_free(m);
    } else if (bh07_last_error()[0] == 0) {
        __builtin_trap();  // every failure carries a message
    }
    return 0;
}
