// A fixed pool of worker threads with static work partitioning.
//
// run(n_tasks, fn) calls fn(task, thread) for every task in [0, n_tasks); task t always runs on
// thread t % size(). Callers make every task write its own outputs, so results never depend on
// the number of threads. The calling thread is thread 0. run() allocates nothing.
#pragma once

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

namespace bh07 {

class ThreadPool {
  public:
    explicit ThreadPool(int n_threads);
    ~ThreadPool();
    ThreadPool(const ThreadPool &) = delete;
    ThreadPool &operator=(const ThreadPool &) = delete;

    int size() const { return n_threads_; }

    using TaskFn = void (*)(void *ctx, int task, int thread);
    void run(int n_tasks, TaskFn fn, void *ctx);

    // Convenience over run() for a lambda taking (task, thread); no allocation.
    template <class F>
    void parallel_for(int n_tasks, F &&f) {
        if (n_tasks <= 0) return;
        auto tramp = [](void *ctx, int task, int thread) {
            (*static_cast<F *>(ctx))(task, thread);
        };
        run(n_tasks, tramp, &f);
    }

  private:
    void worker(int index);
    void run_share(int thread);

    int n_threads_;
    std::vector<std::thread> workers_;
    std::mutex mu_;
    std::condition_variable start_cv_, done_cv_;
    uint64_t generation_ = 0;
    int pending_ = 0;
    bool stop_ = false;
    TaskFn fn_ = nullptr;
    void *ctx_ = nullptr;
    int n_tasks_ = 0;
};

}  // namespace bh07
