// The assembler's torch.save reader: the zip directory, the restricted unpickler, the storages
// and strided views; every tensor it accepts is then read whole (its extent must really be inside
// the buffer).
#include <cstdint>
#include <vector>

#include "fuzz_common.h"
#include "tools/torch_checkpoint.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    bh07::fuzz::AlignedCopy copy(data, size);
    std::unique_ptr<bh07::TorchCheckpoint> f;
    bh07::Status st = bh07::TorchCheckpoint::parse_borrowed(copy.data, copy.size, "fuzz", &f);
    if (!st.ok()) {
        if (st.message[0] == 0) __builtin_trap();
        return 0;
    }
    std::vector<float> out;
    for (const auto &dict : f->state_dicts())
        for (const auto &kv : dict.second) {
            out.resize(size_t(kv.second.n_elems));
            bh07::safetensor_to_f32(kv.second, out.data());
        }
    return 0;
}
