// Embodiments: how one robot's native state and action vectors map into the model's unified
// space (DESIGN.md "Unified action space and normalisation"), stored in the model file.
//
// An embodiment has a native state vector (n_s values) and a native action vector (n_a values).
// Native dimension i goes to unified slot slot[i] after normalisation with mode[i] and its two
// statistics (lo[i], hi[i]); unified slots no native dimension maps to are zero. The mapped action
// slots are the embodiment's action mask. The modes are those of Being-H0.5's state/action
// transforms (BeingH/dataset/transform/state_action.py, Normalizer), in float32 as it computes:
//
//   mode      lo, hi     forward (native -> unified)                 inverse (unified -> native)
//   identity  -, -       x                                           y
//   min_max   min, max   2 * ((x - min) / (max - min)) - 1;          (y + 1) / 2 * (max - min) +
//   min
//                        0 where min == max (no clamp)
//   q99       q01, q99   clamp(2 * ((x - q01) / (q99 - q01)) - 1)    (y + 1) / 2 * (q99 - q01) +
//   q01
//                        clamp(x) where q01 == q99; clamp to [-1, 1]
//   mean_std  mean, std  (x - mean) / std; x where std == 0          y * std + mean
//   binary    -, -       x > 0.5 ? 1 : 0                             y > 0.5 ? 1 : 0
//
// GGUF keys, for embodiment e in 0 .. beingh07.embodiment.count-1:
//   beingh07.embodiment.e.name                          string, 1..64 bytes of printable ASCII
//   beingh07.embodiment.e.{state,action}.slots          i32 [n]  unified slot of each native dim
//   beingh07.embodiment.e.{state,action}.modes          i32 [n]  0 identity .. 4 binary (above)
//   beingh07.embodiment.e.{state,action}.{lo,hi}        f32 [n]  the two statistics of each dim
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "base/status.h"

namespace bh07 {

namespace gguf {
class File;
class Writer;
}  // namespace gguf

enum class NormMode : uint8_t { kIdentity = 0, kMinMax = 1, kQ99 = 2, kMeanStd = 3, kBinary = 4 };
constexpr uint32_t kNormModes = 5;
const char *norm_mode_name(NormMode m);                        // "identity", "min_max", ...
bool parse_norm_mode(const std::string &name, NormMode *out);  // false for an unknown name

constexpr uint32_t kMaxEmbodiments = 64;     // BH07_MAX_EMBODIMENTS
constexpr uint32_t kMaxEmbodimentName = 64;  // bytes
// 1 .. kMaxEmbodimentName printable ASCII bytes without spaces.
bool valid_embodiment_name(const std::string &name);

// One side (state or action) of an embodiment: per native dimension.
struct NativeMap {
    std::vector<uint32_t> slot;
    std::vector<uint8_t> mode;  // NormMode
    std::vector<float> lo, hi;
    uint32_t dim() const { return uint32_t(slot.size()); }
    float forward(uint32_t i, float x) const;  // native value i -> unified
    float inverse(uint32_t i, float y) const;  // unified value of slot[i] -> native
    // Checks sizes, slots (< unified_dim, no slot twice), modes and statistics (finite;
    // lo <= hi for min_max and q99; std >= 0 for mean_std). what: "state" or "action".
    Status validate(uint32_t unified_dim, const char *what) const;
};

struct Embodiment {
    std::string name;
    NativeMap state, action;

    // native [state.dim()] -> unified [unified_dim]: every slot written.
    void state_to_unified(const float *native, float *unified, uint32_t unified_dim) const;
    // rows x native [action.dim()] -> rows x unified [unified_dim]: every slot written.
    void actions_to_unified(const float *native, uint32_t rows, float *unified,
                            uint32_t unified_dim) const;
    // rows x unified [unified_dim] -> rows x native [action.dim()].
    void actions_to_native(const float *unified, uint32_t rows, uint32_t unified_dim,
                           float *native) const;
};

// All embodiments of a file (none when it has no beingh07.embodiment.count), validated against
// the model's unified widths: bounded count, unique names, every NativeMap::validate.
Status read_embodiments(const gguf::File &f, uint32_t state_dim, uint32_t action_dim,
                        std::vector<Embodiment> *out);
void write_embodiments(gguf::Writer &w, const std::vector<Embodiment> &list);
// True for the keys write_embodiments writes (a rewrite drops them before adding new ones).
bool is_embodiment_key(const std::string &key);

}  // namespace bh07
