#include "model/embodiment.h"

#include <cmath>
#include <cstring>

#include "format/gguf.h"

namespace bh07 {

namespace {

const char *const kModeNames[kNormModes] = {"identity", "min_max", "q99", "mean_std", "binary"};

float clamp1(float v) {
    return v < -1.0f ? -1.0f : (v > 1.0f ? 1.0f : v);
}

std::string key(uint32_t e, const char *rest) {
    return "beingh07.embodiment." + std::to_string(e) + "." + rest;
}

Status read_map(const gguf::File &f, uint32_t e, const char *side, uint32_t unified_dim,
                NativeMap *m) {
    std::vector<int32_t> slots, modes;
    const std::string p = std::string(side) + ".";
    BH07_TRY(f.get_i32_array(key(e, (p + "slots").c_str()), &slots));
    BH07_TRY(f.get_i32_array(key(e, (p + "modes").c_str()), &modes));
    BH07_TRY(f.get_f32_array(key(e, (p + "lo").c_str()), &m->lo));
    BH07_TRY(f.get_f32_array(key(e, (p + "hi").c_str()), &m->hi));
    if (modes.size() != slots.size())
        return make_error(BH07_ERR_FORMAT, "embodiment %u: %s.modes has %zu entries, slots %zu", e,
                          side, modes.size(), slots.size());
    m->slot.resize(slots.size());
    m->mode.resize(modes.size());
    for (size_t i = 0; i < slots.size(); ++i) {
        if (slots[i] < 0 || modes[i] < 0 || uint32_t(modes[i]) >= kNormModes)
            return make_error(BH07_ERR_FORMAT,
                              "embodiment %u: %s dimension %zu has slot %d, mode %d (modes are "
                              "0 .. %u)",
                              e, side, i, slots[i], modes[i], kNormModes - 1);
        m->slot[i] = uint32_t(slots[i]);
        m->mode[i] = uint8_t(modes[i]);
    }
    Status st = m->validate(unified_dim, side);
    if (!st.ok()) {
        char ctx[64];
        std::snprintf(ctx, sizeof(ctx), "embodiment %u", e);
        return with_context(st, ctx);
    }
    return Status::Ok();
}

void write_map(gguf::Writer &w, uint32_t e, const char *side, const NativeMap &m) {
    const std::string p = std::string(side) + ".";
    w.add_i32_array(key(e, (p + "slots").c_str()),
                    std::vector<int32_t>(m.slot.begin(), m.slot.end()));
    w.add_i32_array(key(e, (p + "modes").c_str()),
                    std::vector<int32_t>(m.mode.begin(), m.mode.end()));
    w.add_f32_array(key(e, (p + "lo").c_str()), m.lo);
    w.add_f32_array(key(e, (p + "hi").c_str()), m.hi);
}

}  // namespace

const char *norm_mode_name(NormMode m) {
    return uint32_t(m) < kNormModes ? kModeNames[uint32_t(m)] : "?";
}

bool parse_norm_mode(const std::string &name, NormMode *out) {
    for (uint32_t i = 0; i < kNormModes; ++i)
        if (name == kModeNames[i]) {
            *out = NormMode(i);
            return true;
        }
    return false;
}

float NativeMap::forward(uint32_t i, float x) const {
    const float a = lo[i], b = hi[i];
    switch (NormMode(mode[i])) {
        case NormMode::kIdentity:
            return x;
        case NormMode::kMinMax:
            return a != b ? 2.0f * ((x - a) / (b - a)) - 1.0f : 0.0f;
        case NormMode::kQ99:
            return clamp1(a != b ? 2.0f * ((x - a) / (b - a)) - 1.0f : x);
        case NormMode::kMeanStd:
            return b != 0.0f ? (x - a) / b : x;
        case NormMode::kBinary:
            return x > 0.5f ? 1.0f : 0.0f;
    }
    return x;
}

float NativeMap::inverse(uint32_t i, float y) const {
    const float a = lo[i], b = hi[i];
    switch (NormMode(mode[i])) {
        case NormMode::kIdentity:
            return y;
        case NormMode::kMinMax:
        case NormMode::kQ99:
            return (y + 1.0f) / 2.0f * (b - a) + a;
        case NormMode::kMeanStd:
            return y * b + a;
        case NormMode::kBinary:
            return y > 0.5f ? 1.0f : 0.0f;
    }
    return y;
}

Status NativeMap::validate(uint32_t unified_dim, const char *what) const {
    const size_t n = slot.size();
    if (n == 0 || n > unified_dim)
        return make_error(BH07_ERR_FORMAT, "%s has %zu native dimensions (1 .. %u)", what, n,
                          unified_dim);
    if (mode.size() != n || lo.size() != n || hi.size() != n)
        return make_error(BH07_ERR_FORMAT,
                          "%s: %zu slots but %zu modes, %zu lo and %zu hi statistics", what, n,
                          mode.size(), lo.size(), hi.size());
    std::vector<uint8_t> seen(unified_dim, 0);
    for (size_t i = 0; i < n; ++i) {
        if (slot[i] >= unified_dim)
            return make_error(BH07_ERR_FORMAT, "%s dimension %zu maps to slot %u (unified: %u)",
                              what, i, slot[i], unified_dim);
        if (seen[slot[i]]++)
            return make_error(BH07_ERR_FORMAT, "%s: two native dimensions map to slot %u", what,
                              slot[i]);
        if (mode[i] >= kNormModes)
            return make_error(BH07_ERR_FORMAT, "%s dimension %zu has mode %u (0 .. %u)", what, i,
                              unsigned(mode[i]), kNormModes - 1);
        const NormMode m = NormMode(mode[i]);
        if (!std::isfinite(lo[i]) || !std::isfinite(hi[i]))
            return make_error(BH07_ERR_FORMAT, "%s dimension %zu: a statistic is not finite", what,
                              i);
        if ((m == NormMode::kMinMax || m == NormMode::kQ99) && lo[i] > hi[i])
            return make_error(BH07_ERR_FORMAT, "%s dimension %zu (%s): lo %g is above hi %g", what,
                              i, norm_mode_name(m), double(lo[i]), double(hi[i]));
        if (m == NormMode::kMeanStd && hi[i] < 0.0f)
            return make_error(BH07_ERR_FORMAT, "%s dimension %zu (mean_std): std %g is negative",
                              what, i, double(hi[i]));
    }
    return Status::Ok();
}

void Embodiment::state_to_unified(const float *native, float *unified, uint32_t unified_dim) const {
    std::memset(unified, 0, sizeof(float) * unified_dim);
    for (uint32_t i = 0; i < state.dim(); ++i) unified[state.slot[i]] = state.forward(i, native[i]);
}

void Embodiment::actions_to_unified(const float *native, uint32_t rows, float *unified,
                                    uint32_t unified_dim) const {
    const uint32_t n = action.dim();
    for (uint32_t r = 0; r < rows; ++r) {
        float *u = unified + size_t(r) * unified_dim;
        std::memset(u, 0, sizeof(float) * unified_dim);
        for (uint32_t i = 0; i < n; ++i)
            u[action.slot[i]] = action.forward(i, native[size_t(r) * n + i]);
    }
}

void Embodiment::actions_to_native(const float *unified, uint32_t rows, uint32_t unified_dim,
                                   float *native) const {
    const uint32_t n = action.dim();
    for (uint32_t r = 0; r < rows; ++r) {
        const float *u = unified + size_t(r) * unified_dim;
        for (uint32_t i = 0; i < n; ++i)
            native[size_t(r) * n + i] = action.inverse(i, u[action.slot[i]]);
    }
}

Status read_embodiments(const gguf::File &f, uint32_t state_dim, uint32_t action_dim,
                        std::vector<Embodiment> *out) {
    std::vector<Embodiment> list;
    if (f.find("beingh07.embodiment.count")) {
        uint32_t count = 0;
        BH07_TRY(f.get_u32("beingh07.embodiment.count", &count));
        if (count > kMaxEmbodiments)
            return make_error(BH07_ERR_UNSUPPORTED, "%u embodiments (this build takes at most %u)",
                              count, kMaxEmbodiments);
        list.resize(count);
        for (uint32_t e = 0; e < count; ++e) {
            Embodiment &em = list[e];
            BH07_TRY(f.get_string(key(e, "name"), &em.name));
            if (!valid_embodiment_name(em.name))
                return make_error(BH07_ERR_FORMAT,
                                  "embodiment %u: the name must be 1 .. %u printable ASCII bytes "
                                  "without spaces",
                                  e, kMaxEmbodimentName);
            for (uint32_t o = 0; o < e; ++o)
                if (list[o].name == em.name)
                    return make_error(BH07_ERR_FORMAT, "two embodiments are named \"%s\"",
                                      em.name.c_str());
            BH07_TRY(read_map(f, e, "state", state_dim, &em.state));
            BH07_TRY(read_map(f, e, "action", action_dim, &em.action));
        }
    }
    *out = std::move(list);
    return Status::Ok();
}

void write_embodiments(gguf::Writer &w, const std::vector<Embodiment> &list) {
    if (list.empty()) return;
    w.add_u32("beingh07.embodiment.count", uint32_t(list.size()));
    for (uint32_t e = 0; e < list.size(); ++e) {
        w.add_string(key(e, "name"), list[e].name);
        write_map(w, e, "state", list[e].state);
        write_map(w, e, "action", list[e].action);
    }
}

bool valid_embodiment_name(const std::string &name) {
    bool ok = !name.empty() && name.size() <= kMaxEmbodimentName;
    for (char c : name) ok = ok && c > 0x20 && c < 0x7f;
    return ok;
}

bool is_embodiment_key(const std::string &k) {
    return k.rfind("beingh07.embodiment.", 0) == 0;
}

}  // namespace bh07
