// bh07_preprocess: runs the runtime's frame preprocessing alone, for test_preprocess.py.
//   bh07_preprocess IN.u8 WIDTH HEIGHT STRIDE SIZE MODE OUT.f32
// IN.u8: HEIGHT * STRIDE bytes of RGB8; OUT.f32: [3, SIZE, SIZE] float32 (CHW), ImageNet mean/std.
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "core/arena.h"
#include "model/image_preprocess.h"

using namespace bh07;

int main(int argc, char **argv) {
    if (argc != 8) {
        std::fprintf(stderr, "usage: %s IN.u8 W H STRIDE SIZE MODE OUT.f32\n", argv[0]);
        return 2;
    }
    const uint32_t w = uint32_t(std::atoi(argv[2])), h = uint32_t(std::atoi(argv[3]));
    const size_t stride = size_t(std::atol(argv[4]));
    VitParams vp;
    vp.image_size = uint32_t(std::atoi(argv[5]));
    if (!parse_image_resize(argv[6], &vp.resize).ok()) return 2;
    std::vector<uint8_t> rgb(size_t(h) * stride);
    FILE *f = std::fopen(argv[1], "rb");
    if (!f || std::fread(rgb.data(), 1, rgb.size(), f) != rgb.size()) return 1;
    std::fclose(f);
    Arena counting;
    ResizeScratch sc;
    sc.plan(counting, vp);
    Arena arena;
    if (!arena.allocate(counting.used())) return 1;
    sc.plan(arena, vp);
    std::vector<float> out(size_t(3) * vp.image_size * vp.image_size);
    preprocess_image(rgb.data(), w, h, stride, vp, sc, out.data());
    f = std::fopen(argv[7], "wb");
    if (!f || std::fwrite(out.data(), 4, out.size(), f) != out.size()) return 1;
    std::fclose(f);
    return 0;
}
