// A fixed pool of worker threads that share each region's tasks as they come free.
//
// run(n_tasks, fn) calls fn(task, thread) once for every task in [0, n_tasks). Each thread takes
// the next untaken task when it finishes one, so a thread that starts late or runs slower (a busy
// core, a noisy virtual machine) takes fewer, rather than the others waiting for it. Which thread
// runs a task therefore varies from call to call: `thread` (in [0, size()), never two running
// tasks with the same one) may only pick the thread's own scratch. Callers make every task write
// its own outputs, so results never depend on the threads. The calling thread is thread 0. run()
// allocates nothing.
//
// Waking a sleeping thread costs about 15-20 us on a virtual machine (futex wake plus reschedule),
// and a denoising step makes dozens of parallel regions a few hundred microseconds long. So after
// each region the workers, and the caller waiting for them, spin for up to kSpin on an atomic
// before sleeping on a condition variable. No spinning when the pool has more threads than the
// process may use cores (usable_cores): a spinning thread would take a core from one working.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

namespace bh07 {

class ThreadPool {
  public:
    static constexpr std::chrono::microseconds kSpin{100};

    explicit ThreadPool(int n_threads);
    ~ThreadPool();
    ThreadPool(const ThreadPool &) = delete;
    ThreadPool &operator=(const ThreadPool &) = delete;

    int size() const { return n_threads_; }
    // The cores this process may run on (its CPU affinity, so taskset and cgroup cpusets count;
    // at least 1): what n_threads = 0 means, and the most a pool spins with.
    static int usable_cores();

    using TaskFn = void (*)(void *ctx, int task, int thread);
    void run(int n_tasks, TaskFn fn, void *ctx);
    // Calls fn(ctx, thread, thread) once on each of the pool's threads: per-thread set-up, such as
    // thread-local scratch made before a loop that must not allocate.
    void run_on_every_thread(TaskFn fn, void *ctx);

    // Convenience over run() for a lambda taking (task, thread); no allocation.
    template <class F>
    void parallel_for(int n_tasks, F &&f) {
        if (n_tasks <= 0) return;
        auto tramp = [](void *ctx, int task, int thread) {
            (*static_cast<F *>(ctx))(task, thread);
        };
        run(n_tasks, tramp, &f);
    }

    template <class F>
    void on_every_thread(F &&f) {
        auto tramp = [](void *ctx, int, int thread) { (*static_cast<F *>(ctx))(thread); };
        run_on_every_thread(tramp, &f);
    }

  private:
    void start(int n_tasks, TaskFn fn, void *ctx, bool every_thread);
    void worker(int index);
    void run_share(int thread);
    // Polls done() for up to spin_; true once it holds.
    template <class Done>
    bool spin_until(Done done) const;

    int n_threads_;
    std::chrono::microseconds spin_;
    std::vector<std::thread> workers_;
    std::mutex mu_;
    std::condition_variable start_cv_, done_cv_;
    // A new region is published by incrementing generation_ (release) after fn_, ctx_, n_tasks_
    // and stop_ are written; the workers count pending_ down (acq_rel) when their share is done.
    std::atomic<uint64_t> generation_{0};
    std::atomic<int> pending_{0};
    // The next task to take; on its own cache line, which every claim writes.
    alignas(64) std::atomic<int> next_{0};
    int sleepers_ = 0;  // workers waiting on start_cv_, under mu_
    bool stop_ = false;
    TaskFn fn_ = nullptr;
    void *ctx_ = nullptr;
    int n_tasks_ = 0;
    bool every_thread_ = false;  // run_on_every_thread's region: one call per thread, no claims
};

}  // namespace bh07
