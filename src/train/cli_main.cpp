// bh07-train: the trainer's command line, a thin layer over bh07_train.h.
//
//   bh07-train --model MODEL.gguf --data synthetic [--steps N] [--batch B] [--accumulate K] [--lr
//   LR]
//              [--seed S] [--threads T] [--train PATTERN]... [--freeze PATTERN]...
//              [--config FILE] [--set KEY=VALUE]... [--save STATE.gguf] [--log STEPS.jsonl]
//              [--quiet]
//   bh07-train --resume STATE.gguf --data synthetic ...       (the same options)
//   bh07-train export STATE.gguf OUT.gguf                     (a runtime model)
//   bh07-train export-checkpoint STATE.gguf DIR               (config.json + safetensors)
// --model also takes such a directory.
//
// --data synthetic: a built-in source of random frames, instructions, states and smooth action
// chunks (for demos, tests and benchmarks; real datasets are the data loader's). Every step
// prints a progress line (step, loss terms, learning rate, gradient norm, steps/s, ETA) and, with
// --log, appends one JSON object per step. --accumulate K makes each step the mean of K
// micro-batches of --batch samples (bh07_trainer_accumulate, then bh07_trainer_apply); the loss
// terms shown are the last micro-batch's.
//
// --set KEY=VALUE sets any field of bh07_train_params by its name (w_align=1e-3,
// rtc_max_delay=4, ...); --config FILE reads such lines (KEY = VALUE, '#' comments). Options apply
// in their order, so a --set after --config overrides it. The library checks the values' ranges
// and says which one is wrong.
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "bh07.h"
#include "bh07_train.h"

namespace {

void usage() {
    std::fprintf(stderr,
                 "usage: bh07-train (--model MODEL.gguf | --resume STATE.gguf) --data synthetic\n"
                 "                  [--steps N] [--batch B] [--accumulate K] [--lr LR] [--seed S]\n"
                 "                  [--threads T]\n"
                 "                  [--train PATTERN]... [--freeze PATTERN]...\n"
                 "                  [--config FILE] [--set KEY=VALUE]...\n"
                 "                  [--save STATE.gguf] [--log STEPS.jsonl] [--quiet]\n"
                 "       bh07-train export STATE.gguf OUT.gguf\n"
                 "       bh07-train export-checkpoint STATE.gguf DIR\n");
}

int fail(const char *what, const char *message) {
    std::fprintf(stderr, "bh07-train: %s: %s\n", what, message);
    return 1;
}

// Every field of bh07_train_params that --set and --config reach, by its C name.
enum class Kind { kF32, kU32, kU64, kI32 };
struct Field {
    const char *name;
    Kind kind;
    size_t offset;
};
#define BH07_FIELD(n, k) \
    { #n, Kind::k, offsetof(bh07_train_params, n) }
const Field kFields[] = {
    BH07_FIELD(n_threads, kI32),
    BH07_FIELD(seed, kU64),
    BH07_FIELD(total_steps, kU64),
    BH07_FIELD(lr, kF32),
    BH07_FIELD(beta1, kF32),
    BH07_FIELD(beta2, kF32),
    BH07_FIELD(adam_eps, kF32),
    BH07_FIELD(weight_decay, kF32),
    BH07_FIELD(max_grad_norm, kF32),
    BH07_FIELD(min_lr, kF32),
    BH07_FIELD(warmup_ratio, kF32),
    BH07_FIELD(warmup_steps, kU32),
    BH07_FIELD(w_align, kF32),
    BH07_FIELD(w_norm, kF32),
    BH07_FIELD(w_rank, kF32),
    BH07_FIELD(tau, kF32),
    BH07_FIELD(align_layers, kU32),
    BH07_FIELD(rank_dim, kU32),
    BH07_FIELD(resampler_blocks, kU32),
    BH07_FIELD(resampler_heads, kU32),
    BH07_FIELD(resampler_mlp, kU32),
    BH07_FIELD(rtc_max_delay, kU32),
    BH07_FIELD(rtc_uniform, kU32),
    BH07_FIELD(max_batch, kU32),
    BH07_FIELD(max_text, kU32),
    BH07_FIELD(max_future, kU32),
};
#undef BH07_FIELD

// KEY=VALUE into p; an empty string, or what is wrong.
std::string set_field(bh07_train_params *p, const std::string &kv) {
    const size_t eq = kv.find('=');
    auto trim = [](std::string x) {
        const size_t a = x.find_first_not_of(" \t"), b = x.find_last_not_of(" \t\r");
        return a == std::string::npos ? std::string() : x.substr(a, b - a + 1);
    };
    if (eq == std::string::npos) return "'" + kv + "' is not KEY=VALUE";
    const std::string key = trim(kv.substr(0, eq)), value = trim(kv.substr(eq + 1));
    for (const Field &f : kFields) {
        if (key != f.name) continue;
        char *end = nullptr;
        const double v = std::strtod(value.c_str(), &end);
        if (value.empty() || !end || *end || !std::isfinite(v))
            return key + ": '" + value + "' is not a number";
        const bool integral = f.kind != Kind::kF32;
        const double lo = f.kind == Kind::kI32 ? -2147483648.0 : integral ? 0.0 : -3.4e38;
        const double hi = f.kind == Kind::kU64   ? 18446744073709549568.0
                          : f.kind == Kind::kU32 ? 4294967295.0
                          : f.kind == Kind::kI32 ? 2147483647.0
                                                 : 3.4e38;
        if ((integral && v != std::floor(v)) || v < lo || v > hi)
            return key + ": " + value + " is out of its type's range" +
                   (integral ? " (a whole number)" : "");
        char *base = reinterpret_cast<char *>(p) + f.offset;
        switch (f.kind) {
            case Kind::kF32:
                *reinterpret_cast<float *>(base) = float(v);
                break;
            case Kind::kU32:
                *reinterpret_cast<uint32_t *>(base) = uint32_t(v);
                break;
            case Kind::kU64:
                *reinterpret_cast<uint64_t *>(base) = uint64_t(v);
                break;
            case Kind::kI32:
                *reinterpret_cast<int32_t *>(base) = int32_t(v);
                break;
        }
        return "";
    }
    std::string known;
    for (const Field &f : kFields) known += std::string(known.empty() ? "" : ", ") + f.name;
    return "unknown key '" + key + "' (keys: " + known + ")";
}

// A config file of KEY = VALUE lines; an empty string, or FILE:LINE: what is wrong.
std::string read_config(bh07_train_params *p, const char *path) {
    std::ifstream in(path);
    if (!in) return std::string(path) + ": cannot open it";
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
        const size_t hash = line.find('#');
        if (hash != std::string::npos) line.resize(hash);
        if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
        const std::string err = set_field(p, line);
        if (!err.empty()) return std::string(path) + ":" + std::to_string(n) + ": " + err;
    }
    return "";
}

// The synthetic source: deterministic in (seed, step, sample).
struct Synthetic {
    bh07_model_info info;
    uint32_t side = 64;
    std::vector<std::vector<uint8_t>> rgb;
    std::vector<bh07_image> images, future;
    std::vector<std::vector<int32_t>> text;
    std::vector<std::vector<float>> state, actions;
    std::vector<bh07_train_sample> batch;

    static uint32_t hash(uint64_t x) {
        x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
        x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
        return uint32_t(x ^ (x >> 31));
    }
    void make(uint64_t seed, uint64_t step, uint32_t B) {
        const uint32_t n_img = info.n_views * info.n_frames, per = n_img + 1;
        rgb.assign(size_t(B) * per, std::vector<uint8_t>(size_t(side) * side * 3));
        images.resize(size_t(B) * n_img), future.resize(B);
        text.resize(B), state.resize(B), actions.resize(B), batch.resize(B);
        for (uint32_t b = 0; b < B; ++b) {
            const uint64_t k = seed * 1000003ull + step * 131ull + b;
            for (uint32_t i = 0; i < per; ++i) {  // a coloured gradient that moves with the step
                std::vector<uint8_t> &px = rgb[size_t(b) * per + i];
                for (uint32_t y = 0; y < side; ++y)
                    for (uint32_t x = 0; x < side; ++x)
                        for (uint32_t c = 0; c < 3; ++c)
                            px[(size_t(y) * side + x) * 3 + c] =
                                uint8_t((x * (c + 1) + y * 2 + i * 17 + hash(k) % 64) & 0xff);
                bh07_image im;
                std::memset(&im, 0, sizeof(im));
                im.struct_size = sizeof(im);
                im.width = im.height = side;
                im.rgb = px.data();
                if (i < n_img)
                    images[size_t(b) * n_img + i] = im;
                else
                    future[b] = im;
            }
            text[b].resize(4 + hash(k + 1) % 4);
            for (size_t i = 0; i < text[b].size(); ++i)
                text[b][i] = int32_t(hash(k * 7 + i) % info.vocab_size);
            state[b].resize(info.state_dim);
            for (uint32_t i = 0; i < info.state_dim; ++i)
                state[b][i] = float(std::sin(0.1 * i + double(hash(k) % 100) / 16.0));
            actions[b].resize(size_t(info.chunk_len) * info.action_dim);
            for (uint32_t r = 0; r < info.chunk_len; ++r)  // a smooth trajectory from the state
                for (uint32_t a = 0; a < info.action_dim; ++a)
                    actions[b][size_t(r) * info.action_dim + a] =
                        state[b][a % info.state_dim] + 0.05f * float(r) * float(std::cos(0.2 * a));
            bh07_train_sample &s = batch[b];
            std::memset(&s, 0, sizeof(s));
            s.struct_size = sizeof(s);
            s.text_ids = text[b].data();
            s.n_text = uint32_t(text[b].size());
            s.images = &images[size_t(b) * n_img];
            s.n_images = n_img;
            s.future_images = &future[b];
            s.n_future = 1;
            s.state = state[b].data();
            s.actions = actions[b].data();
        }
    }
};

}  // namespace

int main(int argc, char **argv) {
    if (argc >= 2 &&
        (std::strcmp(argv[1], "export") == 0 || std::strcmp(argv[1], "export-checkpoint") == 0)) {
        if (argc != 4) {
            usage();
            return 2;
        }
        bh07_trainer *t = nullptr;
        if (bh07_trainer_resume(argv[2], nullptr, &t) != BH07_OK)
            return fail(argv[2], bh07_train_last_error());
        const bh07_status st = std::strcmp(argv[1], "export") == 0
                                   ? bh07_trainer_export(t, argv[3])
                                   : bh07_trainer_export_checkpoint(t, argv[3]);
        if (st != BH07_OK) {
            int rc = fail(argv[3], bh07_trainer_last_error(t));
            bh07_trainer_free(t);
            return rc;
        }
        bh07_trainer_free(t);
        std::fprintf(stderr, "bh07-train: wrote %s\n", argv[3]);
        return 0;
    }
    std::string model, resume, data, save, log_path;
    std::vector<std::pair<std::string, int>> patterns;
    bh07_train_params p;
    bh07_train_params_init(&p);
    p.total_steps = 0;  // the schedule's length: --steps unless --set total_steps says otherwise
    uint64_t steps = 100;
    uint32_t B = 2, accumulate = 1;  // samples per micro-batch, micro-batches per step
    bool quiet = false;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto next = [&]() -> const char * {
            if (i + 1 >= argc) {
                usage();
                std::exit(2);
            }
            return argv[++i];
        };
        auto number = [&](const char *s, double lo, double hi) {
            char *end = nullptr;
            const double v = std::strtod(s, &end);
            if (!end || *end || !(v >= lo && v <= hi)) {
                std::fprintf(stderr, "bh07-train: %s %s: a number in [%g, %g]\n", a.c_str(), s, lo,
                             hi);
                std::exit(2);
            }
            return v;
        };
        if (a == "--model")
            model = next();
        else if (a == "--resume")
            resume = next();
        else if (a == "--data")
            data = next();
        else if (a == "--steps")
            steps = uint64_t(number(next(), 1, 4294967295.0));
        else if (a == "--batch")
            B = uint32_t(number(next(), 1, 64));
        else if (a == "--accumulate")
            accumulate = uint32_t(number(next(), 1, 65536));
        else if (a == "--lr")
            p.lr = float(number(next(), 0, 1));
        else if (a == "--seed")
            p.seed = uint64_t(number(next(), 0, 9007199254740992.0));
        else if (a == "--threads")
            p.n_threads = int32_t(number(next(), 0, 256));
        else if (a == "--train")
            patterns.push_back({next(), 1});
        else if (a == "--freeze")
            patterns.push_back({next(), 0});
        else if (a == "--set" || a == "--config") {
            const char *arg = next();
            const std::string err = a == "--set" ? set_field(&p, arg) : read_config(&p, arg);
            if (!err.empty()) {
                std::fprintf(stderr, "bh07-train: %s %s\n", a.c_str(), err.c_str());
                return 2;
            }
        } else if (a == "--save")
            save = next();
        else if (a == "--log")
            log_path = next();
        else if (a == "--quiet")
            quiet = true;
        else {
            usage();
            return 2;
        }
    }
    if (model.empty() == resume.empty() || data != "synthetic") {
        std::fprintf(stderr,
                     "bh07-train: give --model or --resume, and --data synthetic (the one "
                     "built-in source)\n");
        usage();
        return 2;
    }
    if (p.total_steps == 0) p.total_steps = steps;
    if (p.max_batch == 0) p.max_batch = B;  // the step arena is planned for this batch
    bh07_trainer *t = nullptr;
    const bh07_status created = model.empty() ? bh07_trainer_resume(resume.c_str(), &p, &t)
                                              : bh07_trainer_create(model.c_str(), &p, &t);
    if (created != BH07_OK)
        return fail(model.empty() ? resume.c_str() : model.c_str(), bh07_train_last_error());
    for (auto &pt : patterns) {
        uint32_t matched = 0;
        if (bh07_trainer_set_trainable(t, pt.first.c_str(), pt.second, &matched) != BH07_OK) {
            int rc = fail(pt.first.c_str(), bh07_trainer_last_error(t));
            bh07_trainer_free(t);
            return rc;
        }
        if (!quiet)
            std::fprintf(stderr, "bh07-train: %s %u tensors matching '%s'\n",
                         pt.second ? "training" : "freezing", matched, pt.first.c_str());
    }
    bh07_train_memory mem;
    std::memset(&mem, 0, sizeof(mem));
    mem.struct_size = sizeof(mem);
    if (bh07_trainer_memory(t, &mem) != BH07_OK) return fail("memory", bh07_trainer_last_error(t));
    if (!quiet) {
        auto mib = [](uint64_t b) { return double(b) / (1024.0 * 1024.0); };
        std::fprintf(stderr,
                     "bh07-train: memory %.1f MiB planned: values %.1f, gradients %.1f, moments "
                     "%.1f, step arena %.1f (batch %u), inputs %.1f, GEMM scratch %.1f\n",
                     mib(mem.total), mib(mem.values), mib(mem.grads), mib(mem.moments),
                     mib(mem.activations), B, mib(mem.inputs), mib(mem.gemm_scratch));
    }
    Synthetic src;  // sized by the model
    src.info.struct_size = sizeof(src.info);
    if (bh07_trainer_model_info(t, &src.info) != BH07_OK)
        return fail("model info", bh07_trainer_last_error(t));
    std::FILE *log = log_path.empty() ? nullptr : std::fopen(log_path.c_str(), "a");
    if (!log_path.empty() && !log) return fail(log_path.c_str(), "cannot open the log");
    bh07_train_losses l;
    std::memset(&l, 0, sizeof(l));
    l.struct_size = sizeof(l);
    const auto t0 = std::chrono::steady_clock::now();
    const uint64_t first = bh07_trainer_steps_done(t);
    if (first >= steps && !quiet)
        std::fprintf(stderr, "bh07-train: the state has done %llu of %llu steps already\n",
                     (unsigned long long)first, (unsigned long long)steps);
    for (uint64_t k = 0; first + k < steps; ++k) {
        bh07_status st = BH07_OK;
        if (accumulate == 1) {
            src.make(p.seed, first + k, B);
            st = bh07_trainer_step(t, src.batch.data(), B, &l);
        } else {  // the losses printed: the last micro-batch's
            for (uint32_t m = 0; st == BH07_OK && m < accumulate; ++m) {
                src.make(p.seed, (first + k) * accumulate + m, B);
                st = bh07_trainer_accumulate(t, src.batch.data(), B, &l);
            }
            bh07_train_losses a = l;
            if (st == BH07_OK) st = bh07_trainer_apply(t, &a);
            l.grad_norm = a.grad_norm, l.lr = a.lr, l.step = a.step;
        }
        if (st != BH07_OK) {
            int rc = fail("step", bh07_trainer_last_error(t));
            bh07_trainer_free(t);
            return rc;
        }
        const double s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const double rate = double(k + 1) / s, eta = double(steps - l.step) / rate;
        if (!quiet)
            std::fprintf(stderr,
                         "step %llu/%llu  loss %.4f (fm %.4f/%.4f align %.4f norm %.4f rank %.4f)  "
                         "lr %.2e  |g| %.3f  %.2f steps/s  ETA %.0f s\n",
                         (unsigned long long)l.step, (unsigned long long)steps, double(l.total),
                         double(l.fm_prior), double(l.fm_post), double(l.align), double(l.norm),
                         double(l.rank), double(l.lr), double(l.grad_norm), rate, eta);
        if (log)
            std::fprintf(log,
                         "{\"step\": %llu, \"total\": %.7g, \"fm_prior\": %.7g, \"fm_post\": %.7g, "
                         "\"align\": %.7g, \"norm\": %.7g, \"rank\": %.7g, \"lr\": %.7g, "
                         "\"grad_norm\": %.7g, \"seconds\": %.4f}\n",
                         (unsigned long long)l.step, double(l.total), double(l.fm_prior),
                         double(l.fm_post), double(l.align), double(l.norm), double(l.rank),
                         double(l.lr), double(l.grad_norm), s);
    }
    if (log) std::fclose(log);
    if (!save.empty()) {
        if (bh07_trainer_save_state(t, save.c_str()) != BH07_OK) {
            int rc = fail(save.c_str(), bh07_trainer_last_error(t));
            bh07_trainer_free(t);
            return rc;
        }
        if (!quiet) std::fprintf(stderr, "bh07-train: saved %s\n", save.c_str());
    }
    bh07_trainer_free(t);
    return 0;
}
