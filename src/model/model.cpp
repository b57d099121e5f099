#include "model/model.h"

#include <cmath>
#include <cstdint>
#include <cstring>

#include "base/half.h"

namespace bh07 {

struct LoadVisitor : TensorVisitor {
    Model &m;
    Status status;
    explicit LoadVisitor(Model &model) : m(model) {}

    void tensor(const std::string &name, const std::vector<uint64_t> &shape, InitKind,
                const float **slot) override {
        if (!status.ok()) return;
        const gguf::TensorInfo *ti = m.file_->tensor(name);
        if (!ti) {
            status = make_error(BH07_ERR_FORMAT, "tensor '%s' is missing", name.c_str());
            return;
        }
        bool same = ti->n_dims == shape.size();
        for (size_t d = 0; same && d < shape.size(); ++d)
            same = ti->ne[d] == shape[shape.size() - 1 - d];
        if (!same) {
            std::string want, got;
            for (auto s : shape) want += (want.empty() ? "" : "x") + std::to_string(s);
            for (uint32_t d = ti->n_dims; d-- > 0;)
                got += (got.empty() ? "" : "x") + std::to_string(ti->ne[d]);
            status = make_error(BH07_ERR_FORMAT, "tensor '%s' has shape %s, expected %s",
                                name.c_str(), got.c_str(), want.c_str());
            return;
        }
        const size_t n = size_t(ti->n_elems);
        m.n_params_ += n;
        m.weights_bytes_ += n * sizeof(float);
        switch (ti->type) {
            case gguf::GGML_F32:
                if (reinterpret_cast<uintptr_t>(ti->data) % alignof(float) == 0) {
                    *slot = reinterpret_cast<const float *>(ti->data);
                } else {  // a file aligned to less than 4 bytes: copy rather than misread
                    std::unique_ptr<float[]> buf(new float[n]);
                    std::memcpy(buf.get(), ti->data, n * sizeof(float));
                    *slot = buf.get();
                    m.widened_.push_back(std::move(buf));
                }
                break;
            case gguf::GGML_F16:
            case gguf::GGML_BF16: {
                std::unique_ptr<float[]> buf(new float[n]);
                const uint8_t *src = ti->data;
                for (size_t i = 0; i < n; ++i) {
                    uint16_t h;
                    std::memcpy(&h, src + 2 * i, 2);
                    buf[i] = ti->type == gguf::GGML_F16 ? f16_to_f32(h) : bf16_to_f32(h);
                }
                *slot = buf.get();
                m.widened_.push_back(std::move(buf));
                break;
            }
            default:
                status =
                    make_error(BH07_ERR_UNSUPPORTED,
                               "tensor '%s' is %s: this build computes f32/f16/bf16 weights only",
                               name.c_str(), gguf::type_traits(ti->type)->name);
                return;
        }
        // Non-finite weights would turn every output into NaN: reject them at load.
        const float *p = *slot;
        for (size_t i = 0; i < n; ++i)
            if (!std::isfinite(p[i])) {
                status = make_error(BH07_ERR_FORMAT, "tensor '%s' holds a non-finite value at %zu",
                                    name.c_str(), i);
                return;
            }
    }
};

Status Model::bind() {
    BH07_TRY(hp_.read(*file_));
    LoadVisitor lv(*this);
    visit_tensors(hp_, &w_, lv);
    return lv.status;
}

Status Model::load(const char *path, bool use_mmap, std::unique_ptr<Model> *out) {
    std::unique_ptr<Model> m(new Model());
    BH07_TRY(gguf::File::open(path, use_mmap, &m->file_));
    BH07_TRY(m->bind());
    *out = std::move(m);
    return Status::Ok();
}

Status Model::load_borrowed(const uint8_t *data, size_t size, std::unique_ptr<Model> *out) {
    std::unique_ptr<Model> m(new Model());
    BH07_TRY(gguf::File::parse_borrowed(data, size, &m->file_));
    BH07_TRY(m->bind());
    *out = std::move(m);
    return Status::Ok();
}

}  // namespace bh07
