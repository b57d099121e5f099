// Model lifetime through the C API, with threads: sessions on several threads keep a shared
// model alive after its handle is freed, whichever thread lets go last (TSan runs this).
#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

#include "bh07.h"
#include "test_util.h"

namespace {
bh07_status control_step(bh07_session *s, const bh07_model_info &info, std::vector<float> *out) {
    std::vector<uint8_t> px(33 * 21 * 3, 77);
    for (uint32_t v = 0; v < info.n_views; ++v) {
        bh07_image img = {sizeof(bh07_image), v, 33, 21, 0, px.data()};
        if (bh07_status st = bh07_context_push_image(s, &img)) return st;
    }
    std::vector<float> state(info.state_dim, 0.1f);
    if (bh07_status st = bh07_context_push_state(s, state.data(), state.size())) return st;
    if (bh07_status st = bh07_forward_latents(s)) return st;
    out->assign(size_t(info.chunk_len) * info.action_dim, 0.0f);
    bh07_sample_params p;
    bh07_sample_params_init(&p);
    p.seed = 3;
    return bh07_sample_actions(s, &p, out->data(), out->size());
}
}  // namespace

TEST(ApiLifetime, SessionsOnThreadsOutliveTheModelHandle) {
    const std::string path = bh07::test::model_path("tiny.gguf");
    bh07_model *m = nullptr;
    ASSERT_EQ(bh07_model_load(path.c_str(), nullptr, &m), BH07_OK) << bh07_last_error();
    bh07_model_info info;
    info.struct_size = sizeof(info);
    ASSERT_EQ(bh07_model_get_info(m, &info), BH07_OK);
    std::vector<float> ref;
    {
        bh07_session *s = nullptr;
        ASSERT_EQ(bh07_session_create(m, nullptr, &s), BH07_OK);
        ASSERT_EQ(control_step(s, info, &ref), BH07_OK);
        bh07_session_free(s);
    }
    const int kThreads = 4;
    std::vector<bh07_session *> sessions(kThreads, nullptr);
    bh07_session_params sp;
    bh07_session_params_init(&sp);
    sp.n_threads = 2;
    for (auto &s : sessions) ASSERT_EQ(bh07_session_create(m, &sp, &s), BH07_OK);
    std::atomic<int> started{0}, ok{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t)
        threads.emplace_back([&, t] {
            started.fetch_add(1);
            while (started.load() < kThreads + 1) std::this_thread::yield();
            std::vector<float> out;
            for (int step = 0; step < 3; ++step)
                if (control_step(sessions[t], info, &out) == BH07_OK && out == ref) ok.fetch_add(1);
            bh07_session_free(sessions[t]);  // the last of these frees the model
        });
    while (started.load() < kThreads) std::this_thread::yield();
    bh07_model_free(m);  // while the sessions run
    started.fetch_add(1);
    for (auto &th : threads) th.join();
    EXPECT_EQ(ok.load(), 3 * kThreads);
}
