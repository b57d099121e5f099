// The Qwen2/Qwen3 pre-tokeniser: the split regex of their tokenizer.json, as a hand-written
// matcher over code points (std::regex knows no Unicode classes):
//
//   (?i:'s|'t|'re|'ve|'m|'ll|'d) | [^\r\n\p{L}\p{N}]?\p{L}+ | \p{N} | ?[^\s\p{L}\p{N}]+[\r\n]*
//   | \s*[\r\n]+ | \s+(?!\S) | \s+
//
// with the first alternative that matches at a position winning, as in Oniguruma (what Hugging
// Face's tokenizers uses). Letters, numbers and spaces are utf8proc's Unicode categories: \p{L} is
// Lu Ll Lt Lm Lo, \p{N} is Nd Nl No, \s is Oniguruma's Unicode \s (U+0009..U+000D, U+0085, Zs, Zl,
// Zp). Every character matches some alternative, so the pieces tile the text.
#pragma once

#include <cstddef>
#include <cstdint>

namespace bh07 {

// The end (exclusive) of the piece that starts at cps[i], i < n.
size_t qwen2_piece_end(const int32_t *cps, size_t n, size_t i);

}  // namespace bh07
