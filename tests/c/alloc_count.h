/* Heap allocation counting for the C tests: malloc and friends interposed (glibc, no
 * sanitizer), counted between alloc_count_begin() and alloc_count_end(). Include in exactly one
 * file of a test program. COUNT_ALLOCS is 0 where the interposition is off (sanitizer builds):
 * tests then say so instead of claiming a count. */
#ifndef BH07_TEST_ALLOC_COUNT_H
#define BH07_TEST_ALLOC_COUNT_H

#include <stddef.h>

#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__) && defined(__GLIBC__)
#define COUNT_ALLOCS 1
extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
extern void *__libc_memalign(size_t, size_t);
extern void __libc_free(void *);
static int g_counting = 0;
static long g_allocs = 0;
static void count(void) {
    if (__atomic_load_n(&g_counting, __ATOMIC_RELAXED))
        __atomic_fetch_add(&g_allocs, 1, __ATOMIC_RELAXED);
}
void *malloc(size_t n) {
    count();
    return __libc_malloc(n);
}
void *calloc(size_t a, size_t b) {
    count();
    return __libc_calloc(a, b);
}
void *realloc(void *p, size_t n) {
    count();
    return __libc_realloc(p, n);
}
void free(void *p) {
    __libc_free(p);
}
void *aligned_alloc(size_t al, size_t n) {
    count();
    return __libc_memalign(al, n);
}
int posix_memalign(void **out, size_t al, size_t n) {
    void *p;
    count();
    p = __libc_memalign(al, n);
    if (!p) return 12; /* ENOMEM */
    *out = p;
    return 0;
}
static void alloc_count_begin(void) {
    g_allocs = 0;
    __atomic_store_n(&g_counting, 1, __ATOMIC_SEQ_CST);
}
static long alloc_count_end(void) {
    __atomic_store_n(&g_counting, 0, __ATOMIC_SEQ_CST);
    return g_allocs;
}
#else
#define COUNT_ALLOCS 0
static void alloc_count_begin(void) {}
static long alloc_count_end(void) {
    return 0;
}
#endif

#endif
