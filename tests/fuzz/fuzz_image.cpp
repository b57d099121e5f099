// Camera frames of random sizes, strides and views into a tiny model's session
// (bh07_context_push_image: checks, centre crop, bilinear resize, normalisation, vision encoder).
// The models come from $BH07_FUZZ_MODEL (colon-separated). Input: 12 bytes of geometry, then pixels
// (repeated to fill the buffer). Byte 11 = 0xff selects a stride past 2^31 in a reserved region.
#include <sanitizer/asan_interface.h>
#include <sys/mman.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "bh07.h"

namespace {
// One session per model in $BH07_FUZZ_MODEL (colon-separated: one per preprocessing mode).
struct Target {
    bh07_model *model = nullptr;
    bh07_session *session = nullptr;
    uint32_t views = 0;
};
// A plain array: its handles stay reachable at exit (a vector's buffer would be freed first and
// LeakSanitizer would report the models as leaked).
Target g_targets[4];
int g_n_targets = 0;

// Every target must accept exactly the frames that are valid.
void push_everywhere(const bh07_image &img, bool valid_geometry, uint32_t view) {
    for (int i = 0; i < g_n_targets; ++i) {
        const Target &t = g_targets[i];
        const bool valid = valid_geometry && view < t.views;
        if ((bh07_context_push_image(t.session, &img) == BH07_OK) != valid) __builtin_trap();
    }
}

constexpr size_t kCapacity = size_t(511) * (511 * 3 + 255) + 64;

uint32_t u32(const uint8_t *p) {
    uint32_t v;
    std::memcpy(&v, p, 4);
    return v;
}
}  // namespace

extern "C" int LLVMFuzzerInitialize(int *, char ***) {
    const char *env = std::getenv("BH07_FUZZ_MODEL");
    std::string paths = env ? env : "";
    for (size_t at = 0; at <= paths.size() && !paths.empty();) {
        size_t end = paths.find(':', at);
        if (end == std::string::npos) end = paths.size();
        Target t;
        bh07_session_params sp;
        bh07_session_params_init(&sp);
        sp.n_threads = 1;
        bh07_model_info info;
        info.struct_size = sizeof(info);
        const std::string path = paths.substr(at, end - at);
        if (bh07_model_load(path.c_str(), nullptr, &t.model) != BH07_OK ||
            bh07_session_create(t.model, &sp, &t.session) != BH07_OK ||
            bh07_model_get_info(t.model, &info) != BH07_OK) {
            std::fprintf(stderr, "fuzz_image: %s: %s\n", path.c_str(), bh07_last_error());
            std::exit(2);
        }
        t.views = info.n_views;
        if (g_n_targets == 4) std::exit(2);
        g_targets[g_n_targets++] = t;
        at = end + 1;
    }
    if (g_n_targets == 0) {
        std::fprintf(stderr, "fuzz_image: set BH07_FUZZ_MODEL to model paths (a:b)\n");
        std::exit(2);
    }
    return 0;
}

// Strides past 2^31 (legal uint32_t values): two rows in a reserved, never committed region of
// 2^32 + 2 pages; only the rows' own bytes are written, so only those pages become memory.
int huge_stride(const uint8_t *data, size_t size, uint32_t width, uint32_t view) {
    static const size_t kSpan = (size_t(1) << 32) + (size_t(1) << 13);
    static uint8_t *region = [] {
        void *p = mmap(nullptr, kSpan, PROT_READ | PROT_WRITE,
                       MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
        return p == MAP_FAILED ? nullptr : static_cast<uint8_t *>(p);
    }();
    if (!region) return 0;
    const uint32_t stride = (1u << 31) + (u32(data + 4) % (1u << 30)) * 2;  // 2^31 .. 2^32 - 2
    const uint32_t height = 2, row = width * 3;
    for (uint32_t y = 0; y < height; ++y)
        for (uint32_t x = 0; x < row; ++x) region[size_t(y) * stride + x] = data[(x + y) % size];
    bh07_image img = {sizeof(bh07_image), view, width, height, stride, region};
    push_everywhere(img, width != 0, view);
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (size < 12) return 0;
    if (data[11] == 0xff) return huge_stride(data, size, u32(data) % 512, data[9] % 4);
    // Sides up to 511 and row padding up to 255 bytes keep each frame under 0.9 MB; the view may
    // be out of range and the stride below the row on purpose.
    const uint32_t width = u32(data) % 512, height = u32(data + 4) % 512;
    const uint32_t pad = data[8], view = data[9] % 4, flags = data[10];
    const uint32_t row = width * 3;
    const uint32_t stride = (flags & 1) ? 0 : (flags & 2) ? (row > pad ? row - pad : 0) : row + pad;
    const size_t pitch = stride ? stride : row;
    // Exactly the bytes the geometry claims are addressable: the rest of one reused buffer is
    // poisoned, so ASan reports any read past them (and no input pays for a fresh allocation).
    const size_t total = size_t(height) * pitch;
    static uint8_t *buf = new uint8_t[kCapacity];
    ASAN_UNPOISON_MEMORY_REGION(buf, kCapacity);
    const size_t n = size - 12 ? size - 12 : 1;
    static const uint8_t zero = 0;
    const uint8_t *src = size > 12 ? data + 12 : &zero;
    for (size_t at = 0; at < total; at += n) std::memcpy(buf + at, src, std::min(n, total - at));
    ASAN_POISON_MEMORY_REGION(buf + total, kCapacity - total);
    bh07_image img = {sizeof(bh07_image), view, width, height, stride, buf};
    push_everywhere(img, width && height && (stride == 0 || stride >= row), view);
    return 0;
}
