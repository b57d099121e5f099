# The core kernels (matrix products, quantisation, attention's row loops, element-wise ops, the pool
# and the CPU path choice), relative to the repository root. Both the library (CMakeLists.txt) and the kernel tests
# cross-built for other architectures (tests/cross) take their list from here.
set(BH07_KERNEL_SOURCES
  src/core/thread_pool.cpp
  src/core/cpu.cpp
  src/core/gemm.cpp
  src/core/gemm_generic.cpp
  src/core/gemm_avx2.cpp
  src/core/gemm_bf16.cpp
  src/core/gemm_avx512.cpp
  src/core/gemm_neon.cpp
  src/core/quant.cpp
  src/core/quant_avx2.cpp
  src/core/quant_vnni.cpp
  src/core/quant_avx512.cpp
  src/core/quant_neon.cpp
  src/core/attention.cpp
  src/core/attention_avx2.cpp
  src/core/attention_avx512.cpp
  src/core/attention_bf16.cpp
  src/core/attention_neon.cpp
  src/core/kernels_absent.cpp
  src/core/ops.cpp
  src/core/ops_avx2.cpp
  src/core/ops_avx512.cpp
  src/core/rope3d.cpp
  src/core/arena.cpp
  src/core/rng.cpp
)

# The instruction sets of the kernel files chosen at run time, and the BH07_HAVE_*_TU definitions
# that tell cpu.cpp and kernels_absent.cpp which of them this build compiled: one place for the
# library and the cross-built tests. `prefix` is what the paths above are relative to ("" or
# ".../"); `x86` is whether to compile the x86 kernels (BH07_AVX2_KERNELS).
function(bh07_kernel_flags target prefix x86)
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
    if(NOT x86)
      return()
    endif()
    set(avx2 "-mavx2;-mfma;-mf16c;-ffp-contract=fast")
    set_source_files_properties(${prefix}src/core/gemm_avx2.cpp ${prefix}src/core/quant_avx2.cpp
      ${prefix}src/core/attention_avx2.cpp ${prefix}src/core/ops_avx2.cpp PROPERTIES
      COMPILE_OPTIONS "${avx2}")
    set_source_files_properties(${prefix}src/core/quant_vnni.cpp PROPERTIES
      COMPILE_OPTIONS "${avx2};-mavxvnni")
    set_source_files_properties(${prefix}src/core/quant_avx512.cpp ${prefix}src/core/gemm_bf16.cpp
      ${prefix}src/core/gemm_avx512.cpp ${prefix}src/core/attention_avx512.cpp
      ${prefix}src/core/attention_bf16.cpp ${prefix}src/core/ops_avx512.cpp PROPERTIES
      COMPILE_OPTIONS "${avx2};-mavx512f;-mavx512bw;-mavx512vl;-mavx512dq;-mavx512vnni;-mavx512bf16")
    target_compile_definitions(${target} PRIVATE BH07_HAVE_AVX2_TU BH07_HAVE_VNNI_TU
      BH07_HAVE_AVX512_TU)
  elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "aarch64|arm64|ARM64")
    # NEON is part of AArch64; the dot product (ARMv8.2) is checked at run time.
    set_source_files_properties(${prefix}src/core/quant_neon.cpp PROPERTIES
      COMPILE_OPTIONS "-march=armv8.2-a+dotprod")
    target_compile_definitions(${target} PRIVATE BH07_HAVE_NEON_TU BH07_HAVE_DOTPROD_TU)
  endif()
endfunction()
