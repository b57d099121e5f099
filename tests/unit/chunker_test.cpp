// The asynchronous chunker: a soak on a simulated clock (deterministic: the clock callback runs
// the control ticks that fall inside each inference cycle), and the same with real threads for
// TSan. What must hold: committed actions are never rewritten, every executed action is the row
// of its chunk for its tick, underruns are 0 while latency fits the buffer and bounded otherwise.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <random>
#include <thread>
#include <vector>

#include "bh07.h"
#include "test_util.h"

namespace {

struct Chunk {
    uint64_t start = 0;
    uint32_t prefix = 0;
    std::vector<float> rows;
    std::vector<size_t> origin;  // per row: the chunk that first produced it (prefix rows: older)
};

// A 50 Hz robot in simulated time with lognormal inference latency and rare spikes.
struct Sim {
    bh07_chunker *ch = nullptr;
    bh07_model_info info{};
    uint32_t width = 0;
    uint64_t period = 20000000, now = 0, next_tick = 0;
    double median_ms = 30, sigma = 0.25, spike_p = 0, spike_ms = 0;
    std::mt19937_64 rng{12345};
    int clock_calls = 0;
    // What the control side saw.
    uint64_t pops = 0, held = 0, startup = 0, wrong_rows = 0, rewrites = 0;
    uint64_t bound = 0;  // the most underruns the latencies can explain
    std::vector<Chunk> chunks;
    size_t current = SIZE_MAX;  // chunk the control side executes
    std::vector<float> last, action;
    // Seams: jumps where new content starts vs inside chunks (max-abs over the action).
    double seam_sum = 0, inside_sum = 0;
    uint64_t seam_n = 0, inside_n = 0;
    bool have_last = false;
    size_t last_origin = 0;

    uint64_t latency() {
        std::lognormal_distribution<double> ln(std::log(median_ms), sigma);
        double ms = ln(rng);
        if (spike_p > 0 && std::uniform_real_distribution<double>(0, 1)(rng) < spike_p)
            ms = spike_ms;
        return uint64_t(ms * 1e6);
    }
    void tick() {
        now = next_tick;
        next_tick += period;
        uint32_t flags = 0;
        action.assign(width, 0.0f);
        const bh07_status st = bh07_chunker_pop(ch, action.data(), width, &flags);
        const uint64_t t = pops++;
        if (st == BH07_ERR_STATE) {
            ++startup;
            return;
        }
        ASSERT_EQ(st, BH07_OK) << bh07_last_error();
        // A pop that switches takes the newest published chunk (on_chunk runs after publishing).
        if (flags & BH07_POP_NEW_CHUNK) current = chunks.size() - 1;
        if (flags & BH07_POP_HELD) {
            ++held;
            EXPECT_TRUE(have_last);
            if (have_last) {
                EXPECT_EQ(std::memcmp(action.data(), last.data(), width * 4), 0);
            }
            return;
        }
        const Chunk &c = chunks[current];
        ASSERT_GE(t, c.start);
        ASSERT_LT(t - c.start, info.chunk_len);
        const uint64_t row = t - c.start;
        wrong_rows += std::memcmp(action.data(), c.rows.data() + row * width, width * 4) != 0;
        // A seam: the executed action's content comes from another chunk than the last one's.
        const bool seam = have_last && c.origin[row] != last_origin;
        last_origin = c.origin[row];
        if (have_last) {
            double jump = 0;
            for (uint32_t i = 0; i < width; ++i)
                jump = std::max(jump, double(std::fabs(action[i] - last[i])));
            (seam ? seam_sum : inside_sum) += jump;
            ++(seam ? seam_n : inside_n);
        }
        last = action;
        have_last = true;
    }
};

bh07_status observe(bh07_session *s, void *user) {
    const Sim *sim = static_cast<const Sim *>(user);
    std::vector<uint8_t> px(24 * 24 * 3, uint8_t(sim->pops * 7));
    for (uint32_t v = 0; v < sim->info.n_views; ++v) {
        bh07_image img = {sizeof(bh07_image), v, 24, 24, 0, px.data()};
        if (bh07_status st = bh07_context_push_image(s, &img)) return st;
    }
    std::vector<float> state(sim->info.state_dim, float(std::sin(double(sim->pops) * 0.01)));
    return bh07_context_push_state(s, state.data(), state.size());
}

// Read at the start and the end of each cycle: the end runs the ticks the cycle took.
uint64_t sim_clock(void *user) {
    Sim *sim = static_cast<Sim *>(user);
    if (sim->clock_calls++ % 2 == 0) return sim->now;
    const uint64_t end = sim->now + sim->latency();
    while (sim->next_tick <= end) sim->tick();
    sim->now = end;
    return end;
}

void on_chunk(const bh07_chunk_telemetry *t, void *user) {
    Sim *sim = static_cast<Sim *>(user);
    Chunk c;
    c.start = t->start_tick;
    c.prefix = t->prefix_len;
    c.rows.assign(t->rows, t->rows + size_t(sim->info.chunk_len) * sim->width);
    c.origin.assign(sim->info.chunk_len, sim->chunks.size());
    for (uint32_t j = 0; j < t->prefix_len; ++j)
        c.origin[j] = sim->chunks.back().origin[c.start - sim->chunks.back().start + j];
    // The prefix rows equal the previous chunk's rows for the same ticks, bit for bit.
    if (!sim->chunks.empty() && t->prefix_len) {
        const Chunk &p = sim->chunks.back();
        const uint64_t off = c.start - p.start;
        sim->rewrites += std::memcmp(c.rows.data(), p.rows.data() + off * sim->width,
                                     size_t(t->prefix_len) * sim->width * 4) != 0;
    }
    // Ticks this cycle's latency starves: those past what was buffered at its start.
    if (t->consumed > t->buffered) sim->bound += t->consumed - t->buffered;
    sim->chunks.push_back(std::move(c));
}

struct Fixture {
    bh07_model *m = nullptr;
    bh07_session *s = nullptr;
    bh07_model_info info{};
    // The tiny model with the paper's chunk of T = 20 (tiny has 8); rtc: as if trained with
    // training-time RTC for delays 0 .. rtc - 1.
    explicit Fixture(uint32_t rtc = 0) {
        const std::string path =
            ::testing::TempDir() + "chunker_t20_rtc" + std::to_string(rtc) + ".gguf";
        bh07::HParams hp = bh07::test::tiny_hparams();
        hp.chunk_len = 20;
        hp.rtc_max_delay = rtc;
        const bh07::Status ws = bh07::test::write_random_model(path, hp);
        EXPECT_TRUE(ws.ok()) << ws.message;
        EXPECT_EQ(bh07_model_load(path.c_str(), nullptr, &m), BH07_OK) << bh07_last_error();
        info.struct_size = sizeof(info);
        bh07_model_get_info(m, &info);
        bh07_session_params sp;
        bh07_session_params_init(&sp);
        sp.n_threads = 1;
        EXPECT_EQ(bh07_session_create(m, &sp, &s), BH07_OK);
        const int32_t ids[3] = {5, 6, 7};
        bh07_context_push_tokens(s, ids, 3);
    }
    ~Fixture() {
        bh07_session_free(s);
        bh07_model_free(m);
    }
};

void run_sim(Sim &sim, Fixture &f, uint64_t ticks, uint32_t num_steps,
             uint32_t prefix_mode = BH07_PREFIX_INPAINT) {
    sim.info = f.info;
    bh07_chunker_params p;
    bh07_chunker_params_init(&p);
    p.prefix_mode = prefix_mode;
    p.control_period_ns = sim.period;
    p.num_steps = num_steps;
    p.observe = observe;
    p.observe_user_data = &sim;
    p.clock = sim_clock;
    p.clock_user_data = &sim;
    p.on_chunk = on_chunk;
    p.on_chunk_user_data = &sim;
    ASSERT_EQ(bh07_chunker_create(f.s, &p, &sim.ch), BH07_OK) << bh07_last_error();
    sim.width = f.info.action_dim;
    while (sim.pops < ticks) {
        int ran = 0;
        ASSERT_EQ(bh07_chunker_step(sim.ch, &ran), BH07_OK) << bh07_last_error();
        if (!ran) sim.tick();
        if (::testing::Test::HasFatalFailure()) return;
    }
}

uint64_t soak_ticks() {
    const char *env = std::getenv("BH07_CHUNKER_SOAK_TICKS");
    return env ? std::strtoull(env, nullptr, 10) : 1000000;
}

}  // namespace

TEST(Chunker, SoakOnASimulatedClockWithinBudget) {
    Fixture f;
    Sim sim;
    sim.median_ms = 40;  // 2 ticks at 50 Hz; lognormal, sigma 0.25
    run_sim(sim, f, soak_ticks(), 1);
    bh07_chunker_stats st;
    st.struct_size = sizeof(st);
    ASSERT_EQ(bh07_chunker_get_stats(sim.ch, &st), BH07_OK);
    std::printf(
        "[soak] %llu ticks, %llu chunks, delay estimate %u, underruns %llu, seam %.4f vs "
        "inside %.4f\n",
        (unsigned long long)st.ticks, (unsigned long long)st.chunks, st.delay_estimate,
        (unsigned long long)st.underruns, sim.seam_sum / double(sim.seam_n ? sim.seam_n : 1),
        sim.inside_sum / double(sim.inside_n ? sim.inside_n : 1));
    EXPECT_EQ(st.ticks, sim.pops);
    EXPECT_EQ(st.rewrites, 0u);
    EXPECT_EQ(sim.rewrites, 0u);
    EXPECT_EQ(sim.wrong_rows, 0u);
    EXPECT_EQ(st.underruns, 0u);
    EXPECT_EQ(sim.held, 0u);
    EXPECT_EQ(st.startup_pops, sim.startup);
    EXPECT_GT(st.chunks, sim.pops / f.info.chunk_len);
    EXPECT_GE(st.delay_estimate, 2u);
    bh07_chunker_free(sim.ch);
}

TEST(Chunker, SpikesPastTheBufferAreBoundedAndCounted) {
    Fixture f;
    Sim sim;
    sim.median_ms = 40;
    sim.spike_p = 0.02;
    sim.spike_ms = 20.0 * 20 * 1.5;  // 1.5 chunks: past the trained delay and the whole buffer
    run_sim(sim, f, soak_ticks() / 10, 1);
    bh07_chunker_stats st;
    st.struct_size = sizeof(st);
    ASSERT_EQ(bh07_chunker_get_stats(sim.ch, &st), BH07_OK);
    std::printf("[spikes] %llu ticks, %llu chunks, underruns %llu (bound %llu)\n",
                (unsigned long long)st.ticks, (unsigned long long)st.chunks,
                (unsigned long long)st.underruns, (unsigned long long)sim.bound);
    EXPECT_GT(st.underruns, 0u);
    EXPECT_EQ(st.underruns, sim.held);
    EXPECT_LE(st.underruns, sim.bound);
    EXPECT_EQ(st.rewrites, 0u);
    EXPECT_EQ(sim.rewrites, 0u);
    EXPECT_EQ(sim.wrong_rows, 0u);
    bh07_chunker_free(sim.ch);
}

// Stitching keeps the committed rows too (copied, not inpainted); AUTO stitches for a model not
// trained with training-time RTC and inpaints for one that was, up to its trained delay.
TEST(Chunker, PrefixModesStitchOrInpaintAsTheModelWasTrained) {
    std::vector<float> executed[3][3];  // rtc 0, 6, 1 (trained for no prefix at all)
    for (uint32_t rtc : {0u, 6u, 1u}) {
        const int at = rtc == 0 ? 0 : rtc == 6 ? 1 : 2;
        Fixture f(rtc);
        EXPECT_EQ(f.info.rtc_max_delay, rtc);
        for (uint32_t mode : {BH07_PREFIX_AUTO, BH07_PREFIX_INPAINT, BH07_PREFIX_STITCH}) {
            // The same context for each mode.
            const int32_t ids[3] = {5, 6, 7};
            ASSERT_EQ(bh07_context_reset(f.s), BH07_OK);
            ASSERT_EQ(bh07_context_push_tokens(f.s, ids, 3), BH07_OK);
            Sim sim;
            sim.median_ms = 40;
            run_sim(sim, f, 3000, 1, mode);
            bh07_chunker_stats st;
            st.struct_size = sizeof(st);
            ASSERT_EQ(bh07_chunker_get_stats(sim.ch, &st), BH07_OK);
            EXPECT_EQ(sim.rewrites, 0u) << "mode " << mode;
            EXPECT_EQ(sim.wrong_rows, 0u) << "mode " << mode;
            EXPECT_EQ(st.underruns, 0u) << "mode " << mode;
            uint32_t longest = 0;
            for (const Chunk &c : sim.chunks) longest = std::max(longest, c.prefix);
            // max_delay 0: the trained delay - 1 for an RTC model, else T / 2
            EXPECT_LE(longest, rtc ? rtc - 1 : f.info.chunk_len / 2);
            for (const Chunk &c : sim.chunks)
                executed[at][mode].insert(executed[at][mode].end(), c.rows.begin(), c.rows.end());
            bh07_chunker_free(sim.ch);
        }
    }
    EXPECT_EQ(executed[0][BH07_PREFIX_AUTO], executed[0][BH07_PREFIX_STITCH]);
    EXPECT_NE(executed[0][BH07_PREFIX_AUTO], executed[0][BH07_PREFIX_INPAINT]);
    EXPECT_EQ(executed[1][BH07_PREFIX_AUTO], executed[1][BH07_PREFIX_INPAINT]);
    EXPECT_NE(executed[1][BH07_PREFIX_AUTO], executed[1][BH07_PREFIX_STITCH]);
    EXPECT_EQ(executed[2][BH07_PREFIX_AUTO], executed[2][BH07_PREFIX_INPAINT]);
}

TEST(Chunker, BadParamsAndCalls) {
    Fixture f;
    bh07_chunker *c = nullptr;
    bh07_chunker_params p;
    bh07_chunker_params_init(&p);
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_INVALID_ARGUMENT);  // no period
    p.control_period_ns = BH07_MAX_CONTROL_PERIOD_NS + 1;
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_INVALID_ARGUMENT);
    p.control_period_ns = UINT64_MAX;
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_INVALID_ARGUMENT);
    p.control_period_ns = 20000000;
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_INVALID_ARGUMENT);  // no observe
    p.observe = observe;
    p.max_delay = f.info.chunk_len;
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_INVALID_ARGUMENT);
    p.max_delay = 0;
    p.refill_threshold = f.info.chunk_len;
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_INVALID_ARGUMENT);
    p.refill_threshold = 0;
    p.latency_window = 1025;
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_INVALID_ARGUMENT);
    p.latency_window = 0;
    p.native = 1;  // no embodiment set
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_STATE);
    p.native = 2;
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_INVALID_ARGUMENT);
    p.native = 0;
    p.prefix_mode = 3;
    EXPECT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_ERR_INVALID_ARGUMENT);
    p.prefix_mode = BH07_PREFIX_AUTO;
    EXPECT_EQ(bh07_chunker_create(nullptr, &p, &c), BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(bh07_chunker_create(f.s, nullptr, &c), BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(c, nullptr);
    Sim sim;
    sim.info = f.info;
    p.observe_user_data = &sim;
    ASSERT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_OK);
    std::vector<float> a(f.info.action_dim);
    EXPECT_EQ(bh07_chunker_pop(c, a.data(), a.size(), nullptr), BH07_ERR_STATE);  // no chunk yet
    EXPECT_EQ(bh07_chunker_pop(c, a.data(), a.size() - 1, nullptr), BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(bh07_chunker_pop(c, nullptr, a.size(), nullptr), BH07_ERR_INVALID_ARGUMENT);
    EXPECT_EQ(bh07_chunker_pop(nullptr, a.data(), a.size(), nullptr), BH07_ERR_INVALID_ARGUMENT);
    int ran = 0;
    ASSERT_EQ(bh07_chunker_step(c, &ran), BH07_OK);
    EXPECT_EQ(ran, 1);
    EXPECT_EQ(bh07_chunker_pop(c, a.data(), a.size(), nullptr), BH07_OK);
    ASSERT_EQ(bh07_chunker_start(c), BH07_OK);
    EXPECT_EQ(bh07_chunker_start(c), BH07_ERR_STATE);
    EXPECT_EQ(bh07_chunker_step(c, &ran), BH07_ERR_STATE);
    bh07_chunker_stop(c);
    bh07_chunker_stop(c);  // twice: no-op
    bh07_chunker_free(c);
    bh07_chunker_free(nullptr);
}

// Extremes of time: a clock that jumps to the end of uint64 gives a delay estimate of a whole
// chunk, not an overflow; the longest period still lets stop() return at once (the thread naps
// at most 5 ms), after a first cycle.
TEST(Chunker, ExtremeClocksAndPeriods) {
    Fixture f;
    Sim sim;
    sim.info = f.info;
    bh07_chunker_params p;
    bh07_chunker_params_init(&p);
    p.control_period_ns = 3;  // (lat + 2) / 3 would wrap to 0 ticks
    p.observe = observe;
    p.observe_user_data = &sim;
    struct Jump {
        int calls = 0;
    } jump;
    p.clock = [](void *u) -> uint64_t {
        return static_cast<Jump *>(u)->calls++ % 2 ? UINT64_MAX : 0;
    };
    p.clock_user_data = &jump;
    bh07_chunker *c = nullptr;
    ASSERT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_OK);
    int ran = 0;
    for (int i = 0; i < 3; ++i) ASSERT_EQ(bh07_chunker_step(c, &ran), BH07_OK);
    bh07_chunker_stats st;
    st.struct_size = sizeof(st);
    ASSERT_EQ(bh07_chunker_get_stats(c, &st), BH07_OK);
    EXPECT_EQ(st.delay_estimate, f.info.chunk_len);
    bh07_chunker_free(c);
    p.control_period_ns = BH07_MAX_CONTROL_PERIOD_NS;
    p.clock = nullptr;
    ASSERT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_OK);
    ASSERT_EQ(bh07_chunker_start(c), BH07_OK);
    std::vector<float> a(f.info.action_dim);
    while (bh07_chunker_pop(c, a.data(), a.size(), nullptr) == BH07_ERR_STATE)
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));  // the thread is napping now
    const auto t0 = std::chrono::steady_clock::now();
    bh07_chunker_stop(c);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_LT(s, 5.0) << "stop() waited " << s << " s for a 60 s period";  // a hang, not a speed
    bh07_chunker_free(c);
}

// A failing observe abandons its cycle and is counted; the control side holds meanwhile.
TEST(Chunker, FailedCyclesAreCountedAndTheRobotHolds) {
    Fixture f;
    struct Flaky {
        Sim sim;
        int calls = 0;
    } flaky;
    flaky.sim.info = f.info;
    bh07_chunker_params p;
    bh07_chunker_params_init(&p);
    p.control_period_ns = 20000000;
    p.observe = [](bh07_session *s, void *u) -> bh07_status {
        Flaky *fl = static_cast<Flaky *>(u);
        if (fl->calls++ == 1) return BH07_ERR_INVALID_ARGUMENT;  // the camera dropped a frame
        return observe(s, &fl->sim);
    };
    p.observe_user_data = &flaky;
    bh07_chunker *c = nullptr;
    ASSERT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_OK);
    std::vector<float> a(f.info.action_dim);
    int ran = 0;
    ASSERT_EQ(bh07_chunker_step(c, &ran), BH07_OK);
    uint32_t flags = 0;
    for (uint32_t i = 0; i < f.info.chunk_len; ++i)
        ASSERT_EQ(bh07_chunker_pop(c, a.data(), a.size(), &flags), BH07_OK);
    EXPECT_EQ(bh07_chunker_step(c, &ran), BH07_ERR_INVALID_ARGUMENT);
    ASSERT_EQ(bh07_chunker_pop(c, a.data(), a.size(), &flags), BH07_OK);
    EXPECT_TRUE(flags & BH07_POP_HELD);
    ASSERT_EQ(bh07_chunker_step(c, &ran), BH07_OK);  // the next cycle works again
    bh07_chunker_stats st;
    st.struct_size = sizeof(st);
    ASSERT_EQ(bh07_chunker_get_stats(c, &st), BH07_OK);
    EXPECT_EQ(st.failed_cycles, 1u);
    EXPECT_EQ(st.last_failure, uint32_t(BH07_ERR_INVALID_ARGUMENT));
    EXPECT_EQ(st.underruns, 1u);
    EXPECT_EQ(st.chunks, 2u);
    bh07_chunker_free(c);
}

// Real threads: the chunker's own inference thread against a control thread popping at 1 kHz
// (TSan runs this). Every pop after the first chunk succeeds; nothing is rewritten.
TEST(Chunker, RealThreadsPopWhileTheChunkerInfers) {
    Fixture f;
    Sim sim;
    sim.info = f.info;
    bh07_chunker_params p;
    bh07_chunker_params_init(&p);
    p.control_period_ns = 1000000;
    p.num_steps = 1;
    p.observe = observe;
    p.observe_user_data = &sim;
    bh07_chunker *c = nullptr;
    ASSERT_EQ(bh07_chunker_create(f.s, &p, &c), BH07_OK);
    ASSERT_EQ(bh07_chunker_start(c), BH07_OK);
    std::vector<float> a(f.info.action_dim);
    uint64_t ok = 0, other = 0;
    for (int i = 0; i < 1500; ++i) {
        const bh07_status st = bh07_chunker_pop(c, a.data(), a.size(), nullptr);
        if (st == BH07_OK)
            ++ok;
        else if (!(st == BH07_ERR_STATE && ok == 0))
            ++other;
        std::this_thread::sleep_for(std::chrono::microseconds(1000));
    }
    bh07_chunker_stop(c);
    bh07_chunker_stats st;
    st.struct_size = sizeof(st);
    ASSERT_EQ(bh07_chunker_get_stats(c, &st), BH07_OK);
    std::printf("[threads] %llu pops ok, %llu chunks, %llu underruns, delay %u\n",
                (unsigned long long)ok, (unsigned long long)st.chunks,
                (unsigned long long)st.underruns, st.delay_estimate);
    EXPECT_EQ(other, 0u);
    EXPECT_GT(ok, 1000u);
    EXPECT_GT(st.chunks, 1u);
    EXPECT_EQ(st.rewrites, 0u);
    EXPECT_EQ(st.failed_cycles, 0u);
    bh07_chunker_free(c);
}
