// A loaded, validated, immutable model: hyper-parameters, the GGUF file it came from, and the
// f32 view of every tensor the runtime uses.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "base/status.h"
#include "format/gguf.h"
#include "model/embodiment.h"
#include "model/hparams.h"
#include "model/weights.h"
#include "text/tokenizer.h"

namespace bh07 {

class Model {
  public:
    static Status load(const char *path, bool use_mmap, std::unique_ptr<Model> *out);
    // Over bytes the caller keeps alive for the model's lifetime (tests, embedded models).
    static Status load_borrowed(const uint8_t *data, size_t size, std::unique_ptr<Model> *out);

    const HParams &hp() const { return hp_; }
    const ModelWeights &w() const { return w_; }
    uint64_t n_params() const { return n_params_; }
    uint64_t weights_bytes() const { return weights_bytes_; }
    // Some product converts its activations on the fly (q8_0/q4_0 weights, or bf16 weights kept
    // for the AVX-512 BF16 kernel): sessions then plan scratch for them.
    bool converts_activations() const { return converts_activations_; }
    const gguf::File &file() const { return *file_; }
    // The tokenizer from the file's tokenizer.ggml.* keys; nullptr when it has none, or one this
    // build does not run (the reason says which).
    const Tokenizer *tokenizer() const { return tokenizer_.get(); }
    const char *tokenizer_absent_reason() const { return tokenizer_reason_; }
    // The embodiments the file carries (model/embodiment.h), validated; may be empty.
    const std::vector<Embodiment> &embodiments() const { return embodiments_; }
    // Index of the embodiment called name, or -1.
    int find_embodiment(const char *name) const;

  private:
    friend struct LoadVisitor;
    Status bind();
    HParams hp_;
    ModelWeights w_;
    std::unique_ptr<Tokenizer> tokenizer_;
    std::vector<Embodiment> embodiments_;
    char tokenizer_reason_[256] = "the file has no tokenizer.ggml.* keys";
    std::unique_ptr<gguf::File> file_;
    struct FreeDeleter {
        void operator()(float *p) const;
    };
    using Buffer = std::unique_ptr<float, FreeDeleter>;
    static Buffer allocate(size_t n_floats);  // large buffers ask for transparent huge pages
    std::vector<Buffer> widened_;  // weights the model owns: packed f32 panels, widened copies
    uint64_t n_params_ = 0, weights_bytes_ = 0;
    bool converts_activations_ = false;
};

}  // namespace bh07
