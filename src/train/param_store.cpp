#include "train/param_store.h"

#include <algorithm>

namespace bh07::train {

Param &ParamStore::add(const std::string &name, const std::vector<uint64_t> &shape) {
    auto it = index_.find(name);
    if (it != index_.end()) return params_[it->second];
    Param p;
    p.name = name;
    p.shape = shape;
    uint64_t n = 1;
    for (uint64_t d : shape) n *= d;
    p.count = size_t(n);
    index_[name] = params_.size();
    params_.push_back(std::move(p));
    return params_.back();
}

bool ParamStore::plan() {
    if (planned_) return true;
    // Counting pass, then the blocks, then the same carving over them.
    Arena cv, cg, cm, cw;
    for (const Param &p : params_) {
        cv.take<float>(p.count);
        if (!p.fixed) cg.take<float>(p.count), cm.take<float>(p.count), cw.take<float>(p.count);
    }
    if (!values_.allocate(cv.used()) || !grads_.allocate(cg.used()) || !m_.allocate(cm.used()) ||
        !v_.allocate(cw.used()))
        return false;
    for (Param &p : params_) {
        p.value = carve_f(values_, p.count);
        if (!p.fixed)
            p.grad = carve_f(grads_, p.count), p.m = carve_f(m_, p.count),
            p.v = carve_f(v_, p.count);
        for (Buf *b : {&p.value, &p.grad, &p.m, &p.v}) std::fill(b->begin(), b->end(), 0.0f);
    }
    memory_.values = values_.capacity(), memory_.grads = grads_.capacity();
    memory_.moments = m_.capacity() + v_.capacity();
    planned_ = true;
    return true;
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
    return p && p->trainable && !p->fixed ? p->grad.data() : nullptr;
}

}  // namespace bh07::train
