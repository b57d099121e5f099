// Runs a function on a new thread pinned to one CPU, as taskset or a cgroup cpuset would leave a
// process: for the tests of what n_threads = 0 means (Linux only; kernel and session tests both).
#pragma once

#if defined(__linux__)
#include <sched.h>

#include <thread>

namespace bh07::test {

// Calls f() on a thread whose affinity is the first CPU this process may use; false (f not
// called) where the affinity cannot be set.
template <class F>
bool run_pinned_to_one_cpu(F &&f) {
    cpu_set_t all;
    if (sched_getaffinity(0, sizeof(all), &all) != 0) return false;
    int first = 0;
    while (first < CPU_SETSIZE && !CPU_ISSET(first, &all)) ++first;
    if (first == CPU_SETSIZE) return false;
    bool ran = false;
    std::thread pinned([&] {
        cpu_set_t one;
        CPU_ZERO(&one);
        CPU_SET(first, &one);
        if (sched_setaffinity(0, sizeof(one), &one) != 0) return;
        f();
        ran = true;
    });
    pinned.join();
    return ran;
}

}  // namespace bh07::test
#endif
