// Which kernel path this process uses, decided once from the CPU (and BH07_KERNEL=generic|avx2,
// for tests and bug reports: asking for a path the CPU lacks falls back to generic; avx2 also
// turns the AVX-VNNI int8 kernels off).
#pragma once

namespace bh07 {

enum class KernelPath { kGeneric, kAvx2 };

KernelPath kernel_path();
const char *kernel_path_name(KernelPath p);
bool cpu_has_avx2_fma();
// AVX-VNNI int8 kernels on top of the AVX2 path (off with BH07_KERNEL=generic or =avx2).
bool use_avx_vnni();

}  // namespace bh07
