#include "train/gemm.h"

#include <cstdlib>
#include <memory>
#include <new>

#include "core/cpu.h"
#include "core/thread_pool.h"

#define GEMM_NAME gemm_generic
#include "train/gemm_impl.inc"

namespace bh07::train {

namespace {
struct FreeDeleter {
    void operator()(float *p) const { std::free(p); }
};
thread_local std::unique_ptr<float, FreeDeleter> t_scratch;
}  // namespace

float *gemm_thread_scratch() {
    if (!t_scratch) {
        void *p = nullptr;
        if (posix_memalign(&p, 64, kGemmScratchFloats * sizeof(float)) != 0) throw std::bad_alloc();
        t_scratch.reset(static_cast<float *>(p));
    }
    return t_scratch.get();
}

void reserve_gemm_scratch(ThreadPool &pool) {
    gemm_thread_scratch();
    pool.on_every_thread([](int) { gemm_thread_scratch(); });
}

size_t gemm_scratch_bytes(int n_threads) {
    return size_t(n_threads) * kGemmScratchFloats * sizeof(float);
}

void gemm(const Gemm &g) {
#if defined(BH07_HAVE_AVX512_TU)
    static const bool avx512 = use_avx512();
    if (avx512) return gemm_avx512(g);
#endif
#if defined(BH07_HAVE_AVX2_TU)
    static const bool avx2 = kernel_path() == KernelPath::kAvx2;
    if (avx2) return gemm_avx2(g);
#endif
    gemm_generic(g);
}

}  // namespace bh07::train
