// <immintrin.h> for the AVX-512 kernel files. GCC 12's AVX-512 intrinsics build "undefined"
// vectors by self-initialisation, which -Wmaybe-uninitialized (and, in sanitizer builds,
// -Wuninitialized: _mm512_shuffle_f32x4) reports wherever they are inlined (GCC bug 105593, a
// false positive in the header itself); the warnings are silenced for the header's lines only.
#pragma once

#if defined(__clang__)
#include <immintrin.h>
#else
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop
#endif
