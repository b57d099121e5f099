// Universal asynchronous chunking (UAC, Being-H0.5; the paper's "Inference infrastructure"):
// a control thread pops one action per robot tick while an inference thread keeps the buffer
// filled, each new chunk inpainted over the actions already committed for the time it takes.
//
// Timeline. Ticks are counted by pops: pop number t executes tick t. A chunk computed from the
// observation taken at tick c0 holds rows for ticks c0 .. c0+T-1.
//
// A cycle (inference side):
//   1. c0 = ticks popped so far; buffered = the published chunk's rows for ticks >= c0;
//      d = min(delay estimate, buffered, max_delay, T - 1).
//   2. The prefix is the published chunk's rows for ticks c0 .. c0+d-1: the actions the robot
//      will execute while this cycle runs. They are committed: never rewritten.
//   3. observe() pushes the newest observation; forward; sample with that prefix inpainted. The
//      sampler returns inpainted rows bit for bit (bh07.h), and the cycle checks it (rewrites).
//   4. The chunk is published; the control thread switches to it at its next pop, at row
//      t - c0: rows for ticks already executed (the actions consumed meanwhile) are skipped, so
//      only the suffix after them is ever executed.
// If a cycle outlasts the buffer, pops hold the last action and count an underrun.
//
// Wait-free hand-over (no lock, no allocation, no system call on the control side): three chunk
// records in a triple buffer. The writer fills its own record and swaps it into `back_` with the
// fresh bit; a pop swaps `back_` with its own front record when the bit is set. The tick counter
// and the swaps are sequentially consistent: once a cycle reads ticks == c0 after publishing
// chunk k, every pop of a tick >= c0 sees chunk k or newer, so the prefix of the next cycle is
// exactly what those ticks execute.
//
// Delay estimate: the 90th percentile (nearest rank) of the last `latency_window` cycle
// latencies, in control periods, rounded up. The first cycle's latency (cold caches, page
// faults) is not trusted: it only stands in until a second one exists.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <thread>
#include <vector>

#include "base/status.h"
#include "bh07.h"

namespace bh07 {

class Session;

struct ChunkerConfig {
    bh07_session *handle = nullptr;  // what observe receives
    uint64_t period_ns = 0;          // the robot's control period
    uint32_t threshold = 0;          // refill when at most this many rows remain; 0: automatic
    uint32_t max_delay = 0;  // largest prefix; 0: the trained one (rtc_max_delay - 1), else T / 2
    uint32_t window = 16;    // latencies in the estimate
    uint32_t num_steps = 0;
    uint64_t seed = 0;
    bool native = false;                      // pop the session's embodiment's native actions
    uint32_t prefix_mode = BH07_PREFIX_AUTO;  // BH07_PREFIX_*
    bh07_chunker_observe_fn observe = nullptr;
    void *observe_user = nullptr;
    bh07_chunker_clock_fn clock = nullptr;  // nullptr: CLOCK_MONOTONIC
    void *clock_user = nullptr;
    bh07_chunker_chunk_fn on_chunk = nullptr;
    void *on_chunk_user = nullptr;
};

class Chunker {
  public:
    // Checks the configuration against the session (native needs an embodiment) and takes all
    // memory. The session must outlive the chunker and is used only by it meanwhile.
    static Status create(Session &session, const ChunkerConfig &cfg, std::unique_ptr<Chunker> *out);
    ~Chunker();

    // Control side: wait-free, never allocates. flags: BH07_POP_* bits.
    Status pop(float *out, size_t n, uint32_t *flags);
    uint32_t width() const { return width_; }

    // Inference side, on the caller's thread: one cycle if the buffer is at or below the threshold
    // (or empty); *ran says whether it did. STATE while the chunker's own thread runs.
    Status step(int *ran);
    Status start();  // the chunker's own inference thread (polls every period / 4)
    void stop();     // joins it; no-op when not started

    void stats(bh07_chunker_stats *out) const;

  private:
    explicit Chunker(Session &s) : session_(s) {}
    uint64_t now() const;
    bool wants_cycle() const;
    Status cycle();
    uint32_t estimate_delay() const;
    uint32_t threshold() const;
    void thread_main();

    Session &session_;
    ChunkerConfig cfg_;
    uint32_t T_ = 0, A_ = 0, width_ = 0, max_delay_ = 0;
    bool inpaint_ = false;  // else stitch the new suffix after the committed prefix

    struct Record {
        uint64_t start = 0;       // tick of row 0
        uint64_t seq = 0;         // chunk index + 1 (0: empty)
        std::vector<float> rows;  // [T, width]
    };
    Record records_[3];
    // Shared between the two sides.
    std::atomic<uint64_t> ticks_{0};
    std::atomic<uint32_t> back_{1};  // record index | kFresh
    static constexpr uint32_t kFresh = 4;
    // Control side only.
    uint32_t front_ = 0;
    std::vector<float> last_;
    bool have_last_ = false;
    // Inference side only.
    uint32_t write_ = 2;
    std::vector<float> chunk_, prefix_, published_;  // unified [T, A]
    uint64_t published_start_ = 0;
    bool have_published_ = false;
    std::vector<uint64_t> latencies_;  // ring of trusted latencies
    uint64_t first_latency_ = 0;
    uint64_t cycles_ = 0;
    // Counters anyone may read.
    std::atomic<uint64_t> underruns_{0}, startup_pops_{0}, chunks_{0}, failed_{0}, rewrites_{0};
    std::atomic<uint32_t> delay_{0}, last_failure_{0};
    // The chunker's own thread.
    std::thread thread_;
    std::atomic<bool> running_{false}, stop_{false};
};

}  // namespace bh07
