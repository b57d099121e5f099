#include "train/data/dataset.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace bh07::train::data {

namespace {

constexpr uint64_t kMaxSteps = uint64_t(1) << 31;  // windows of the whole dataset
constexpr uint64_t kMaxSide = 4096;                // image height and width
constexpr uint64_t kMaxColumns = 4096;             // state or action columns of one key
constexpr uint32_t kMaxTextIds = 8192;

// numpy.percentile's default (linear between the two nearest ranks) of v (reordered).
float percentile(std::vector<float> &v, double q) {
    const double pos = q / 100.0 * double(v.size() - 1);
    const size_t lo = size_t(std::floor(pos)), hi = std::min(lo + 1, v.size() - 1);
    std::nth_element(v.begin(), v.begin() + long(lo), v.end());
    const float a = v[lo];
    std::nth_element(v.begin(), v.begin() + long(hi), v.end());
    const float b = v[hi];
    return float(double(a) + (double(b) - double(a)) * (pos - double(lo)));
}

// Statistics of `slots` columns; column(c, &values) gathers a used column's values.
SlotStats slot_stats(uint32_t slots, const std::vector<uint8_t> &used,
                     const std::function<void(uint32_t, std::vector<float> *)> &column) {
    SlotStats s;
    s.mean.assign(slots, 0.0f), s.std.assign(slots, 1.0f), s.p01.assign(slots, 0.0f);
    s.p99.assign(slots, 0.0f), s.min.assign(slots, 0.0f), s.max.assign(slots, 0.0f);
    s.used = used;
    std::vector<float> v;
    for (uint32_t c = 0; c < slots; ++c) {
        if (!used[c]) continue;
        column(c, &v);
        if (v.empty()) continue;
        double sum = 0, sq = 0;
        for (float x : v) sum += x;
        const double mean = sum / double(v.size());
        for (float x : v) sq += (double(x) - mean) * (double(x) - mean);
        s.mean[c] = float(mean), s.std[c] = float(std::sqrt(sq / double(v.size())));
        s.p01[c] = percentile(v, 1.0), s.p99[c] = percentile(v, 99.0);
        s.min[c] = *std::min_element(v.begin(), v.end());
        s.max[c] = *std::max_element(v.begin(), v.end());
    }
    return s;
}

// Native dimension i of `side` in unified slot `slot`, normalised with mode and the slot's stats.
void add_dim(NativeMap *side, uint32_t slot, NormMode mode, const SlotStats &st) {
    float lo = 0, hi = 0;
    if (mode == NormMode::kMinMax) lo = st.min[slot], hi = st.max[slot];
    if (mode == NormMode::kQ99) lo = st.p01[slot], hi = st.p99[slot];
    if (mode == NormMode::kMeanStd) lo = st.mean[slot], hi = st.std[slot];
    side->slot.push_back(slot);
    side->mode.push_back(uint8_t(mode));
    side->lo.push_back(lo);
    side->hi.push_back(hi);
}

}  // namespace

std::string Dataset::open(const std::string &path, const Mapping &map, const ModelShape &shape,
                          const Tokenize &tokenize, std::unique_ptr<Dataset> *out) {
    std::unique_ptr<Hdf5File> f;
    std::string err = Hdf5File::open(path, &f);
    if (!err.empty()) return err;
    std::unique_ptr<Dataset> ds(new Dataset());
    ds->path_ = path, ds->map_ = map, ds->shape_ = shape;
    std::vector<std::string> names;
    err = f->list("data", &names);
    if (!err.empty()) return path + ": " + err;
    if (names.empty()) return path + ": the data group has no demos";
    const uint32_t V = shape.n_views, Sd = shape.state_dim;
    ds->view_w_.assign(V, 0), ds->view_h_.assign(V, 0), ds->state_used_.assign(Sd, 0);
    std::vector<uint8_t> action_used(shape.action_dim, 0);
    std::string group_text;
    bool group_has_text = false;
    if (!map.instruction.empty()) {
        err = f->attribute("data", map.instruction, &group_has_text, &group_text);
        if (!err.empty()) return path + ": " + err;
    }
    uint64_t steps = 0, action_cols = 0;
    std::vector<uint64_t> key_cols(map.state.size(), 0);  // the first demo's, for all
    for (const std::string &name : names) {
        const std::string g = "data/" + name + "/";
        auto bad = [&](const std::string &what) { return path + ": " + name + ": " + what; };
        Demo d;
        d.name = name;
        std::vector<uint64_t> dims;
        bool is_float = false;
        size_t bytes = 0;
        // actions [L, A] (or [L])
        err = f->shape(g + map.actions_key, &dims, &is_float, &bytes);
        if (!err.empty()) return bad(map.actions_key + ": " + err);
        if (dims.size() > 2) return bad(map.actions_key + ": not [L, A]");
        const uint64_t L = dims[0], A = dims.size() == 2 ? dims[1] : 1;
        if (L == 0) return bad(map.actions_key + ": an empty demo");
        if (L > kMaxSteps || A == 0 || A > kMaxColumns)
            return bad(map.actions_key + ": implausible shape");
        if (action_cols && A != action_cols)
            return bad(map.actions_key + ": " + std::to_string(A) + " columns, the first demo " +
                       std::to_string(action_cols));
        action_cols = A;
        if (map.action_slot + A > shape.action_dim)
            return bad(map.actions_key + ": " + std::to_string(A) + " columns from slot " +
                       std::to_string(map.action_slot) + " pass the model's " +
                       std::to_string(shape.action_dim) + " action slots");
        steps += L;
        if (steps > kMaxSteps) return path + ": more than 2^31 steps";
        d.length = uint32_t(L), d.action_cols = uint32_t(A);
        d.actions.resize(size_t(L * A));
        err = f->read_f32(g + map.actions_key, 0, L, d.actions.data());
        if (!err.empty()) return bad(err);
        for (float x : d.actions)
            if (!std::isfinite(x)) return bad(map.actions_key + ": NaN or Inf");
        for (uint64_t c = 0; c < A; ++c) action_used[map.action_slot + c] = 1;
        // state keys [L] or [L, D] into their slots
        d.state.assign(size_t(L) * Sd, 0.0f);
        std::vector<uint8_t> taken(Sd, 0);
        for (size_t k = 0; k < map.state.size(); ++k) {
            const auto &key = map.state[k];
            const std::string p = g + "obs/" + key.first;
            err = f->shape(p, &dims, &is_float, &bytes);
            if (!err.empty()) return bad("obs/" + key.first + ": " + err);
            const uint64_t D = dims.size() == 2 ? dims[1] : 1;
            if (dims.size() > 2 || dims[0] != L || D > kMaxColumns)
                return bad("obs/" + key.first + ": not [" + std::to_string(L) + ", D] like the " +
                           "actions");
            if (key.second + D > Sd)
                return bad("obs/" + key.first + ": " + std::to_string(D) + " columns from slot " +
                           std::to_string(key.second) + " pass the model's " + std::to_string(Sd) +
                           " state slots");
            if (key_cols[k] && key_cols[k] != D)
                return bad("obs/" + key.first + ": " + std::to_string(D) +
                           " columns, the first demo " + std::to_string(key_cols[k]));
            key_cols[k] = D;
            for (uint64_t c = 0; c < D; ++c) {
                if (taken[key.second + c])
                    return bad("obs/" + key.first + ": state slot " +
                               std::to_string(key.second + c) + " is another key's too");
                taken[key.second + c] = 1;
            }
            std::vector<float> v(size_t(L * D));
            err = f->read_f32(p, 0, L, v.data());
            if (!err.empty()) return bad(err);
            for (uint64_t r = 0; r < L; ++r)
                for (uint64_t c = 0; c < D; ++c) {
                    const float x = v[size_t(r * D + c)];
                    if (!std::isfinite(x)) return bad("obs/" + key.first + ": NaN or Inf");
                    d.state[size_t(r) * Sd + key.second + c] = x;
                }
            for (uint64_t c = 0; c < D; ++c) ds->state_used_[key.second + c] = 1;
        }
        // cameras: uint8 [L, H, W, 3], one size per view across demos
        for (uint32_t v = 0; v < V; ++v) {
            const std::string p = "obs/" + map.views[v];
            err = f->shape(g + p, &dims, &is_float, &bytes);
            if (!err.empty()) return bad(p + ": " + err);
            if (dims.size() != 4 || dims[0] != L || dims[3] != 3 || is_float || bytes != 1)
                return bad(p + ": not uint8 [" + std::to_string(L) + ", H, W, 3]");
            if (dims[1] == 0 || dims[2] == 0 || dims[1] > kMaxSide || dims[2] > kMaxSide)
                return bad(p + ": images of 1 .. 4096 pixels a side");
            if (ds->view_w_[v] == 0)
                ds->view_w_[v] = uint32_t(dims[2]), ds->view_h_[v] = uint32_t(dims[1]);
            if (ds->view_w_[v] != dims[2] || ds->view_h_[v] != dims[1])
                return bad(p + ": another image size than the first demo's");
        }
        // the instruction
        if (!map.instruction.empty()) {
            bool found = false;
            std::string text;
            err = f->attribute("data/" + name, map.instruction, &found, &text);
            if (!err.empty()) return bad(err);
            if (!found && !group_has_text)
                return bad("no '" + map.instruction + "' attribute (nor on the data group)");
            err = tokenize(found ? text : group_text, &d.text);
            if (!err.empty()) return bad("instruction: " + err);
            if (d.text.size() > kMaxTextIds) return bad("instruction: more than 8192 ids");
            ds->max_text_ = std::max(ds->max_text_, uint32_t(d.text.size()));
        }
        ds->demos_.push_back(std::move(d));
    }
    for (uint32_t i = 0; i < uint32_t(ds->demos_.size()); ++i)
        for (uint32_t t = 0; t < ds->demos_[i].length; ++t) ds->windows_.push_back({i, t});
    const Dataset &self = *ds;
    ds->state_stats_ = slot_stats(Sd, ds->state_used_, [&](uint32_t c, std::vector<float> *v) {
        v->clear();
        for (const Demo &d : self.demos_)
            for (uint32_t r = 0; r < d.length; ++r) v->push_back(d.state[size_t(r) * Sd + c]);
    });
    ds->action_stats_ =
        slot_stats(shape.action_dim, action_used, [&](uint32_t c, std::vector<float> *v) {
            v->clear();
            const uint32_t col = c - map.action_slot;
            for (const Demo &d : self.demos_)
                for (uint32_t r = 0; r < d.length; ++r)
                    v->push_back(d.actions[size_t(r) * d.action_cols + col]);
        });
    // The embodiment, then the values normalised with it (statistics of the raw values above).
    Embodiment &e = ds->embodiment_;
    e.name = map.embodiment;
    for (size_t k = 0; k < map.state.size(); ++k)
        for (uint64_t c = 0; c < key_cols[k]; ++c)
            add_dim(&e.state, map.state[k].second + uint32_t(c), map.state_mode(map.state[k].first),
                    ds->state_stats_);
    const uint32_t A = ds->demos_.front().action_cols;
    for (uint32_t c = 0; c < A; ++c)
        add_dim(&e.action, map.action_slot + c, map.actions_mode(), ds->action_stats_);
    for (const NativeMap *m : {&e.state, &e.action}) {
        if (m->dim() == 0) continue;  // no state keys: nothing to map
        const Status vs = m->validate(m == &e.state ? Sd : shape.action_dim, "statistics");
        if (!vs.ok()) return path + ": " + vs.message;
    }
    for (Demo &d : ds->demos_) {
        for (uint32_t r = 0; r < d.length; ++r) {
            float *st = d.state.data() + size_t(r) * Sd;
            for (uint32_t i = 0; i < e.state.dim(); ++i)
                st[e.state.slot[i]] = e.state.forward(i, st[e.state.slot[i]]);
            float *ac = d.actions.data() + size_t(r) * A;
            for (uint32_t i = 0; i < A; ++i) ac[i] = e.action.forward(i, ac[i]);
            for (uint32_t i = 0; i < Sd; ++i)
                if (!(std::fabs(st[i]) <= BH07_MAX_INPUT_MAGNITUDE))
                    return path + ": demo " + d.name + ": state slot " + std::to_string(i) +
                           " normalises past 1e6 (a std or range near 0?)";
            for (uint32_t i = 0; i < A; ++i)
                if (!(std::fabs(ac[i]) <= BH07_MAX_INPUT_MAGNITUDE))
                    return path + ": demo " + d.name + ": action column " + std::to_string(i) +
                           " normalises past 1e6 (a std or range near 0?)";
        }
    }
    *out = std::move(ds);
    return "";
}

void Dataset::shape_buffers(SampleBuffers *b) const {
    const uint32_t V = shape_.n_views, H = shape_.n_frames, nf = map_.n_future(shape_);
    b->frames.resize(size_t(V) * H), b->frame_w.resize(b->frames.size());
    b->frame_h.resize(b->frames.size());
    for (uint32_t i = 0; i < V * H; ++i) {
        const uint32_t v = i % V;
        b->frames[i].resize(size_t(view_w_[v]) * view_h_[v] * 3);
        b->frame_w[i] = view_w_[v], b->frame_h[i] = view_h_[v];
    }
    b->future.resize(nf), b->future_w.resize(nf), b->future_h.resize(nf);
    for (uint32_t i = 0; i < nf; ++i) {
        const uint32_t v = i % V;
        b->future[i].resize(size_t(view_w_[v]) * view_h_[v] * 3);
        b->future_w[i] = view_w_[v], b->future_h[i] = view_h_[v];
    }
    b->text.reserve(max_text_);
    b->state.resize(shape_.state_dim);
    b->actions.resize(size_t(shape_.chunk_len) * shape_.action_dim);
    b->mask.resize(b->actions.size());
}

void Dataset::window(size_t i, uint32_t *demo, uint32_t *t) const {
    *demo = windows_[i].first, *t = windows_[i].second;
}

std::string Dataset::fill(size_t i, Hdf5File &f, SampleBuffers *b) const {
    const Demo &d = demos_[windows_[i].first];
    const uint32_t t = windows_[i].second, V = shape_.n_views, H = shape_.n_frames;
    const uint32_t T = shape_.chunk_len, A = shape_.action_dim, L = d.length;
    const std::string g = "data/" + d.name + "/obs/";
    for (uint32_t fr = 0; fr < H; ++fr) {
        const uint64_t back = uint64_t(H - 1 - fr) * map_.frame_stride;
        const uint64_t step = back > t ? 0 : t - back;
        for (uint32_t v = 0; v < V; ++v) {
            const std::string err =
                f.read_u8(g + map_.views[v], step, 1, b->frames[size_t(fr) * V + v].data());
            if (!err.empty()) return path_ + ": " + d.name + ": " + err;
        }
    }
    for (size_t o = 0; o < map_.future.size(); ++o)
        for (uint32_t v = 0; v < V; ++v) {
            const uint64_t step = std::min<uint64_t>(uint64_t(t) + map_.future[o], L - 1);
            const std::string err =
                f.read_u8(g + map_.views[v], step, 1, b->future[o * V + v].data());
            if (!err.empty()) return path_ + ": " + d.name + ": " + err;
        }
    b->text = d.text;
    std::memcpy(b->state.data(), &d.state[size_t(t) * shape_.state_dim],
                sizeof(float) * shape_.state_dim);
    std::fill(b->actions.begin(), b->actions.end(), 0.0f);
    std::fill(b->mask.begin(), b->mask.end(), 0.0f);
    for (uint32_t r = 0; r < T && t + r < L; ++r)
        for (uint32_t c = 0; c < d.action_cols; ++c) {
            b->actions[size_t(r) * A + map_.action_slot + c] =
                d.actions[size_t(t + r) * d.action_cols + c];
            b->mask[size_t(r) * A + map_.action_slot + c] = 1.0f;
        }
    return "";
}

}  // namespace bh07::train::data
