// Arena: the session's one block of memory. Planning runs the same carving code twice: once in
// counting mode (no memory, just the total), then over the real block, so the size reported is
// exactly what is used and nothing is allocated after creation.
//
// Two kinds of buffer. take() lays buffers one after another: they live as long as the arena.
// take_scratch() asks for a buffer that lives only over steps [first, last] of its owner's
// timeline (a session's: session.h). Counting mode records those requests; plan_scratch() places
// them as TensorFlow Lite Micro's greedy planner does: largest first, each at the lowest offset
// where it overlaps no placed buffer whose lifetime meets its own. The scratch region comes first
// in the block, the take() buffers after it. A real-mode arena given the plan (use_plan) returns
// the same places for the same requests in the same order. Planning allocates nothing (the
// requests sit in the arena object, at most kMaxScratch; further ones are laid out as take()'s).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdlib>

namespace bh07 {

class Arena {
  public:
    static constexpr size_t kAlign = 64;

    Arena() = default;  // counting mode
    ~Arena() {
        if (owned_) std::free(base_);
    }
    Arena(const Arena &) = delete;
    Arena &operator=(const Arena &) = delete;

    // Switches from counting to real mode: takes `bytes` (what a counting pass used) at once.
    bool allocate(size_t bytes) {
        if (bytes == 0) bytes = kAlign;
        void *p = nullptr;
        if (posix_memalign(&p, kAlign, bytes) != 0) return false;
        base_ = static_cast<uint8_t *>(p);
        capacity_ = bytes;
        used_ = 0;
        owned_ = true;
        return true;
    }

    // Switches to real mode over memory the caller owns (aligned to kAlign, at least what a
    // counting pass used); it is never freed here.
    void adopt(void *memory, size_t bytes) {
        base_ = static_cast<uint8_t *>(memory);
        capacity_ = bytes;
        used_ = 0;
        owned_ = false;
    }

    template <class T>
    T *take(size_t count) {
        size_t bytes = (count * sizeof(T) + kAlign - 1) / kAlign * kAlign;
        size_t at = used_;
        used_ += bytes;
        if (!base_) return nullptr;  // counting mode
        return reinterpret_cast<T *>(base_ + at);
    }

    // A buffer live over [first, last] only (see above). nullptr while counting, and for a
    // request the plan does not hold (a carve that differs from the counted one).
    template <class T>
    T *take_scratch(size_t count, int first, int last) {
        const size_t bytes = (count * sizeof(T) + kAlign - 1) / kAlign * kAlign;
        if (!base_) {
            if (n_requests_ == kMaxScratch) return take<T>(count);
            requests_[n_requests_++] = {bytes, first, last, 0};
            requested_ += bytes;
            return nullptr;
        }
        if (next_ >= kMaxScratch) return take<T>(count);
        if (next_ >= n_requests_ || requests_[next_].bytes != bytes) return nullptr;
        return reinterpret_cast<T *>(base_ + requests_[next_++].offset);
    }
    // Counting mode, after the carve: places the scratch requests; used() then includes them.
    void plan_scratch();
    // Real mode, before the carve: the counting arena's placement.
    void use_plan(const Arena &counting) {
        for (size_t i = 0; i < counting.n_requests_; ++i) requests_[i] = counting.requests_[i];
        n_requests_ = counting.n_requests_;
        requested_ = counting.requested_;
        scratch_bytes_ = counting.scratch_bytes_;
        used_ = scratch_bytes_;
        next_ = 0;
    }

    // Bytes of the block: the scratch region (once planned) and the take() buffers.
    size_t used() const { return used_ + (base_ ? 0 : scratch_bytes_); }
    size_t scratch_bytes() const { return scratch_bytes_; }
    // What the scratch buffers would take laid one after another.
    size_t scratch_requested() const { return requested_; }
    size_t capacity() const { return capacity_; }
    bool counting() const { return base_ == nullptr; }

    static constexpr size_t kMaxScratch = 64;

  private:
    struct Request {
        size_t bytes;
        int first, last;
        size_t offset;
    };
    Request requests_[kMaxScratch];
    size_t n_requests_ = 0;
    size_t requested_ = 0, scratch_bytes_ = 0, next_ = 0;
    uint8_t *base_ = nullptr;
    size_t used_ = 0;
    size_t capacity_ = 0;
    bool owned_ = false;
};

}  // namespace bh07
