#include "session/chunker.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <ctime>

#include "core/finite.h"
#include "session/session.h"

namespace bh07 {

namespace {

uint64_t monotonic_ns() {
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return uint64_t(ts.tv_sec) * 1000000000ull + uint64_t(ts.tv_nsec);
}

constexpr uint32_t kMaxWindow = 1024;

}  // namespace

Status Chunker::create(Session &session, const ChunkerConfig &cfg, std::unique_ptr<Chunker> *out) {
    const HParams &hp = session.model().hp();
    const uint32_t T = hp.chunk_len;
    if (cfg.period_ns == 0 || cfg.period_ns > BH07_MAX_CONTROL_PERIOD_NS)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "control_period_ns %llu (1 .. %llu)",
                          (unsigned long long)cfg.period_ns,
                          (unsigned long long)BH07_MAX_CONTROL_PERIOD_NS);
    if (cfg.observe == nullptr)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "observe is NULL: the chunker needs it to "
                          "push each cycle's observation");
    if (cfg.max_delay >= T)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "max_delay %u: at most chunk_len - 1 = %u",
                          cfg.max_delay, T - 1);
    if (cfg.threshold >= T)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "refill_threshold %u: at most chunk_len - 1 = %u", cfg.threshold, T - 1);
    if (cfg.window > kMaxWindow)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "latency_window %u (at most %u)", cfg.window,
                          kMaxWindow);
    if (cfg.num_steps > BH07_MAX_STEPS)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "num_steps %u (at most %u)", cfg.num_steps,
                          BH07_MAX_STEPS);
    if (cfg.native && session.embodiment() == nullptr)
        return make_error(BH07_ERR_STATE,
                          "native = 1 needs an embodiment: bh07_session_set_embodiment first");
    std::unique_ptr<Chunker> c(new Chunker(session));
    c->cfg_ = cfg;
    if (c->cfg_.window == 0) c->cfg_.window = 16;
    c->T_ = T;
    c->A_ = hp.action_dim;
    c->width_ = cfg.native ? session.embodiment()->action.dim() : hp.action_dim;
    // The prefix as the model was trained for it (bh07.h, prefix_mode and max_delay).
    const uint32_t trained = hp.rtc_max_delay;
    c->max_delay_ = cfg.max_delay ? cfg.max_delay : (trained ? trained - 1 : T / 2);
    c->inpaint_ = cfg.prefix_mode == BH07_PREFIX_INPAINT ||
                  (cfg.prefix_mode == BH07_PREFIX_AUTO && trained > 0);
    for (Record &r : c->records_) r.rows.assign(size_t(T) * c->width_, 0.0f);
    c->last_.assign(c->width_, 0.0f);
    c->chunk_.assign(size_t(T) * c->A_, 0.0f);
    c->prefix_.assign(size_t(T) * c->A_, 0.0f);
    c->published_.assign(size_t(T) * c->A_, 0.0f);
    c->latencies_.reserve(c->cfg_.window);
    *out = std::move(c);
    return Status::Ok();
}

Chunker::~Chunker() {
    stop();
}

uint64_t Chunker::now() const {
    return cfg_.clock ? cfg_.clock(cfg_.clock_user) : monotonic_ns();
}

Status Chunker::pop(float *out, size_t n, uint32_t *flags) {
    if (out == nullptr) return make_error(BH07_ERR_INVALID_ARGUMENT, "action is NULL");
    if (n != width_)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "n is %zu, the chunker's actions have %u", n,
                          width_);
    uint32_t f = 0;
    const uint64_t t = ticks_.fetch_add(1, std::memory_order_seq_cst);
    if (back_.load(std::memory_order_seq_cst) & kFresh) {
        front_ = back_.exchange(front_, std::memory_order_seq_cst) & ~kFresh;
        f |= BH07_POP_NEW_CHUNK;
    }
    const Record &r = records_[front_];
    if (r.seq == 0) {  // nothing published yet
        startup_pops_.fetch_add(1, std::memory_order_relaxed);
        return make_error(BH07_ERR_STATE, "no chunk yet (tick %llu)", (unsigned long long)t);
    }
    const uint64_t row = t - r.start;  // t >= r.start: the chunk was published after c0 was read
    if (row < T_) {
        std::memcpy(last_.data(), r.rows.data() + row * width_, width_ * sizeof(float));
        have_last_ = true;
    } else {
        f |= BH07_POP_HELD;
        underruns_.fetch_add(1, std::memory_order_relaxed);
    }
    std::memcpy(out, last_.data(), width_ * sizeof(float));
    if (flags) *flags = f;
    return Status::Ok();
}

uint32_t Chunker::estimate_delay() const {
    uint64_t lat = first_latency_;
    if (!latencies_.empty()) {
        uint64_t sorted[kMaxWindow];
        const size_t n = latencies_.size();
        std::copy(latencies_.begin(), latencies_.end(), sorted);
        const size_t rank = (9 * n + 9) / 10;  // nearest rank of the 90th percentile, 1-based
        std::nth_element(sorted, sorted + (rank - 1), sorted + n);
        lat = sorted[rank - 1];
    }
    const uint64_t d = lat / cfg_.period_ns + (lat % cfg_.period_ns != 0);  // no overflow
    return uint32_t(std::min<uint64_t>(d, T_));
}

uint32_t Chunker::threshold() const {
    if (cfg_.threshold) return cfg_.threshold;
    // Half a chunk, or twice the delay when that is more: a latency must then reach twice its
    // 90th percentile (or half a chunk) before the buffer runs dry.
    const uint32_t d = delay_.load(std::memory_order_relaxed);
    return std::min(T_ - 1, std::max(T_ / 2, 2 * d + 2));
}

bool Chunker::wants_cycle() const {
    if (!have_published_) return true;
    const uint64_t t = ticks_.load(std::memory_order_seq_cst), end = published_start_ + T_;
    return t >= end || end - t <= threshold();
}

Status Chunker::cycle() {
    const uint64_t t0 = now();
    const uint64_t c0 = ticks_.load(std::memory_order_seq_cst);
    const uint64_t end = published_start_ + T_;
    const uint32_t buffered = have_published_ && c0 < end ? uint32_t(end - c0) : 0;
    const uint32_t d_est = delay_.load(std::memory_order_relaxed);
    const uint32_t d = std::min({d_est, buffered, max_delay_, T_ - 1});
    // The committed rows for ticks c0 .. c0+d-1 (unified): what the robot executes meanwhile.
    if (d)
        std::memcpy(prefix_.data(), published_.data() + (c0 - published_start_) * A_,
                    size_t(d) * A_ * sizeof(float));
    auto failed = [&](const Status &st) {
        failed_.fetch_add(1, std::memory_order_relaxed);
        last_failure_.store(uint32_t(st.code), std::memory_order_relaxed);
        return st;
    };
    const bh07_status obs = cfg_.observe(cfg_.handle, cfg_.observe_user);
    if (obs != BH07_OK)
        return failed(make_error(obs, "observe returned %d: cycle abandoned", int(obs)));
    Status st = session_.forward_latents();
    if (st.ok())
        st = session_.sample_actions(cfg_.num_steps, cfg_.seed + cycles_, nullptr,
                                     d && inpaint_ ? prefix_.data() : nullptr, inpaint_ ? d : 0,
                                     chunk_.data(), size_t(T_) * A_);
    if (!st.ok()) return failed(st);
    if (!inpaint_)  // the committed rows stay as they are; the new content follows them
        std::memcpy(chunk_.data(), prefix_.data(), size_t(d) * A_ * sizeof(float));
    uint32_t rewrites = 0;
    for (uint32_t j = 0; j < d; ++j)
        rewrites += std::memcmp(chunk_.data() + size_t(j) * A_, prefix_.data() + size_t(j) * A_,
                                A_ * sizeof(float)) != 0;
    Record &w = records_[write_];
    if (cfg_.native)
        session_.embodiment()->actions_to_native(chunk_.data(), T_, A_, w.rows.data());
    else
        std::memcpy(w.rows.data(), chunk_.data(), size_t(T_) * A_ * sizeof(float));
    if (!all_finite(w.rows.data(), w.rows.size()))
        return failed(make_error(BH07_ERR_NUMERIC, "a denormalised action overflowed"));
    const uint64_t t1 = now();  // a simulated clock may run the control side here
    w.start = c0;
    w.seq = cycles_ + 1;
    write_ = back_.exchange(write_ | kFresh, std::memory_order_seq_cst) & ~kFresh;
    const uint64_t c1 = ticks_.load(std::memory_order_seq_cst);

    const uint64_t latency = t1 > t0 ? t1 - t0 : 0;
    if (cycles_ == 0) {
        first_latency_ = latency;
    } else if (latencies_.size() < cfg_.window) {
        latencies_.push_back(latency);
    } else {
        latencies_[(cycles_ - 1) % cfg_.window] = latency;
    }
    std::swap(published_, chunk_);
    published_start_ = c0;
    have_published_ = true;
    delay_.store(estimate_delay(), std::memory_order_relaxed);
    rewrites_.fetch_add(rewrites, std::memory_order_relaxed);
    chunks_.fetch_add(1, std::memory_order_relaxed);
    if (cfg_.on_chunk) {
        bh07_chunk_telemetry tel;
        std::memset(&tel, 0, sizeof(tel));
        tel.struct_size = sizeof(tel);
        tel.delay_estimate = d_est;
        tel.chunk = cycles_;
        tel.start_tick = c0;
        tel.buffered = buffered;
        tel.prefix_len = d;
        tel.consumed = uint32_t(std::min<uint64_t>(c1 - c0, UINT32_MAX));
        tel.rewrites = rewrites;
        tel.latency_ns = latency;
        tel.underruns = underruns_.load(std::memory_order_relaxed);
        tel.rows = w.rows.data();  // published: the control side only reads it, as we do
        cfg_.on_chunk(&tel, cfg_.on_chunk_user);
    }
    ++cycles_;
    return Status::Ok();
}

Status Chunker::step(int *ran) {
    if (running_.load(std::memory_order_acquire))
        return make_error(BH07_ERR_STATE, "the chunker's own thread runs the cycles (started)");
    if (ran) *ran = 0;
    if (!wants_cycle()) return Status::Ok();
    if (ran) *ran = 1;
    return cycle();
}

void Chunker::thread_main() {
    // Naps of a quarter period, 0.1 .. 5 ms, so that stop() never waits long for the thread.
    const uint64_t nap =
        std::min<uint64_t>(std::max<uint64_t>(cfg_.period_ns / 4, 100000), 5000000);
    uint64_t backoff = 0;  // after a failed cycle (camera not ready, NaN input): a period, <= 0.1 s
    while (!stop_.load(std::memory_order_acquire)) {
        if (backoff == 0 && wants_cycle()) {
            if (!cycle().ok()) backoff = std::min<uint64_t>(cfg_.period_ns, 100000000);
            continue;
        }
        std::this_thread::sleep_for(std::chrono::nanoseconds(int64_t(nap)));
        backoff = backoff > nap ? backoff - nap : 0;
    }
}

Status Chunker::start() {
    if (running_.load(std::memory_order_acquire))
        return make_error(BH07_ERR_STATE, "the chunker's thread is already started");
    stop_.store(false, std::memory_order_release);
    running_.store(true, std::memory_order_release);
    try {
        thread_ = std::thread([this] { thread_main(); });
    } catch (...) {
        running_.store(false, std::memory_order_release);
        return make_error(BH07_ERR_INTERNAL, "cannot start the chunker's thread");
    }
    return Status::Ok();
}

void Chunker::stop() {
    if (!thread_.joinable()) return;
    stop_.store(true, std::memory_order_release);
    thread_.join();
    running_.store(false, std::memory_order_release);
}

void Chunker::stats(bh07_chunker_stats *out) const {
    std::memset(out, 0, sizeof(*out));
    out->struct_size = sizeof(*out);
    out->delay_estimate = delay_.load(std::memory_order_relaxed);
    out->ticks = ticks_.load(std::memory_order_relaxed);
    out->chunks = chunks_.load(std::memory_order_relaxed);
    out->underruns = underruns_.load(std::memory_order_relaxed);
    out->startup_pops = startup_pops_.load(std::memory_order_relaxed);
    out->failed_cycles = failed_.load(std::memory_order_relaxed);
    out->rewrites = rewrites_.load(std::memory_order_relaxed);
    out->last_failure = last_failure_.load(std::memory_order_relaxed);
    out->width = width_;
}

}  // namespace bh07
