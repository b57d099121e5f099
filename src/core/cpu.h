// Which kernel path this process uses, decided once from the CPU (and BH07_KERNEL=generic|avx2,
// for tests and bug reports: asking for a path the CPU lacks falls back to generic).
#pragma once

namespace bh07 {

enum class KernelPath { kGeneric, kAvx2 };

KernelPath kernel_path();
const char *kernel_path_name(KernelPath p);
bool cpu_has_avx2_fma();

}  // namespace bh07
