// The GGUF loader through a real file (bh07_model_load), mapped and read-into-memory; the first
// input byte chooses which.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include "bh07.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (size < 1) return 0;
    static const std::string path = "/tmp/bh07_fuzz_gguf_" + std::to_string(getpid()) + ".gguf";
    FILE *f = std::fopen(path.c_str(), "wb");
    if (!f) return 0;
    std::fwrite(data + 1, 1, size - 1, f);
    std::fclose(f);
    bh07_model_params p;
    bh07_model_params_init(&p);
    p.use_mmap = data[0] & 1;
    bh07_model *m = nullptr;
    if (bh07_model_load(path.c_str(), &p, &m) == BH07_OK) {
        bh07_model_info info;
        info.struct_size = sizeof(info);
        if (bh07_model_get_info(m, &info) != BH07_OK) __builtin_trap();
        bh07_model_free(m);
    } else if (bh07_last_error()[0] == 0) {
        __builtin_trap();
    }
    return 0;
}
