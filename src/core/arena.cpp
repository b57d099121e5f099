#include "core/arena.h"

#include <algorithm>

namespace bh07 {

void Arena::plan_scratch() {
    size_t order[kMaxScratch], placed[kMaxScratch], n_placed = 0;  // placed: sorted by offset
    for (size_t i = 0; i < n_requests_; ++i) order[i] = i;
    // Largest first, ties in request order, so the plan is the same on every run (an insertion
    // sort: std::stable_sort may take heap memory, and there are at most kMaxScratch).
    for (size_t i = 1; i < n_requests_; ++i)
        for (size_t j = i; j > 0 && requests_[order[j]].bytes > requests_[order[j - 1]].bytes; --j)
            std::swap(order[j], order[j - 1]);
    scratch_bytes_ = 0;
    for (size_t k = 0; k < n_requests_; ++k) {
        Request &r = requests_[order[k]];
        size_t at = 0, slot = 0;
        for (size_t j = 0; j < n_placed; ++j) {  // by offset: the first gap that holds r
            const Request &p = requests_[placed[j]];
            if (p.last < r.first || r.last < p.first) continue;  // never live together
            if (p.offset >= at + r.bytes) break;
            at = std::max(at, p.offset + p.bytes);
        }
        r.offset = at;
        while (slot < n_placed && requests_[placed[slot]].offset <= at) ++slot;
        std::copy_backward(placed + slot, placed + n_placed, placed + n_placed + 1);
        placed[slot] = order[k];
        ++n_placed;
        scratch_bytes_ = std::max(scratch_bytes_, at + r.bytes);
    }
}

}  // namespace bh07
