#include "model/embodiment.h"

#include <cmath>
#include <cstring>

namespace bh07 {

namespace {

const char *const kModeNames[kNormModes] = {"identity", "min_max", "q99", "mean_std", "binary"};

float clamp1(float v) {
    return v < -1.0f ? -1.0f : (v > 1.0f ? 1.0f : v);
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

bool valid_embodiment_name(const std::string &name) {
    bool ok = !name.empty() && name.size() <= kMaxEmbodimentName;
    for (char c : name) ok = ok && c > 0x20 && c < 0x7f;
    return ok;
}

}  // namespace bh07
