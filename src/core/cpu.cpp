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

bool use_avx_vnni() {
    static const bool on = [] {
#if defined(BH07_HAVE_VNNI_TU) && (defined(__x86_64__) || defined(__i386__))
        const char *force = std::getenv("BH07_KERNEL");
        if (force && std::strcmp(force, "avx2") == 0) return false;
        __builtin_cpu_init();
        return kernel_path() == KernelPath::kAvx2 && __builtin_cpu_supports("avxvnni");
#else
        return false;
#endif
    }();
    return on;
}

const char *kernel_path_name(KernelPath p) {
    if (p == KernelPath::kAvx2) return use_avx_vnni() ? "avx2+vnni" : "avx2";
    return "generic";
}

}  // namespace bh07
