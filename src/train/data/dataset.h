// A recorded dataset in the robomimic / LIBERO HDF5 layout, cut into training windows:
//
//   data/<demo>/obs/<camera>   uint8 [L, H, W, 3]    one per view (the mapping names them)
//   data/<demo>/obs/<key>      numbers [L] or [L, D] the state keys of the mapping
//   data/<demo>/actions        numbers [L, A]
//   instruction: a string attribute of the demo, else of the data group
//
// States and actions are normalised as the mapping says (normalize*), with the statistics of the
// whole dataset's raw values; the embodiment that undoes it goes with the exported model.
//
// Window (demo, t), for every step t of every demo: the model's H frames per view ending at t,
// `frame_stride` apart (steps before the demo's start repeat its first frame), oldest first; the
// future frames at t + each mapped offset (past the end: the last frame); the state at t; the
// actions t .. t+T-1 in the mapped slots, rows past the demo's end zero and masked out, slots the
// data does not fill masked out.
//
// States and actions are read once at open (for the statistics too); images are read per window
// from the caller's own file handle (fill), so a loader thread can read ahead.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "train/data/hdf5_file.h"
#include "train/data/mapping.h"

namespace bh07::train::data {

// Per unified slot, over every step of every demo (as LeRobot and openpi compute them).
struct SlotStats {
    std::vector<float> mean, std, p01, p99, min, max;  // [slots]
    std::vector<uint8_t> used;                         // 1 where the data fills the slot
};

// One sample's memory: images as the trainer's C API takes them (views of `rgb`).
struct SampleBuffers {
    std::vector<std::vector<uint8_t>> frames, future;  // [n_frames * n_views], [n_future]
    std::vector<uint32_t> frame_w, frame_h, future_w, future_h;
    std::vector<int32_t> text;
    std::vector<float> state, actions, mask;  // [state_dim], [T * action_dim] x2
};

class Dataset {
  public:
    using Tokenize = std::function<std::string(const std::string &, std::vector<int32_t> *)>;
    // Reads and checks every demo; tokenize turns an instruction into ids (unused when the
    // mapping has none). "" or what is wrong, naming the demo and the key.
    static std::string open(const std::string &path, const Mapping &map, const ModelShape &shape,
                            const Tokenize &tokenize, std::unique_ptr<Dataset> *out);

    const std::string &path() const { return path_; }
    size_t windows() const { return windows_.size(); }
    size_t demos() const { return demos_.size(); }
    uint32_t max_text() const { return max_text_; }
    const SlotStats &state_stats() const { return state_stats_; }
    const SlotStats &action_stats() const { return action_stats_; }
    // The mapping's embodiment with the data's statistics (of the raw values). States and actions
    // are served normalised with it (identity: as recorded).
    const Embodiment &embodiment() const { return embodiment_; }
    // Sizes the buffers for any window (once).
    void shape_buffers(SampleBuffers *b) const;
    // Window i into b (shaped), images read through f: "" or what is wrong.
    std::string fill(size_t i, Hdf5File &f, SampleBuffers *b) const;
    // (demo index, step) of window i.
    void window(size_t i, uint32_t *demo, uint32_t *t) const;

  private:
    struct Demo {
        std::string name;
        uint32_t length = 0, action_cols = 0;
        std::vector<float> actions;  // [length, action_cols]
        std::vector<float> state;    // [length, state_dim] unified
        std::vector<int32_t> text;
    };
    std::string path_;
    Mapping map_;
    ModelShape shape_;
    std::vector<Demo> demos_;
    std::vector<uint32_t> view_w_, view_h_;
    std::vector<uint8_t> state_used_;
    std::vector<std::pair<uint32_t, uint32_t>> windows_;
    uint32_t max_text_ = 0;
    SlotStats state_stats_, action_stats_;
    Embodiment embodiment_;
};

}  // namespace bh07::train::data
