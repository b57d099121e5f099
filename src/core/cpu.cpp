#include "core/cpu.h"

#include <cstdlib>
#include <cstring>

namespace bh07 {

bool cpu_has_avx2_fma() {
#if defined(BH07_HAVE_AVX2_TU) && (defined(__x86_64__) || defined(__i386__))
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
    return false;
#endif
}

KernelPath kernel_path() {
    static const KernelPath path = [] {
        const char *force = std::getenv("BH07_KERNEL");
        if (force && std::strcmp(force, "generic") == 0) return KernelPath::kGeneric;
        return cpu_has_avx2_fma() ? KernelPath::kAvx2 : KernelPath::kGeneric;
    }();
    return path;
}

const char *kernel_path_name(KernelPath p) {
    return p == KernelPath::kAvx2 ? "avx2" : "generic";
}

}  // namespace bh07
