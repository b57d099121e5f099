// GGUF v3 reader and writer. Every count, length, offset and extent is checked against the bytes
// that are really there before it is used, so a truncated or hostile file yields a FORMAT error.
#include "format/gguf.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>

namespace bh07::gguf {

namespace {

constexpr uint32_t kMagic = 0x46554747u;  // "GGUF" read as little-endian u32
constexpr uint32_t kVersion = 3;
constexpr uint32_t kMaxAlignment = 1u << 16;
// Counts and lengths a file may state, whatever its size: each is far above what any model needs
// (the full model has ~700 tensors and ~60 keys; a Qwen tokenizer ~152k tokens and merges), and
// they bound the memory the reader's own tables take to a few MB per entry kind, not a multiple
// of a hostile file's size.
constexpr uint64_t kMaxKv = 1u << 16;
constexpr uint64_t kMaxTensors = 1u << 16;
constexpr uint64_t kMaxStringArray = 1u << 21;
constexpr uint64_t kMaxNameBytes = 256;  // keys and tensor names (ggml itself allows 63)

const TypeTraits kF32 = {1, 4, "f32"};
const TypeTraits kF16 = {1, 2, "f16"};
const TypeTraits kBF16 = {1, 2, "bf16"};
const TypeTraits kQ4_0 = {32, 18, "q4_0"};
const TypeTraits kQ8_0 = {32, 34, "q8_0"};
const TypeTraits kQ4_K = {256, 144, "q4_k"};

size_t scalar_size(ValueType t) {
    switch (t) {
        case ValueType::UINT8:
        case ValueType::INT8:
        case ValueType::BOOL:
            return 1;
        case ValueType::UINT16:
        case ValueType::INT16:
            return 2;
        case ValueType::UINT32:
        case ValueType::INT32:
        case ValueType::FLOAT32:
            return 4;
        case ValueType::UINT64:
        case ValueType::INT64:
        case ValueType::FLOAT64:
            return 8;
        default:
            return 0;
    }
}

// Bounds-checked little-endian cursor over the file's bytes.
struct Cursor {
    const uint8_t *p;
    size_t size;
    size_t pos = 0;

    size_t left() const { return size - pos; }
    bool read(void *dst, size_t n) {
        if (n > left()) return false;
        std::memcpy(dst, p + pos, n);
        pos += n;
        return true;
    }
    bool u32(uint32_t *v) { return read(v, 4); }
    bool u64(uint64_t *v) { return read(v, 8); }
    bool str(std::string_view *s) {
        uint64_t n;
        if (!u64(&n) || n > left()) return false;
        *s = std::string_view(reinterpret_cast<const char *>(p + pos), size_t(n));
        pos += size_t(n);
        return true;
    }
};

Status truncated(const char *what, size_t at) {
    return make_error(BH07_ERR_FORMAT, "GGUF: file ends inside %s (byte %zu)", what, at);
}

Status read_scalar(Cursor &c, ValueType t, Value *v) {
    size_t n = scalar_size(t);
    uint8_t buf[8] = {0};
    if (!c.read(buf, n)) return truncated("a metadata value", c.pos);
    switch (t) {
        case ValueType::UINT8:
            v->u = buf[0];
            v->i = int64_t(v->u);
            break;
        case ValueType::BOOL:
            if (buf[0] > 1) return make_error(BH07_ERR_FORMAT, "GGUF: bool value %u", buf[0]);
            v->u = buf[0];
            v->i = buf[0];
            break;
        case ValueType::INT8: {
            int8_t x;
            std::memcpy(&x, buf, 1);
            v->i = x;
            v->u = uint64_t(x);
            break;
        }
        case ValueType::UINT16: {
            uint16_t x;
            std::memcpy(&x, buf, 2);
            v->u = x;
            v->i = x;
            break;
        }
        case ValueType::INT16: {
            int16_t x;
            std::memcpy(&x, buf, 2);
            v->i = x;
            v->u = uint64_t(x);
            break;
        }
        case ValueType::UINT32: {
            uint32_t x;
            std::memcpy(&x, buf, 4);
            v->u = x;
            v->i = x;
            break;
        }
        case ValueType::INT32: {
            int32_t x;
            std::memcpy(&x, buf, 4);
            v->i = x;
            v->u = uint64_t(x);
            break;
        }
        case ValueType::UINT64: {
            uint64_t x;
            std::memcpy(&x, buf, 8);
            v->u = x;
            v->i = int64_t(x);
            break;
        }
        case ValueType::INT64: {
            int64_t x;
            std::memcpy(&x, buf, 8);
            v->i = x;
            v->u = uint64_t(x);
            break;
        }
        case ValueType::FLOAT32: {
            float x;
            std::memcpy(&x, buf, 4);
            v->f = x;
            break;
        }
        case ValueType::FLOAT64: {
            double x;
            std::memcpy(&x, buf, 8);
            v->f = x;
            break;
        }
        default:
            return make_error(BH07_ERR_FORMAT, "GGUF: unknown value type %u", unsigned(t));
    }
    return Status::Ok();
}

bool is_signed_int(ValueType t) {
    return t == ValueType::INT8 || t == ValueType::INT16 || t == ValueType::INT32 ||
           t == ValueType::INT64;
}
bool is_int(ValueType t) {
    return is_signed_int(t) || t == ValueType::UINT8 || t == ValueType::UINT16 ||
           t == ValueType::UINT32 || t == ValueType::UINT64;
}

}  // namespace

const TypeTraits *type_traits(uint32_t t) {
    switch (t) {
        case GGML_F32:
            return &kF32;
        case GGML_F16:
            return &kF16;
        case GGML_BF16:
            return &kBF16;
        case GGML_Q4_0:
            return &kQ4_0;
        case GGML_Q8_0:
            return &kQ8_0;
        case GGML_Q4_K:
            return &kQ4_K;
        default:
            return nullptr;
    }
}

File::~File() {
    if (mapped_) {
        munmap(const_cast<uint8_t *>(bytes_), size_);
    } else if (owned_) {
        std::free(const_cast<uint8_t *>(bytes_));
    }
}

Status File::open(const char *path, bool use_mmap, std::unique_ptr<File> *out) {
    // O_NONBLOCK: opening a FIFO (or a device) must not wait for a writer; what is not a regular
    // file is refused right after. O_NOCTTY: a terminal never becomes ours.
    int fd = ::open(path, O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
    if (fd < 0) return make_error(BH07_ERR_IO, "cannot open '%s': %s", path, std::strerror(errno));
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        ::close(fd);
        return make_error(BH07_ERR_IO, "'%s' is not a regular file", path);
    }
    const int flags = fcntl(fd, F_GETFL);  // a regular file reads the same; clear it anyway
    if (flags >= 0) (void)fcntl(fd, F_SETFL, flags & ~O_NONBLOCK);
    size_t size = size_t(st.st_size);
    if (size < 24) {
        ::close(fd);
        return make_error(BH07_ERR_FORMAT, "'%s' is %zu bytes: too short for a GGUF header", path,
                          size);
    }
    std::unique_ptr<File> f(new File());
    f->size_ = size;
    if (use_mmap) {
        void *m = mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
        ::close(fd);
        if (m == MAP_FAILED)
            return make_error(BH07_ERR_IO, "cannot map '%s': %s", path, std::strerror(errno));
        f->bytes_ = static_cast<const uint8_t *>(m);
        f->mapped_ = true;
    } else {
        void *buf = nullptr;
        if (posix_memalign(&buf, 64, size) != 0) {
            ::close(fd);
            return make_error(BH07_ERR_OUT_OF_MEMORY, "cannot allocate %zu bytes for '%s'", size,
                              path);
        }
        f->bytes_ = static_cast<const uint8_t *>(buf);
        f->owned_ = true;
        size_t done = 0;
        while (done < size) {
            ssize_t r = ::read(fd, static_cast<uint8_t *>(buf) + done, size - done);
            if (r < 0 && errno == EINTR) continue;
            if (r <= 0) {
                ::close(fd);
                return make_error(BH07_ERR_IO, "cannot read '%s' at byte %zu", path, done);
            }
            done += size_t(r);
        }
        ::close(fd);
    }
    BH07_TRY(f->parse());
    *out = std::move(f);
    return Status::Ok();
}

Status File::parse_borrowed(const uint8_t *data, size_t size, std::unique_ptr<File> *out) {
    if (data == nullptr && size != 0) return make_error(BH07_ERR_INVALID_ARGUMENT, "NULL bytes");
    // With the file's alignment (a multiple of 8), every tensor then lies at an aligned address.
    if (reinterpret_cast<uintptr_t>(data) % BH07_MODEL_MEMORY_ALIGNMENT != 0)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "model bytes at %p: not aligned to %d bytes",
                          static_cast<const void *>(data), BH07_MODEL_MEMORY_ALIGNMENT);
    std::unique_ptr<File> f(new File());
    f->bytes_ = data;
    f->size_ = size;
    BH07_TRY(f->parse());
    *out = std::move(f);
    return Status::Ok();
}

Status File::parse() {
    Cursor c{bytes_, size_};
    uint32_t magic = 0, version = 0;
    uint64_t n_tensors = 0, n_kv = 0;
    if (!c.u32(&magic)) return truncated("the header", c.pos);
    if (magic != kMagic) return make_error(BH07_ERR_FORMAT, "not a GGUF file (bad magic)");
    if (!c.u32(&version)) return truncated("the header", c.pos);
    if (version != kVersion)
        return make_error(BH07_ERR_FORMAT, "GGUF version %u (only version 3 is read)", version);
    if (!c.u64(&n_tensors) || !c.u64(&n_kv)) return truncated("the header", c.pos);
    // Each kv is at least 8+4+1 bytes and each tensor info at least 8+4+8+4+8 bytes.
    if (n_kv > c.left() / 13 || n_kv > kMaxKv)
        return make_error(BH07_ERR_FORMAT, "GGUF: kv count %llu (at most %llu, and the file's)",
                          (unsigned long long)n_kv, (unsigned long long)kMaxKv);
    if (n_tensors > c.left() / 32 || n_tensors > kMaxTensors)
        return make_error(BH07_ERR_FORMAT, "GGUF: tensor count %llu (at most %llu, and the file's)",
                          (unsigned long long)n_tensors, (unsigned long long)kMaxTensors);

    kv_.reserve(size_t(n_kv));
    for (uint64_t k = 0; k < n_kv; ++k) {
        std::string_view key;
        if (!c.str(&key)) return truncated("a metadata key", c.pos);
        if (key.empty() || key.size() > kMaxNameBytes)
            return make_error(BH07_ERR_FORMAT, "GGUF: metadata key of %zu bytes (1 .. %llu)",
                              key.size(), (unsigned long long)kMaxNameBytes);
        uint32_t vt = 0;
        if (!c.u32(&vt)) return truncated("a metadata type", c.pos);
        Value v;
        v.type = ValueType(vt);
        if (v.type == ValueType::STRING) {
            if (!c.str(&v.str)) return truncated("a metadata string", c.pos);
        } else if (v.type == ValueType::ARRAY) {
            uint32_t et = 0;
            if (!c.u32(&et) || !c.u64(&v.count)) return truncated("a metadata array", c.pos);
            v.elem_type = ValueType(et);
            if (v.elem_type == ValueType::STRING) {
                if (v.count > c.left() / 8) return truncated("a string array", c.pos);
                if (v.count > kMaxStringArray)
                    return make_error(BH07_ERR_FORMAT, "GGUF: string array of %llu in '%.*s'",
                                      (unsigned long long)v.count, int(key.size()), key.data());
                v.strings.resize(size_t(v.count));
                for (uint64_t j = 0; j < v.count; ++j)
                    if (!c.str(&v.strings[size_t(j)])) return truncated("a string array", c.pos);
            } else if (v.elem_type == ValueType::ARRAY) {
                return make_error(BH07_ERR_UNSUPPORTED, "GGUF: nested array in key '%.*s'",
                                  int(key.size()), key.data());
            } else {
                size_t es = scalar_size(v.elem_type);
                if (es == 0)
                    return make_error(BH07_ERR_FORMAT, "GGUF: unknown array type %u in '%.*s'", et,
                                      int(key.size()), key.data());
                if (v.count > c.left() / es) return truncated("a metadata array", c.pos);
                v.elems = c.p + c.pos;
                c.pos += size_t(v.count) * es;
            }
        } else {
            if (scalar_size(v.type) == 0)
                return make_error(BH07_ERR_FORMAT, "GGUF: unknown value type %u in '%.*s'", vt,
                                  int(key.size()), key.data());
            BH07_TRY(read_scalar(c, v.type, &v));
        }
        std::string skey(key);
        if (kv_index_.count(skey))
            return make_error(BH07_ERR_FORMAT, "GGUF: duplicate key '%s'", skey.c_str());
        kv_index_[skey] = kv_.size();
        kv_.emplace_back(std::move(skey), std::move(v));
    }

    if (const Value *a = find("general.alignment")) {
        if (a->type != ValueType::UINT32)
            return make_error(BH07_ERR_FORMAT, "GGUF: general.alignment is not a u32");
        // The GGUF spec: a multiple of 8 (ggml: and a power of two). It keeps every tensor, and
        // every quantised block's f16 scale, at an aligned address.
        uint64_t al = a->u;
        if (al < 8 || (al & (al - 1)) != 0 || al > kMaxAlignment)
            return make_error(BH07_ERR_FORMAT,
                              "GGUF: alignment %llu is not a power of two in 8 .. %u",
                              (unsigned long long)al, kMaxAlignment);
        alignment_ = uint32_t(al);
    }

    tensors_.reserve(size_t(n_tensors));
    for (uint64_t t = 0; t < n_tensors; ++t) {
        TensorInfo ti;
        std::string_view name;
        if (!c.str(&name)) return truncated("a tensor name", c.pos);
        if (name.empty() || name.size() > kMaxNameBytes)
            return make_error(BH07_ERR_FORMAT, "GGUF: tensor %llu has a name of %zu bytes",
                              (unsigned long long)t, name.size());
        ti.name = std::string(name);
        if (!c.u32(&ti.n_dims)) return truncated("a tensor info", c.pos);
        if (ti.n_dims == 0 || ti.n_dims > kMaxDims)
            return make_error(BH07_ERR_FORMAT, "GGUF: tensor '%s' has %u dims", ti.name.c_str(),
                              ti.n_dims);
        uint64_t n = 1;
        for (uint32_t d = 0; d < ti.n_dims; ++d) {
            if (!c.u64(&ti.ne[d])) return truncated("a tensor info", c.pos);
            if (ti.ne[d] == 0 || ti.ne[d] > (uint64_t(1) << 40) ||
                n > (uint64_t(1) << 50) / ti.ne[d])
                return make_error(BH07_ERR_FORMAT, "GGUF: tensor '%s' has a bad dim %llu",
                                  ti.name.c_str(), (unsigned long long)ti.ne[d]);
            n *= ti.ne[d];
        }
        ti.n_elems = n;
        if (!c.u32(&ti.type) || !c.u64(&ti.offset)) return truncated("a tensor info", c.pos);
        const TypeTraits *tt = type_traits(ti.type);
        if (!tt)
            return make_error(BH07_ERR_UNSUPPORTED, "GGUF: tensor '%s' has type %u, unknown here",
                              ti.name.c_str(), ti.type);
        if (ti.ne[0] % tt->block_elems != 0)
            return make_error(BH07_ERR_FORMAT,
                              "GGUF: tensor '%s' row of %llu is not a multiple of the %s block",
                              ti.name.c_str(), (unsigned long long)ti.ne[0], tt->name);
        ti.n_bytes = n / tt->block_elems * tt->block_bytes;
        if (ti.offset % alignment_ != 0)
            return make_error(BH07_ERR_FORMAT, "GGUF: tensor '%s' offset %llu is not aligned to %u",
                              ti.name.c_str(), (unsigned long long)ti.offset, alignment_);
        if (tensor_index_.count(ti.name))
            return make_error(BH07_ERR_FORMAT, "GGUF: duplicate tensor '%s'", ti.name.c_str());
        tensor_index_[ti.name] = tensors_.size();
        tensors_.push_back(std::move(ti));
    }

    size_t data_start = (c.pos + alignment_ - 1) / alignment_ * alignment_;
    if (data_start > size_ && n_tensors > 0)
        return truncated("the padding before tensor data", size_);
    std::vector<std::pair<uint64_t, uint64_t>> extents;
    extents.reserve(tensors_.size());
    for (TensorInfo &ti : tensors_) {
        uint64_t avail = size_ - data_start;
        if (ti.offset > avail || ti.n_bytes > avail - ti.offset)
            return make_error(
                BH07_ERR_FORMAT,
                "GGUF: tensor '%s' (%llu bytes at %llu) runs past the end of the file",
                ti.name.c_str(), (unsigned long long)ti.n_bytes,
                (unsigned long long)(data_start + ti.offset));
        ti.data = bytes_ + data_start + ti.offset;
        extents.emplace_back(ti.offset, ti.n_bytes);
    }
    std::sort(extents.begin(), extents.end());
    for (size_t i = 1; i < extents.size(); ++i)
        if (extents[i - 1].first + extents[i - 1].second > extents[i].first)
            return make_error(BH07_ERR_FORMAT, "GGUF: tensor data regions overlap");
    return Status::Ok();
}

const Value *File::find(std::string_view key) const {
    auto it = kv_index_.find(std::string(key));
    return it == kv_index_.end() ? nullptr : &kv_[it->second].second;
}

const TensorInfo *File::tensor(std::string_view name) const {
    auto it = tensor_index_.find(std::string(name));
    return it == tensor_index_.end() ? nullptr : &tensors_[it->second];
}

namespace {
Status missing(std::string_view key) {
    return make_error(BH07_ERR_FORMAT, "metadata key '%.*s' is missing", int(key.size()),
                      key.data());
}
Status wrong_type(std::string_view key, const char *want) {
    return make_error(BH07_ERR_FORMAT, "metadata key '%.*s' is not %s", int(key.size()), key.data(),
                      want);
}
}  // namespace

Status File::get_u32(std::string_view key, uint32_t *out) const {
    const Value *v = find(key);
    if (!v) return missing(key);
    if (!is_int(v->type)) return wrong_type(key, "an integer");
    if ((is_signed_int(v->type) && v->i < 0) || v->u > 0xffffffffull)
        return wrong_type(key, "a u32 in range");
    *out = uint32_t(v->u);
    return Status::Ok();
}

Status File::get_f32(std::string_view key, float *out) const {
    const Value *v = find(key);
    if (!v) return missing(key);
    if (v->type != ValueType::FLOAT32 && v->type != ValueType::FLOAT64)
        return wrong_type(key, "a float");
    *out = float(v->f);
    return Status::Ok();
}

Status File::get_bool(std::string_view key, bool *out) const {
    const Value *v = find(key);
    if (!v) return missing(key);
    if (v->type != ValueType::BOOL) return wrong_type(key, "a bool");
    *out = v->u != 0;
    return Status::Ok();
}

Status File::get_string(std::string_view key, std::string *out) const {
    const Value *v = find(key);
    if (!v) return missing(key);
    if (v->type != ValueType::STRING) return wrong_type(key, "a string");
    *out = std::string(v->str);
    return Status::Ok();
}

// A 4-byte numeric array: the raw element bytes copied out.
Status File::get_array32(std::string_view key, ValueType elem, const char *what, void *out,
                         size_t *count) const {
    const Value *v = find(key);
    if (!v) return missing(key);
    if (v->type != ValueType::ARRAY || v->elem_type != elem) return wrong_type(key, what);
    *count = size_t(v->count);
    if (out && v->count) std::memcpy(out, v->elems, size_t(v->count) * 4);
    return Status::Ok();
}

Status File::get_f32_array(std::string_view key, std::vector<float> *out) const {
    size_t n = 0;
    BH07_TRY(get_array32(key, ValueType::FLOAT32, "an f32 array", nullptr, &n));
    out->resize(n);
    return get_array32(key, ValueType::FLOAT32, "an f32 array", out->data(), &n);
}

Status File::get_i32_array(std::string_view key, std::vector<int32_t> *out) const {
    size_t n = 0;
    BH07_TRY(get_array32(key, ValueType::INT32, "an i32 array", nullptr, &n));
    out->resize(n);
    return get_array32(key, ValueType::INT32, "an i32 array", out->data(), &n);
}

Status File::get_string_array(std::string_view key, std::vector<std::string> *out) const {
    const Value *v = find(key);
    if (!v) return missing(key);
    if (v->type != ValueType::ARRAY || v->elem_type != ValueType::STRING)
        return wrong_type(key, "a string array");
    out->clear();
    for (auto s : v->strings) out->emplace_back(s);
    return Status::Ok();
}

// ---------------------------------------------------------------------------------- writer

namespace {
void put(std::vector<uint8_t> &b, const void *p, size_t n) {
    const uint8_t *q = static_cast<const uint8_t *>(p);
    b.insert(b.end(), q, q + n);
}
void put_u32(std::vector<uint8_t> &b, uint32_t v) {
    put(b, &v, 4);
}
void put_u64(std::vector<uint8_t> &b, uint64_t v) {
    put(b, &v, 8);
}
void put_str(std::vector<uint8_t> &b, const std::string &s) {
    put_u64(b, s.size());
    put(b, s.data(), s.size());
}
void put_key(std::vector<uint8_t> &b, const std::string &key, ValueType t) {
    put_str(b, key);
    put_u32(b, uint32_t(t));
}
}  // namespace

void Writer::add_u32(const std::string &key, uint32_t v) {
    put_key(kv_bytes_, key, ValueType::UINT32);
    put_u32(kv_bytes_, v);
    ++n_kv_;
}
void Writer::add_i32(const std::string &key, int32_t v) {
    put_key(kv_bytes_, key, ValueType::INT32);
    put(kv_bytes_, &v, 4);
    ++n_kv_;
}
void Writer::add_f32(const std::string &key, float v) {
    put_key(kv_bytes_, key, ValueType::FLOAT32);
    put(kv_bytes_, &v, 4);
    ++n_kv_;
}
void Writer::add_bool(const std::string &key, bool v) {
    put_key(kv_bytes_, key, ValueType::BOOL);
    uint8_t b = v ? 1 : 0;
    put(kv_bytes_, &b, 1);
    ++n_kv_;
}
void Writer::add_string(const std::string &key, const std::string &v) {
    put_key(kv_bytes_, key, ValueType::STRING);
    put_str(kv_bytes_, v);
    ++n_kv_;
}
void Writer::add_f32_array(const std::string &key, const std::vector<float> &v) {
    put_key(kv_bytes_, key, ValueType::ARRAY);
    put_u32(kv_bytes_, uint32_t(ValueType::FLOAT32));
    put_u64(kv_bytes_, v.size());
    put(kv_bytes_, v.data(), v.size() * 4);
    ++n_kv_;
}
void Writer::add_i32_array(const std::string &key, const std::vector<int32_t> &v) {
    put_key(kv_bytes_, key, ValueType::ARRAY);
    put_u32(kv_bytes_, uint32_t(ValueType::INT32));
    put_u64(kv_bytes_, v.size());
    put(kv_bytes_, v.data(), v.size() * 4);
    ++n_kv_;
}
void Writer::add_string_array(const std::string &key, const std::vector<std::string> &v) {
    put_key(kv_bytes_, key, ValueType::ARRAY);
    put_u32(kv_bytes_, uint32_t(ValueType::STRING));
    put_u64(kv_bytes_, v.size());
    for (const auto &s : v) put_str(kv_bytes_, s);
    ++n_kv_;
}

void Writer::add_value(const std::string &key, const Value &v) {
    put_key(kv_bytes_, key, v.type);
    if (v.type == ValueType::STRING) {
        put_str(kv_bytes_, std::string(v.str));
    } else if (v.type == ValueType::ARRAY) {
        put_u32(kv_bytes_, uint32_t(v.elem_type));
        put_u64(kv_bytes_, v.count);
        if (v.elem_type == ValueType::STRING)
            for (std::string_view s : v.strings) put_str(kv_bytes_, std::string(s));
        else
            put(kv_bytes_, v.elems, size_t(v.count) * scalar_size(v.elem_type));
    } else if (v.type == ValueType::FLOAT32) {
        const float f = float(v.f);
        put(kv_bytes_, &f, 4);
    } else if (v.type == ValueType::FLOAT64) {
        put(kv_bytes_, &v.f, 8);
    } else {  // integers and bool: u holds the value's bits (little endian: its low bytes first)
        put(kv_bytes_, &v.u, scalar_size(v.type));
    }
    ++n_kv_;
}

Status Writer::add_tensor(const std::string &name, uint32_t ggml_type,
                          const std::vector<uint64_t> &shape) {
    const TypeTraits *tt = type_traits(ggml_type);
    if (!tt) return make_error(BH07_ERR_INVALID_ARGUMENT, "unknown tensor type %u", ggml_type);
    if (name.empty() || name.size() > kMaxNameLength)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "tensor name '%s' has %zu bytes: ggml readers take 1 .. %u", name.c_str(),
                          name.size(), kMaxNameLength);
    if (shape.empty() || shape.size() > kMaxDims)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "tensor '%s': %zu dims", name.c_str(),
                          shape.size());
    TensorInfo ti;
    ti.name = name;
    ti.n_dims = uint32_t(shape.size());
    ti.type = ggml_type;
    ti.n_elems = 1;
    for (size_t d = 0; d < shape.size(); ++d) {
        ti.ne[d] = shape[shape.size() - 1 - d];
        ti.n_elems *= ti.ne[d];
    }
    if (ti.ne[0] % tt->block_elems != 0)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "tensor '%s': row %llu not a multiple of %u",
                          name.c_str(), (unsigned long long)ti.ne[0], tt->block_elems);
    ti.n_bytes = ti.n_elems / tt->block_elems * tt->block_bytes;
    uint64_t off = 0;
    if (!tensors_.empty()) {
        const TensorInfo &last = tensors_.back();
        off = (last.offset + last.n_bytes + write_alignment_ - 1) / write_alignment_ *
              write_alignment_;
    }
    ti.offset = off;
    tensors_.push_back(std::move(ti));
    return Status::Ok();
}

Status Writer::write(const std::string &path, const EmitFn &emit) const {
    if (write_alignment_ > kMaxAlignment)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "alignment %u over %u", write_alignment_,
                          kMaxAlignment);
    std::vector<uint8_t> head;
    put_u32(head, kMagic);
    put_u32(head, kVersion);
    put_u64(head, tensors_.size());
    put_u64(head, n_kv_ + 1);
    put(head, kv_bytes_.data(), kv_bytes_.size());
    put_key(head, "general.alignment", ValueType::UINT32);
    put_u32(head, write_alignment_);
    for (const TensorInfo &ti : tensors_) {
        put_str(head, ti.name);
        put_u32(head, ti.n_dims);
        for (uint32_t d = 0; d < ti.n_dims; ++d) put_u64(head, ti.ne[d]);
        put_u32(head, ti.type);
        put_u64(head, ti.offset);
    }
    while (head.size() % write_alignment_) head.push_back(0);

    std::string tmp = path + ".partial";
    FILE *f = std::fopen(tmp.c_str(), "wb");
    if (!f)
        return make_error(BH07_ERR_IO, "cannot create '%s': %s", tmp.c_str(), std::strerror(errno));
    bool ok = std::fwrite(head.data(), 1, head.size(), f) == head.size();
    uint64_t pos = 0;
    std::vector<uint8_t> buf;
    static const uint8_t zeros[kMaxAlignment] = {0};
    for (size_t i = 0; ok && i < tensors_.size(); ++i) {
        const TensorInfo &ti = tensors_[i];
        if (ti.offset > pos)
            ok = std::fwrite(zeros, 1, size_t(ti.offset - pos), f) == ti.offset - pos;
        buf.resize(size_t(ti.n_bytes));
        Status st = emit(i, buf.data(), buf.size());
        if (!st.ok()) {
            std::fclose(f);
            std::remove(tmp.c_str());
            return st;
        }
        ok = ok && std::fwrite(buf.data(), 1, buf.size(), f) == buf.size();
        pos = ti.offset + ti.n_bytes;
    }
    ok = (std::fclose(f) == 0) && ok;
    if (!ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
        std::remove(tmp.c_str());
        return make_error(BH07_ERR_IO, "cannot write '%s'", path.c_str());
    }
    return Status::Ok();
}

}  // namespace bh07::gguf
