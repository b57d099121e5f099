// Arena: the session's one block of memory. Planning runs the same carving code twice: once in
// counting mode (no memory, just the total), then over the real block, so the size reported is
// exactly what is used and nothing is allocated after creation.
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

    size_t used() const { return used_; }
    size_t capacity() const { return capacity_; }
    bool counting() const { return base_ == nullptr; }

  private:
    uint8_t *base_ = nullptr;
    size_t used_ = 0;
    size_t capacity_ = 0;
    bool owned_ = false;
};

}  // namespace bh07
