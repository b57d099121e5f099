// Buffers carved from an arena (core/arena.h): a pointer and a length, owning nothing.
//
// The trainer plans its memory as the runtime does: every structure that a step needs has a
// carve(Arena &, sizes) function, run once in counting mode (no memory: just the total) and once
// over the real block, with the largest sizes the trainer accepts (bh07_train_params' max_*).
// A step then writes into those buffers, using as much of each as its batch needs, and
// allocates nothing.
#pragma once

#include <cstddef>
#include <cstdint>

#include "core/arena.h"

namespace bh07::train {

template <class T>
struct Span {
    T *p = nullptr;  // nullptr while counting
    size_t n = 0;    // capacity in elements
    T *data() const { return p; }
    size_t size() const { return n; }
    T &operator[](size_t i) const { return p[i]; }
    T *begin() const { return p; }
    T *end() const { return p + n; }
};
using Buf = Span<float>;

template <class T>
Span<T> carve(Arena &a, size_t n) {
    return {a.take<T>(n), n};
}
inline Buf carve_f(Arena &a, size_t n) {
    return carve<float>(a, n);
}

// Plans `a` for whatever fn carves: fn(counting arena), then a's block of that size, then
// fn(a) over it. false: out of memory.
template <class Fn>
bool plan_arena(Arena &a, Fn &&fn) {
    Arena counting;
    fn(counting);
    if (!a.allocate(counting.used())) return false;
    fn(a);
    return true;
}

}  // namespace bh07::train
