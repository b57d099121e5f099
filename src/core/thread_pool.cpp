#include "core/thread_pool.h"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif
#if defined(__linux__)
#include <sched.h>
#endif

namespace bh07 {

namespace {
inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
    _mm_pause();
#elif defined(__aarch64__)
    asm volatile("yield");
#endif
}
}  // namespace

int ThreadPool::usable_cores() {
#if defined(__linux__)
    cpu_set_t set;
    if (sched_getaffinity(0, sizeof(set), &set) == 0 && CPU_COUNT(&set) > 0) return CPU_COUNT(&set);
#endif
    const unsigned n = std::thread::hardware_concurrency();
    return n > 0 ? int(n) : 1;
}

ThreadPool::ThreadPool(int n_threads)
    : n_threads_(n_threads < 1 ? 1 : n_threads),
      spin_(n_threads_ <= usable_cores() ? kSpin : std::chrono::microseconds(0)) {
    workers_.reserve(size_t(n_threads_ - 1));
    for (int i = 1; i < n_threads_; ++i) workers_.emplace_back([this, i] { worker(i); });
}

ThreadPool::~ThreadPool() {
    {
        std::lock_guard<std::mutex> lk(mu_);
        stop_ = true;
        generation_.fetch_add(1, std::memory_order_release);
    }
    start_cv_.notify_all();
    for (auto &t : workers_) t.join();
}

template <class Done>
bool ThreadPool::spin_until(Done done) const {
    if (done()) return true;
    if (spin_.count() == 0) return false;
    const auto end = std::chrono::steady_clock::now() + spin_;
    for (;;) {
        for (int i = 0; i < 64; ++i) {
            if (done()) return true;
            cpu_relax();
        }
        if (std::chrono::steady_clock::now() >= end) return done();
    }
}

void ThreadPool::run_share(int thread) {
    if (every_thread_) return fn_(ctx_, thread, thread);
    // Relaxed: fn_, ctx_ and n_tasks_ were published with the generation; a claim only needs
    // each task number handed out once.
    for (int t; (t = next_.fetch_add(1, std::memory_order_relaxed)) < n_tasks_;)
        fn_(ctx_, t, thread);
}

void ThreadPool::run(int n_tasks, TaskFn fn, void *ctx) {
    if (n_tasks <= 0) return;
    if (n_threads_ == 1 || n_tasks == 1) {
        for (int t = 0; t < n_tasks; ++t) fn(ctx, t, 0);
        return;
    }
    start(n_tasks, fn, ctx, false);
}

void ThreadPool::run_on_every_thread(TaskFn fn, void *ctx) {
    if (n_threads_ == 1) return fn(ctx, 0, 0);
    start(n_threads_, fn, ctx, true);
}

void ThreadPool::start(int n_tasks, TaskFn fn, void *ctx, bool every_thread) {
    bool wake;
    {
        std::lock_guard<std::mutex> lk(mu_);
        fn_ = fn;
        ctx_ = ctx;
        n_tasks_ = n_tasks;
        every_thread_ = every_thread;
        next_.store(0, std::memory_order_relaxed);
        pending_.store(n_threads_ - 1, std::memory_order_relaxed);
        generation_.fetch_add(1, std::memory_order_release);
        wake = sleepers_ > 0;
    }
    if (wake) start_cv_.notify_all();
    run_share(0);
    auto finished = [this] { return pending_.load(std::memory_order_acquire) == 0; };
    if (spin_until(finished)) return;
    std::unique_lock<std::mutex> lk(mu_);
    done_cv_.wait(lk, finished);
}

void ThreadPool::worker(int index) {
    uint64_t seen = 0;
    auto published = [&] { return generation_.load(std::memory_order_acquire) != seen; };
    for (;;) {
        if (!spin_until(published)) {
            std::unique_lock<std::mutex> lk(mu_);
            ++sleepers_;
            start_cv_.wait(lk, published);
            --sleepers_;
        }
        seen = generation_.load(std::memory_order_acquire);
        if (stop_) return;
        run_share(index);
        if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
            std::lock_guard<std::mutex> lk(mu_);  // the caller checks pending_ under mu_ to sleep
            done_cv_.notify_one();
        }
    }
}

}  // namespace bh07
