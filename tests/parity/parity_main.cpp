// Replays the reference scenario written by tests/reference/golden.py on a converted model and
// compares every intermediate the golden holds. Exit 0 when all are within tolerance.
//
//   bh07_parity MODEL.gguf GOLDEN_DIR (--abs TOL | --rel TOL) [--threads N]
// --abs: max |bh07 - ref| <= TOL;  --rel: max |bh07 - ref| / max |ref| <= TOL (per array).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "model/model.h"
#include "session/session.h"
#include "tools/json.h"

using namespace bh07;

namespace {

std::string slurp(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

std::vector<float> load_f32(const std::string &dir, const std::string &name) {
    std::string b = slurp(dir + "/" + name + ".f32");
    std::vector<float> v(b.size() / 4);
    std::memcpy(v.data(), b.data(), v.size() * 4);
    return v;
}

struct Checker {
    bool rel;
    double tol;
    int failures = 0;
    void compare(const char *what, const float *got, const float *ref, size_t n) {
        double max_err = 0, max_ref = 0;
        for (size_t i = 0; i < n; ++i) {
            double e = std::fabs(double(got[i]) - double(ref[i]));
            if (!(e <= max_err)) max_err = std::isnan(e) ? INFINITY : e;
            max_ref = std::fmax(max_ref, std::fabs(double(ref[i])));
        }
        double score = rel ? max_err / (max_ref > 0 ? max_ref : 1) : max_err;
        bool ok = score <= tol;
        failures += ok ? 0 : 1;
        std::printf("%-16s n=%-7zu max|err|=%.3e max|ref|=%.3e %s=%.3e  %s\n", what, n, max_err,
                    max_ref, rel ? "rel" : "abs", score, ok ? "ok" : "FAIL");
    }
};

int die(const Status &st) {
    std::fprintf(stderr, "bh07_parity: %s\n", st.message);
    return 2;
}

}  // namespace

int main(int argc, char **argv) {
    if (argc < 5) {
        std::fprintf(stderr,
                     "usage: bh07_parity MODEL.gguf GOLDEN_DIR (--abs|--rel) TOL [--threads N]\n");
        return 2;
    }
    std::string model_path = argv[1], dir = argv[2];
    Checker ck{std::strcmp(argv[3], "--rel") == 0, std::atof(argv[4])};
    int threads = argc > 6 ? std::atoi(argv[6]) : 2;

    std::string mtext = slurp(dir + "/manifest.json");
    json::Value man;
    Status st = json::parse(mtext.data(), mtext.size(), &man);
    if (!st.ok()) return die(st);

    std::unique_ptr<Model> model;
    st = Model::load(model_path.c_str(), true, &model);
    if (!st.ok()) return die(st);
    std::unique_ptr<Session> s;
    st = Session::create(*model, threads, 0, &s);
    if (!st.ok()) return die(st);
    const HParams &hp = model->hp();

    std::vector<int32_t> text;
    for (const auto &t : man.get("text")->arr) text.push_back(int32_t(t.num));
    if (const json::Value *task = man.get("task")) {
        // Official prompt: the task goes in as text; the model's template and tokenizer must give
        // the ids the reference took from Hugging Face's tokenizer for the formatted instruction.
        if (!model->tokenizer())
            return die(make_error(BH07_ERR_STATE, "the model has no tokenizer"));
        std::string formatted = hp.instruction_template;
        formatted.replace(formatted.find(kTaskPlaceholder), std::strlen(kTaskPlaceholder),
                          task->str);
        std::vector<int32_t> ids(formatted.size() + 1);
        size_t n_ids = 0;
        st = model->tokenizer()->encode_allocating(formatted.data(), formatted.size(), ids.data(),
                                                   ids.size(), &n_ids);
        if (!st.ok()) return die(st);
        ids.resize(n_ids);
        if (ids != text) {
            std::printf("instruction ids differ from the reference's (%zu vs %zu tokens)\nFAILED\n",
                        ids.size(), text.size());
            return 1;
        }
        std::printf("instruction: \"%s\" -> %zu ids, equal to Hugging Face's\n", formatted.c_str(),
                    ids.size());
        if (!(st = s->push_text(task->str.c_str())).ok()) return die(st);
    } else if (!(st = s->push_tokens(text.data(), text.size())).ok()) {
        return die(st);
    }
    for (const auto &im : man.get("images")->arr) {
        std::string px = slurp(dir + "/" + im.get("file")->str);
        st = s->push_image(uint32_t(im.get("view")->num), uint32_t(im.get("width")->num),
                           uint32_t(im.get("height")->num), 0,
                           reinterpret_cast<const uint8_t *>(px.data()));
        if (!st.ok()) return die(st);
    }
    std::vector<float> vit = load_f32(dir, "vit_hidden");
    ck.compare("vit_hidden", s->last_vit_hidden(), vit.data(), vit.size());

    std::vector<float> frames = load_f32(dir, "frame_tokens");
    const size_t frame = size_t(hp.vit.tokens_per_frame()) * hp.llm.und_dim;
    std::vector<float> got(frames.size());
    for (uint32_t h = 0; h < hp.window_tubelets(); ++h)
        for (uint32_t v = 0; v < hp.n_views; ++v)
            std::memcpy(got.data() + (size_t(h) * hp.n_views + v) * frame, s->window_frame(v, h),
                        frame * sizeof(float));
    ck.compare("frame_tokens", got.data(), frames.data(), frames.size());

    std::vector<float> state = load_f32(dir, "state"), noise = load_f32(dir, "noise"),
                       prefix = load_f32(dir, "prefix");
    if (!(st = s->push_state(state.data(), state.size())).ok()) return die(st);
    if (!(st = s->forward_latents()).ok()) return die(st);
    std::vector<float> ref = load_f32(dir, "latents");
    if (hp.n_latents == 0) {
        std::printf("latents: none (the model has no latent queries)\n");
    } else {
        got.resize(ref.size());
        if (!(st = s->get_latents(got.data(), got.size())).ok()) return die(st);
        ck.compare("latents", got.data(), ref.data(), ref.size());
    }

    const size_t n = size_t(hp.chunk_len) * hp.action_dim;
    got.resize(n);
    if (!(st = s->sample_actions(1, 0, noise.data(), nullptr, 0, got.data(), n)).ok())
        return die(st);
    for (size_t i = 0; i < n; ++i) got[i] -= noise[i];  // one Euler step of dt = 1: x1 - x0 = v
    ref = load_f32(dir, "velocity");
    ck.compare("velocity", got.data(), ref.data(), n);

    uint32_t steps = uint32_t(man.get("steps")->num);
    if (!(st = s->sample_actions(steps, 0, noise.data(), nullptr, 0, got.data(), n)).ok())
        return die(st);
    ref = load_f32(dir, "actions");
    ck.compare("actions", got.data(), ref.data(), n);

    const uint32_t d = uint32_t(prefix.size() / hp.action_dim);
    if (!(st = s->sample_actions(3, 0, noise.data(), prefix.data(), d, got.data(), n)).ok())
        return die(st);
    ref = load_f32(dir, "actions_prefix");
    ck.compare("actions_prefix", got.data(), ref.data(), n);
    if (std::memcmp(got.data(), prefix.data(), prefix.size() * sizeof(float)) != 0) {
        std::printf("prefix rows are not exactly the prefix  FAIL\n");
        ++ck.failures;
    }
    std::printf("%s: %d failure(s)\n", ck.failures ? "FAILED" : "PASSED", ck.failures);
    return ck.failures ? 1 : 0;
}
