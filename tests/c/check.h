/* The C tests' one-line harness: CHECK(cond, printf-args) counts passes and prints failures. */
#ifndef BH07_TEST_CHECK_H
#define BH07_TEST_CHECK_H

#include <stdio.h>

static int g_pass = 0, g_fail = 0;
#define CHECK(cond, ...)                                \
    do {                                                \
        if (cond) {                                     \
            ++g_pass;                                   \
        } else {                                        \
            ++g_fail;                                   \
            printf("FAIL %s:%d: ", __FILE__, __LINE__); \
            printf(__VA_ARGS__);                        \
            printf("\n");                               \
        }                                               \
    } while (0)

#endif
