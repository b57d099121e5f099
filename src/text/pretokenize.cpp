#include "text/pretokenize.h"

#include <utf8proc.h>

namespace bh07 {

namespace {

bool is_letter(int32_t c) {
    if (c < 0x80) return (c | 0x20) >= 'a' && (c | 0x20) <= 'z';
    const utf8proc_category_t k = utf8proc_category(c);
    return k >= UTF8PROC_CATEGORY_LU && k <= UTF8PROC_CATEGORY_LO;
}

bool is_number(int32_t c) {
    if (c < 0x80) return c >= '0' && c <= '9';
    const utf8proc_category_t k = utf8proc_category(c);
    return k >= UTF8PROC_CATEGORY_ND && k <= UTF8PROC_CATEGORY_NO;
}

bool is_space(int32_t c) {
    if (c == ' ' || (c >= 0x09 && c <= 0x0D) || c == 0x85) return true;
    if (c < 0x80) return false;
    const utf8proc_category_t k = utf8proc_category(c);
    return k == UTF8PROC_CATEGORY_ZS || k == UTF8PROC_CATEGORY_ZL || k == UTF8PROC_CATEGORY_ZP;
}

bool is_crlf(int32_t c) {
    return c == '\r' || c == '\n';
}

// Case-insensitive ASCII letter match, as (?i) folds it (U+017F LONG S folds to 's').
bool folds_to(int32_t c, char lower) {
    if (c == lower || c == lower - 32) return true;
    return lower == 's' && c == 0x017F;
}

// (?i:'s|'t|'re|'ve|'m|'ll|'d): the match length, or 0.
size_t contraction(const int32_t *c, size_t n, size_t i) {
    if (c[i] != '\'' || i + 1 >= n) return 0;
    const int32_t a = c[i + 1];
    if (folds_to(a, 's') || folds_to(a, 't') || folds_to(a, 'm') || folds_to(a, 'd')) return 2;
    if (i + 2 >= n) return 0;
    const int32_t b = c[i + 2];
    if ((folds_to(a, 'r') || folds_to(a, 'v')) && folds_to(b, 'e')) return 3;
    if (folds_to(a, 'l') && folds_to(b, 'l')) return 3;
    return 0;
}

bool is_symbol(int32_t c) {  // [^\s\p{L}\p{N}]
    return !is_space(c) && !is_letter(c) && !is_number(c);
}

}  // namespace

size_t qwen2_piece_end(const int32_t *c, size_t n, size_t i) {
    if (size_t m = contraction(c, n, i)) return i + m;

    // [^\r\n\p{L}\p{N}]?\p{L}+
    size_t j = i;
    if (!is_crlf(c[j]) && !is_letter(c[j]) && !is_number(c[j]) && j + 1 < n && is_letter(c[j + 1]))
        ++j;
    if (is_letter(c[j])) {
        while (j < n && is_letter(c[j])) ++j;
        return j;
    }

    if (is_number(c[i])) return i + 1;  // \p{N}: one digit at a time

    // ' '?[^\s\p{L}\p{N}]+[\r\n]*
    j = i;
    if (c[j] == ' ' && j + 1 < n && is_symbol(c[j + 1])) ++j;
    if (is_symbol(c[j])) {
        while (j < n && is_symbol(c[j])) ++j;
        while (j < n && is_crlf(c[j])) ++j;
        return j;
    }

    // What is left starts with a space character: its run is [i, run).
    size_t run = i;
    while (run < n && is_space(c[run])) ++run;
    // \s*[\r\n]+ : greedy \s* gives back until a line break follows, so the match ends just
    // after the run's last CR/LF.
    for (size_t k = run; k > i; --k)
        if (is_crlf(c[k - 1])) return k;
    // \s+(?!\S): the whole run at the end of the text, else the run less its last character
    // (which then starts the next piece, e.g. the space before a word).
    if (run == n) return run;
    if (run - i >= 2) return run - 1;
    return run;  // \s+
}

}  // namespace bh07
