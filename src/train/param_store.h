// Every tensor the trainer holds, by its checkpoint name: value, gradient and AdamW moments in
// f32, and whether it trains (and takes weight decay: tensors of two or more dimensions).
//
// Memory: the tensors are declared first (add), then plan() lays them out in four arenas —
// values, gradients, first and second moments — each one block. Tensors declared `fixed` (the
// frozen future encoder: never trained, whatever set_trainable says) get no gradient or moments.
#pragma once

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/arena.h"
#include "train/buffers.h"

namespace bh07::train {

struct Param {
    std::string name;
    std::vector<uint64_t> shape;
    Buf value, grad, m, v;  // grad, m, v: empty for a fixed tensor
    bool trainable = true;
    bool fixed = false;
    size_t count = 0;
    size_t size() const { return count; }
    bool decays() const { return shape.size() >= 2; }
};

// Bytes of the four arenas.
struct ParamMemory {
    size_t values = 0, grads = 0, moments = 0;
};

class ParamStore {
  public:
    // Adds a tensor (before plan); an existing name is returned as it is.
    Param &add(const std::string &name, const std::vector<uint64_t> &shape);
    // Allocates the arenas (zeros) and points every tensor into them; once. false: out of memory.
    bool plan();
    bool planned() const { return planned_; }
    ParamMemory memory() const { return memory_; }
    Param *find(const std::string &name);
    std::vector<Param> &all() { return params_; }
    // nullptr-safe pointers for binding: the value, and the gradient only when it trains.
    const float *value(const std::string &name);
    float *grad(const std::string &name);

  private:
    std::vector<Param> params_;
    std::unordered_map<std::string, size_t> index_;
    Arena values_, grads_, m_, v_;
    ParamMemory memory_;
    bool planned_ = false;
};

}  // namespace bh07::train
