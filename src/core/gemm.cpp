#include "core/gemm.h"

#include <cstdlib>
#include <cstring>

#include "core/thread_pool.h"

namespace bh07 {

namespace {

constexpr int kTileCols = 16;  // output columns per task: fixed, so sums never depend on threads

bool cpu_has_avx2_fma() {
#if defined(BH07_HAVE_AVX2_TU) && (defined(__x86_64__) || defined(__i386__))
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
    return false;
#endif
}

struct Dispatch {
    gemm_detail::TileFn fn;
    const char *name;
    Dispatch() {
        const char *force = std::getenv("BH07_KERNEL");
        bool generic = force && std::strcmp(force, "generic") == 0;
        if (!generic && cpu_has_avx2_fma()) {
            fn = gemm_detail::tile_avx2;
            name = "avx2";
        } else {
            fn = gemm_detail::tile_generic;
            name = "generic";
        }
    }
};

const Dispatch &dispatch() {
    static const Dispatch d;  // decided once, before any control-loop call (see session create)
    return d;
}

}  // namespace

const char *gemm_path_name() {
    return dispatch().name;
}

void matmul(float *y, const float *x, const float *w, const float *bias, int M, int N, int K,
            ThreadPool &pool) {
    if (M <= 0 || N <= 0) return;
    gemm_detail::TileFn fn = dispatch().fn;
    int n_tiles = (N + kTileCols - 1) / kTileCols;
    pool.parallel_for(n_tiles, [&](int t, int) {
        int n0 = t * kTileCols;
        int n1 = n0 + kTileCols < N ? n0 + kTileCols : N;
        fn(y, x, w, bias, M, N, K, n0, n1);
    });
}

}  // namespace bh07
