// Compiles include/bh07.h as C++17 with -pedantic -Werror (the C99 test compiles it as C).
#include "bh07.h"

static_assert(BH07_ABI_VERSION == 1, "ABI version");
int main() {
    return bh07_abi_version() == BH07_ABI_VERSION ? 0 : 1;
}
