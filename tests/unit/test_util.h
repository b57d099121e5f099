// Helpers shared by the unit tests: test model paths and small model-file builders.
#pragma once

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iterator>
#include <string>
#include <vector>

#include "core/quant.h"
#include "format/gguf.h"
#include "model/hparams.h"
#include "model/tensor_names.h"
#include "model/weights.h"
#include "tools/presets.h"

namespace bh07::test {

inline std::vector<uint8_t> read_all(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

inline std::string model_path(const char *name) {
    const char *dir = std::getenv("BH07_TEST_MODELS");
    return std::string(dir ? dir : "tests/models") + "/" + name;
}

struct PlannedTensor {
    std::string name;
    std::vector<uint64_t> shape;
    InitKind kind;
};

inline std::vector<PlannedTensor> planned_tensors(const HParams &hp) {
    struct C : TensorVisitor {
        std::vector<PlannedTensor> list;
        void tensor(const std::string &n, const std::vector<uint64_t> &s, InitKind k,
                    const float **, WeightMatrix *) override {
            list.push_back({n, s, k});
        }
    } c;
    ModelWeights w;
    visit_tensors(hp, &w, c);
    return c.list;
}

// Writes a random model for hp; `edit` may change the tensor list (drop, reshape, rename). With
// matrix_type GGML_Q4_K, the Linear weights whose rows are a multiple of 256 are stored as q4_k
// (and the file gets general.quantization_version).
inline Status write_random_model(const std::string &path, const HParams &hp,
                                 const std::function<void(std::vector<PlannedTensor> &)> &edit = {},
                                 const std::function<void(gguf::Writer &)> &extra_kv = {},
                                 uint32_t matrix_type = gguf::GGML_F32) {
    std::vector<PlannedTensor> list = planned_tensors(hp);
    if (edit) edit(list);
    gguf::Writer w;
    hp.write(w);
    if (extra_kv) extra_kv(w);
    const bool q4_k = matrix_type == gguf::GGML_Q4_K;
    if (q4_k) w.add_u32("general.quantization_version", gguf::kQuantizationVersion);
    std::vector<uint32_t> types;
    for (const auto &t : list) {
        const bool matrix =
            t.kind == InitKind::kWeight && t.shape.size() == 2 && t.shape[1] % kQ4KBlock == 0;
        types.push_back(q4_k && matrix ? gguf::GGML_Q4_K : gguf::GGML_F32);
        BH07_TRY(w.add_tensor(gguf_tensor_name(t.name), types.back(), t.shape));
    }
    std::vector<float> f32;
    return w.write(path, [&](size_t i, uint8_t *dst, size_t n_bytes) {
        if (types[i] == gguf::GGML_F32) {
            random_tensor(list[i].kind, list[i].shape, 11, i, reinterpret_cast<float *>(dst));
            return Status::Ok();
        }
        f32.resize(n_bytes / sizeof(BlockQ4K) * kQ4KBlock);
        random_tensor(list[i].kind, list[i].shape, 11, i, f32.data());
        quantize_row_q4_k(f32.data(), reinterpret_cast<BlockQ4K *>(dst), int(f32.size()));
        return Status::Ok();
    });
}

inline HParams tiny_hparams() {
    HParams hp;
    preset_hparams("tiny", &hp);
    return hp;
}

}  // namespace bh07::test
