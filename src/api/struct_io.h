// The struct_size rule of the C APIs (bh07.h, bh07_train.h), in one place.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "base/status.h"

namespace bh07::api {

// The one struct_size rule, for every struct a caller passes in: struct_size >= the published
// minimum (BH07_*_MIN_SIZE); fields past struct_size keep their defaults (*dst holds them); bytes
// past this library's sizeof(T) (fields of a newer header) must be zero, or the caller relies on
// something this library cannot do.
// The bounds every struct_size must meet, in and out.
inline Status check_struct_size(uint32_t size, size_t min_size, const char *name) {
    if (size > BH07_MAX_STRUCT_SIZE)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "%s.struct_size is %u (at most %d)", name,
                          size, BH07_MAX_STRUCT_SIZE);
    if (size < min_size)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "%s.struct_size is %u, at least %zu: set it to sizeof(%s)", name, size,
                          min_size, name);
    return Status::Ok();
}

template <class T>
Status read_struct(const T *src, size_t min_size, const char *name, T *dst) {
    const uint32_t size = src->struct_size;
    BH07_TRY(check_struct_size(size, min_size, name));
    const uint8_t *bytes = reinterpret_cast<const uint8_t *>(src);
    for (size_t i = sizeof(T); i < size; ++i)
        if (bytes[i] != 0)
            return make_error(BH07_ERR_UNSUPPORTED,
                              "%s has fields this library (ABI %d, sizeof %zu) does not know", name,
                              BH07_ABI_VERSION, sizeof(T));
    std::memcpy(dst, src, size < sizeof(T) ? size : sizeof(T));
    dst->struct_size = uint32_t(sizeof(T));
    return Status::Ok();
}

// ... and for every struct the library fills: struct_size >= the minimum; only the first
// min(struct_size, sizeof(T)) bytes are written, struct_size included (set to that count).
template <class T>
Status write_struct(const T &src, size_t min_size, const char *name, T *dst) {
    const uint32_t size = dst->struct_size;
    BH07_TRY(check_struct_size(size, min_size, name));
    T out = src;
    out.struct_size = size < sizeof(T) ? size : uint32_t(sizeof(T));
    std::memcpy(dst, &out, out.struct_size);
    return Status::Ok();
}

}  // namespace bh07::api
