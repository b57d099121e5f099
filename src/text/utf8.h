// Strict UTF-8: what Python's and Rust's decoders accept, nothing more (no overlong forms, no
// surrogates, nothing above U+10FFFF, no truncated sequences). Text from callers is hostile:
// every tokenizer input passes through utf8_decode before anything else looks at it.
#pragma once

#include <cstddef>
#include <cstdint>

namespace bh07 {

// Decodes n bytes into cps (capacity cap). Returns the number of code points, or -1 when the
// bytes are not valid UTF-8 (*bad_at = the offending byte's offset), or -2 when cap is too small.
// cps == nullptr only validates and counts.
long utf8_decode(const uint8_t *s, size_t n, int32_t *cps, size_t cap, size_t *bad_at);

// Appends the UTF-8 of cp to out (at most 4 bytes); returns the number written.
int utf8_encode(int32_t cp, uint8_t *out);

}  // namespace bh07
