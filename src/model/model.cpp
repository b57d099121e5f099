#include "model/model.h"

#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <type_traits>

#include "base/half.h"
#include "core/quant.h"
#include "model/tensor_names.h"

namespace bh07 {

void Model::FreeDeleter::operator()(float *p) const {
    std::free(p);
}

Model::Buffer Model::allocate(size_t n_floats) {
    // Big buffers get 2 MiB alignment and transparent huge pages: packing 10 GB of weights is
    // otherwise dominated by page faults. Small ones do not: a huge page around a 0.5 MiB tensor
    // would be mostly slack in the resident set.
    const size_t bytes = n_floats * sizeof(float), huge = size_t(2) << 20;
    const bool big = bytes >= 2 * huge;
    void *p = nullptr;
    if (posix_memalign(&p, big ? huge : 64, bytes ? bytes : 64) != 0) throw std::bad_alloc();
    if (big) madvise(p, bytes / huge * huge, MADV_HUGEPAGE);  // whole huge pages only
    return Buffer(static_cast<float *>(p));
}

struct LoadVisitor : TensorVisitor {
    Model &m;
    Status status;
    explicit LoadVisitor(Model &model) : m(model) {}

    // f32 view of a tensor: in place when f32 and aligned, else a widened copy handed to the
    // caller in *copy (who keeps it only if it is the tensor's storage).
    static const float *as_f32(const gguf::TensorInfo &ti, Model::Buffer *copy) {
        const size_t n = size_t(ti.n_elems);
        if (ti.type == gguf::GGML_F32 && reinterpret_cast<uintptr_t>(ti.data) % alignof(float) == 0)
            return reinterpret_cast<const float *>(ti.data);
        Model::Buffer buf = Model::allocate(n);
        if (ti.type == gguf::GGML_F32) {
            std::memcpy(buf.get(), ti.data, n * sizeof(float));
        } else {
            for (size_t i = 0; i < n; ++i) {
                uint16_t h;
                std::memcpy(&h, ti.data + 2 * i, 2);
                buf.get()[i] = ti.type == gguf::GGML_F16 ? f16_to_f32(h) : bf16_to_f32(h);
            }
        }
        *copy = std::move(buf);
        return copy->get();
    }

    Status check_finite(const std::string &name, const float *p, size_t n) {
        for (size_t i = 0; i < n; ++i)
            if (!std::isfinite(p[i]))
                return make_error(BH07_ERR_FORMAT, "tensor '%s' holds a non-finite value at %zu",
                                  name.c_str(), i);
        return Status::Ok();
    }

    // f16 / bf16 bits: an all-ones exponent is inf or NaN.
    Status check_finite_half(const std::string &name, const uint8_t *data, size_t n, bool bf16) {
        const uint16_t exponent = bf16 ? 0x7f80u : 0x7c00u;
        for (size_t i = 0; i < n; ++i) {
            uint16_t h;
            std::memcpy(&h, data + 2 * i, 2);
            if ((h & exponent) == exponent)
                return make_error(BH07_ERR_FORMAT, "tensor '%s' holds a non-finite value at %zu",
                                  name.c_str(), i);
        }
        return Status::Ok();
    }

    // Quantised blocks: every scale must be finite (the int8 payload cannot be).
    // Every block's f16 scale (q4_k: and min) finite.
    static bool scales_finite(const BlockQ8_0 &b) { return std::isfinite(f16_to_f32(b.d)); }
    static bool scales_finite(const BlockQ4_0 &b) { return std::isfinite(f16_to_f32(b.d)); }
    static bool scales_finite(const BlockQ4K &b) {
        return std::isfinite(f16_to_f32(b.d)) && std::isfinite(f16_to_f32(b.dmin));
    }
    template <class Block>
    Status check_scales(const std::string &name, const void *data, size_t n_blocks) {
        const Block *b = static_cast<const Block *>(data);
        for (size_t i = 0; i < n_blocks; ++i)
            if (!scales_finite(b[i]))
                return make_error(BH07_ERR_FORMAT, "tensor '%s' %s %zu has a non-finite scale%s",
                                  name.c_str(), kQ4K<Block> ? "super-block" : "block", i,
                                  kQ4K<Block> ? " or min" : "");
        return Status::Ok();
    }
    template <class Block>
    static constexpr bool kQ4K = std::is_same_v<Block, BlockQ4K>;

    void tensor(const std::string &name, const std::vector<uint64_t> &official_shape, InitKind,
                const float **slot, WeightMatrix *matrix) override {
        if (!status.ok()) return;
        const std::vector<uint64_t> shape = gguf_tensor_shape(official_shape);
        const std::string stored = gguf_tensor_name(name);
        const gguf::TensorInfo *ti = m.file_->tensor(stored);
        if (!ti) {
            status = make_error(BH07_ERR_FORMAT, "tensor '%s' (%s) is missing", stored.c_str(),
                                name.c_str());
            return;
        }
        // Dimensions compared as ggml sees them: ne[] padded with 1s to 4, so a tensor another
        // writer stored without its trailing dimensions of size 1 is the same shape.
        bool same = shape.size() <= gguf::kMaxDims;
        for (size_t d = 0; same && d < gguf::kMaxDims; ++d)
            same = ti->ne[d] == (d < shape.size() ? shape[shape.size() - 1 - d] : 1);
        if (!same) {
            std::string want, got;
            for (auto s : shape) want += (want.empty() ? "" : "x") + std::to_string(s);
            for (uint32_t d = ti->n_dims; d-- > 0;)
                got += (got.empty() ? "" : "x") + std::to_string(ti->ne[d]);
            status = make_error(BH07_ERR_FORMAT, "tensor '%s' (%s) has shape %s, expected %s",
                                stored.c_str(), name.c_str(), got.c_str(), want.c_str());
            return;
        }
        const size_t n = size_t(ti->n_elems);
        m.n_params_ += n;
        const WeightType type = WeightType(ti->type);
        const WeightKernels *kernels = weight_kernels(type);
        if (!kernels) {
            status = make_error(BH07_ERR_UNSUPPORTED, "tensor '%s' has type %s, not in this build",
                                name.c_str(), gguf::type_traits(ti->type)->name);
            return;
        }
        const bool quantised = kernels->quantised;
        if (quantised && !quantization_version_ok()) {
            status = make_error(
                BH07_ERR_FORMAT, "tensor '%s' is %s but general.quantization_version is not %u",
                stored.c_str(), gguf::type_traits(ti->type)->name, gguf::kQuantizationVersion);
            return;
        }
        if (quantised && !matrix) {
            status = make_error(BH07_ERR_UNSUPPORTED,
                                "tensor '%s' is %s: only Linear weights may be quantised",
                                name.c_str(), gguf::type_traits(ti->type)->name);
            return;
        }
        // A Linear weight the kernels read in its own type (the table says which: q8_0/q4_0/q4_k
        // always, f16/bf16 where a kernel reads 16-bit panels); the rest is widened to f32 below.
        const size_t copy_bytes =
            matrix && kernels->copy_bytes ? kernels->copy_bytes(matrix->rows, matrix->cols) : 0;
        if (matrix && !kernels->widen) {
            if (type == WeightType::kQ8_0)
                status = check_scales<BlockQ8_0>(name, ti->data, n / kQBlock);
            else if (type == WeightType::kQ4_0)
                status = check_scales<BlockQ4_0>(name, ti->data, n / kQBlock);
            else if (type == WeightType::kQ4_K)
                status = check_scales<BlockQ4K>(name, ti->data, n / kQ4KBlock);
            else
                status = check_finite_half(name, ti->data, n, type == WeightType::kBF16);
            if (!status.ok()) return;
            matrix->type = type;
            matrix->data = ti->data;
            if (kernels->converts_activations) m.converts_activations_ = true;
            if (!copy_bytes) {  // q8_0/q4_0 blocks read as mapped
                m.weights_bytes_ += ti->n_bytes;
                return;
            }
            // The kernels' own layout, made once; the mapped source is not read again.
            std::vector<uint8_t> source;  // an unaligned tensor (a borrowed buffer) via a copy
            const void *src = ti->data;
            if (reinterpret_cast<uintptr_t>(ti->data) % alignof(uint16_t) != 0) {
                source.assign(ti->data, ti->data + ti->n_bytes);
                src = source.data();
            }
            Model::Buffer buf = Model::allocate((copy_bytes + sizeof(float) - 1) / sizeof(float));
            kernels->make_copy(src, matrix->rows, matrix->cols, buf.get());
            matrix->packed_q = buf.get();
            matrix->data = nullptr;
            m.widened_.push_back(std::move(buf));
            m.weights_bytes_ += copy_bytes;
            if (m.file_->is_mapped()) release_pages(ti->data, ti->n_bytes);
            return;
        }
        Model::Buffer copy;
        const float *p = as_f32(*ti, &copy);
        // Non-finite weights would turn every output into NaN: reject them at load.
        status = check_finite(name, p, n);
        if (!status.ok()) return;
        if (slot) {
            *slot = p;
            if (copy) m.widened_.push_back(std::move(copy));
            m.weights_bytes_ += n * sizeof(float);
            return;
        }
        // A Linear weight in f32: the kernels read a panel-packed copy, made once here. The
        // source is not read again: a widened copy is dropped at scope end, mapped pages released.
        const size_t packed_n = packed_f32_floats(matrix->rows, matrix->cols);
        Model::Buffer packed = Model::allocate(packed_n);
        pack_f32_panels(p, matrix->rows, matrix->cols, packed.get());
        matrix->type = WeightType::kF32;
        matrix->packed = packed.get();
        matrix->data = nullptr;
        m.widened_.push_back(std::move(packed));
        m.weights_bytes_ += packed_n * sizeof(float);
        if (m.file_->is_mapped()) release_pages(ti->data, ti->n_bytes);
    }

    // ggml's block layouts are versioned; q8_0/q4_0/q4_k are those of version 2.
    bool quantization_version_ok() const {
        uint32_t v = 0;
        return m.file_->find("general.quantization_version") &&
               m.file_->get_u32("general.quantization_version", &v).ok() &&
               v == gguf::kQuantizationVersion;
    }

    // Tells the kernel it may drop the mapped pages of a range we will not read again.
    static void release_pages(const uint8_t *data, size_t n) {
        const uintptr_t page = uintptr_t(sysconf(_SC_PAGESIZE));
        uintptr_t b = (reinterpret_cast<uintptr_t>(data) + page - 1) / page * page;
        uintptr_t e = (reinterpret_cast<uintptr_t>(data) + n) / page * page;
        if (e > b) madvise(reinterpret_cast<void *>(b), e - b, MADV_DONTNEED);
    }
};

Status Model::bind() {
    BH07_TRY(hp_.read(*file_));
    BH07_TRY(read_embodiments(*file_, hp_.state_dim, hp_.action_dim, &embodiments_));
    TokenizerData tokens;
    bool has_tokenizer = false;
    BH07_TRY(with_context(tokens.read(*file_, &has_tokenizer), "tokenizer"));
    if (has_tokenizer) {
        // One this build does not run leaves push_tokens usable; a malformed one fails the load.
        Status st = Tokenizer::build(tokens, hp_.llm.vocab_size, &tokenizer_);
        if (st.code == BH07_ERR_UNSUPPORTED)
            std::snprintf(tokenizer_reason_, sizeof(tokenizer_reason_), "%s", st.message);
        else
            BH07_TRY(st);
    }
    LoadVisitor lv(*this);
    visit_tensors(hp_, &w_, lv);
    return lv.status;
}

int Model::find_embodiment(const char *name) const {
    for (size_t i = 0; i < embodiments_.size(); ++i)
        if (embodiments_[i].name == name) return int(i);
    return -1;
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
