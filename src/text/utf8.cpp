#include "text/utf8.h"

namespace bh07 {

long utf8_decode(const uint8_t *s, size_t n, int32_t *cps, size_t cap, size_t *bad_at) {
    size_t count = 0;
    for (size_t i = 0; i < n;) {
        const uint8_t b = s[i];
        int len;
        int32_t cp, min;
        if (b < 0x80) {
            len = 1, cp = b, min = 0;
        } else if ((b & 0xE0) == 0xC0) {
            len = 2, cp = b & 0x1F, min = 0x80;
        } else if ((b & 0xF0) == 0xE0) {
            len = 3, cp = b & 0x0F, min = 0x800;
        } else if ((b & 0xF8) == 0xF0) {
            len = 4, cp = b & 0x07, min = 0x10000;
        } else {
            *bad_at = i;  // a continuation byte where a sequence must start, or 0xF8..0xFF
            return -1;
        }
        if (size_t(len) > n - i) {
            *bad_at = i;
            return -1;
        }
        for (int k = 1; k < len; ++k) {
            if ((s[i + k] & 0xC0) != 0x80) {
                *bad_at = i;
                return -1;
            }
            cp = (cp << 6) | (s[i + k] & 0x3F);
        }
        if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) {
            *bad_at = i;
            return -1;
        }
        if (cps) {
            if (count == cap) return -2;
            cps[count] = cp;
        }
        ++count;
        i += size_t(len);
    }
    return long(count);
}

int utf8_encode(int32_t cp, uint8_t *out) {
    if (cp < 0x80) {
        out[0] = uint8_t(cp);
        return 1;
    }
    if (cp < 0x800) {
        out[0] = uint8_t(0xC0 | (cp >> 6));
        out[1] = uint8_t(0x80 | (cp & 0x3F));
        return 2;
    }
    if (cp < 0x10000) {
        out[0] = uint8_t(0xE0 | (cp >> 12));
        out[1] = uint8_t(0x80 | ((cp >> 6) & 0x3F));
        out[2] = uint8_t(0x80 | (cp & 0x3F));
        return 3;
    }
    out[0] = uint8_t(0xF0 | (cp >> 18));
    out[1] = uint8_t(0x80 | ((cp >> 12) & 0x3F));
    out[2] = uint8_t(0x80 | ((cp >> 6) & 0x3F));
    out[3] = uint8_t(0x80 | (cp & 0x3F));
    return 4;
}

}  // namespace bh07
