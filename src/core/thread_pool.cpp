#include "core/thread_pool.h"

namespace bh07 {

ThreadPool::ThreadPool(int n_threads) : n_threads_(n_threads < 1 ? 1 : n_threads) {
    workers_.reserve(size_t(n_threads_ - 1));
    for (int i = 1; i < n_threads_; ++i) workers_.emplace_back([this, i] { worker(i); });
}

ThreadPool::~ThreadPool() {
    {
        std::lock_guard<std::mutex> lk(mu_);
        stop_ = true;
        ++generation_;
    }
    start_cv_.notify_all();
    for (auto &t : workers_) t.join();
}

void ThreadPool::run_share(int thread) {
    for (int t = thread; t < n_tasks_; t += n_threads_) fn_(ctx_, t, thread);
}

void ThreadPool::run(int n_tasks, TaskFn fn, void *ctx) {
    if (n_tasks <= 0) return;
    if (n_threads_ == 1 || n_tasks == 1) {
        for (int t = 0; t < n_tasks; ++t) fn(ctx, t, 0);
        return;
    }
    {
        std::lock_guard<std::mutex> lk(mu_);
        fn_ = fn;
        ctx_ = ctx;
        n_tasks_ = n_tasks;
        pending_ = n_threads_ - 1;
        ++generation_;
    }
    start_cv_.notify_all();
    run_share(0);
    std::unique_lock<std::mutex> lk(mu_);
    done_cv_.wait(lk, [this] { return pending_ == 0; });
}

void ThreadPool::worker(int index) {
    uint64_t seen = 0;
    for (;;) {
        {
            std::unique_lock<std::mutex> lk(mu_);
            start_cv_.wait(lk, [&] { return generation_ != seen; });
            seen = generation_;
            if (stop_) return;
        }
        run_share(index);
        bool last;
        {
            std::lock_guard<std::mutex> lk(mu_);
            last = --pending_ == 0;
        }
        if (last) done_cv_.notify_one();
    }
}

}  // namespace bh07
