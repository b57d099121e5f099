// Every tensor the trainer holds, by its checkpoint name: value, gradient and AdamW moments in
// f32, and whether it trains (and takes weight decay: tensors of two or more dimensions).
#pragma once

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

namespace bh07::train {

struct Param {
    std::string name;
    std::vector<uint64_t> shape;
    std::vector<float> value, grad, m, v;
    bool trainable = true;
    size_t size() const { return value.size(); }
    bool decays() const { return shape.size() >= 2; }
};

class ParamStore {
  public:
    // Adds a zero tensor; an existing name is returned as it is.
    Param &add(const std::string &name, const std::vector<uint64_t> &shape);
    Param *find(const std::string &name);
    std::vector<Param> &all() { return params_; }
    // nullptr-safe pointers for binding: the value, and the gradient only when it trains.
    const float *value(const std::string &name);
    float *grad(const std::string &name);

  private:
    std::vector<Param> params_;
    std::unordered_map<std::string, size_t> index_;
};

}  // namespace bh07::train
