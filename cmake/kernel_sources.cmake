# The core kernels (matrix products, quantisation, element-wise ops, the pool and the CPU path
# choice), relative to the repository root. Both the library (CMakeLists.txt) and the kernel tests
# cross-built for other architectures (tests/cross) take their list from here.
set(BH07_KERNEL_SOURCES
  src/core/thread_pool.cpp
  src/core/cpu.cpp
  src/core/gemm.cpp
  src/core/gemm_generic.cpp
  src/core/gemm_avx2.cpp
  src/core/gemm_bf16.cpp
  src/core/gemm_avx512.cpp
  src/core/quant.cpp
  src/core/quant_avx2.cpp
  src/core/quant_vnni.cpp
  src/core/quant_avx512.cpp
  src/core/kernels_absent.cpp
  src/core/ops.cpp
  src/core/rope3d.cpp
  src/core/arena.cpp
  src/core/rng.cpp
)
