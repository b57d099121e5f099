#include "train/param_store.h"

namespace bh07::train {

Param &ParamStore::add(const std::string &name, const std::vector<uint64_t> &shape) {
    auto it = index_.find(name);
    if (it != index_.end()) return params_[it->second];
    Param p;
    p.name = name;
    p.shape = shape;
    uint64_t n = 1;
    for (uint64_t d : shape) n *= d;
    p.value.assign(size_t(n), 0.0f);
    p.grad.assign(size_t(n), 0.0f);
    p.m.assign(size_t(n), 0.0f);
    p.v.assign(size_t(n), 0.0f);
    index_[name] = params_.size();
    params_.push_back(std::move(p));
    return params_.back();
}

Param *ParamStore::find(const std::string &name) {
    auto it = index_.find(name);
    return it == index_.end() ? nullptr : &params_[it->second];
}

const float *ParamStore::value(const std::string &name) {
    Param *p = find(name);
    return p ? p->value.data() : nullptr;
}

float *ParamStore::grad(const std::string &name) {
    Param *p = find(name);
    return p && p->trainable ? p->grad.data() : nullptr;
}

}  // namespace bh07::train
