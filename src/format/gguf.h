// GGUF v3 container: a validating reader over mmap'ed (or read-in) bytes, and a streaming writer.
//
// File layout (little endian):
//   "GGUF" u32 version=3, u64 n_tensors, u64 n_kv,
//   n_kv x { string key, u32 value_type, value },
//   n_tensors x { string name, u32 n_dims, u64 ne[n_dims], u32 ggml_type, u64 offset },
//   padding to general.alignment (default 32), tensor data (each tensor at an aligned offset).
// Strings are u64 length + bytes (no terminator). ne[0] is the fastest-varying dimension, so a
// PyTorch tensor of shape (out, in) is stored with ne = {in, out}.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "base/status.h"

namespace bh07::gguf {

enum class ValueType : uint32_t {
    UINT8 = 0,
    INT8 = 1,
    UINT16 = 2,
    INT16 = 3,
    UINT32 = 4,
    INT32 = 5,
    FLOAT32 = 6,
    BOOL = 7,
    STRING = 8,
    ARRAY = 9,
    UINT64 = 10,
    INT64 = 11,
    FLOAT64 = 12,
};

// ggml tensor type ids (the subset bh07 knows; ids as in ggml so GGUF tools can read our files).
enum GgmlType : uint32_t {
    GGML_F32 = 0,
    GGML_F16 = 1,
    GGML_Q4_0 = 2,
    GGML_Q8_0 = 8,
    GGML_Q4_K = 12,
    GGML_BF16 = 30,
};

struct TypeTraits {
    uint32_t block_elems;  // elements per block (1 for plain types)
    uint32_t block_bytes;  // bytes per block
    const char *name;
};
// nullptr for a type id bh07 does not know.
const TypeTraits *type_traits(uint32_t ggml_type);

constexpr uint32_t kMaxDims = 4;
constexpr uint32_t kMaxNameLength = 63;  // ggml's tensor names: GGML_MAX_NAME 64 with the NUL
constexpr uint32_t kQuantizationVersion =
    2;  // general.quantization_version of ggml's q8_0/q4_0/q4_k
constexpr uint32_t kDefaultAlignment = 32;

// A metadata value as it lies in the file; strings and arrays point into the file's bytes.
struct Value {
    ValueType type = ValueType::UINT8;
    // scalars
    uint64_t u = 0;
    int64_t i = 0;
    double f = 0;
    std::string_view str;
    // arrays
    ValueType elem_type = ValueType::UINT8;
    uint64_t count = 0;
    const uint8_t *elems = nullptr;         // raw element bytes (non-string arrays)
    std::vector<std::string_view> strings;  // string arrays
};

struct TensorInfo {
    std::string name;
    uint32_t n_dims = 0;
    uint64_t ne[kMaxDims] = {1, 1, 1, 1};
    uint32_t type = 0;
    uint64_t offset = 0;  // relative to the data section
    uint64_t n_elems = 0;
    uint64_t n_bytes = 0;
    const uint8_t *data = nullptr;
};

class File {
  public:
    ~File();
    File(const File &) = delete;
    File &operator=(const File &) = delete;

    // Maps (use_mmap) or reads the file, then validates everything; on failure *out is untouched.
    static Status open(const char *path, bool use_mmap, std::unique_ptr<File> *out);
    // Validates bytes the caller keeps alive for the File's lifetime (tests, in-memory models).
    static Status parse_borrowed(const uint8_t *data, size_t size, std::unique_ptr<File> *out);

    const Value *find(std::string_view key) const;
    const TensorInfo *tensor(std::string_view name) const;
    const std::vector<TensorInfo> &tensors() const { return tensors_; }
    // Every metadata pair in file order (general.alignment included).
    const std::vector<std::pair<std::string, Value>> &metadata() const { return kv_; }
    size_t file_size() const { return size_; }
    uint32_t alignment() const { return alignment_; }
    bool is_mapped() const { return mapped_; }

    // Typed getters: NOT_FOUND/type mismatch -> FORMAT error naming the key. Integer getters accept
    // any integer value type that fits.
    Status get_u32(std::string_view key, uint32_t *out) const;
    Status get_f32(std::string_view key, float *out) const;
    Status get_bool(std::string_view key, bool *out) const;
    Status get_string(std::string_view key, std::string *out) const;
    Status get_f32_array(std::string_view key, std::vector<float> *out) const;
    Status get_i32_array(std::string_view key, std::vector<int32_t> *out) const;
    Status get_string_array(std::string_view key, std::vector<std::string> *out) const;

  private:
    File() = default;
    Status parse();
    Status get_array32(std::string_view key, ValueType elem, const char *what, void *out,
                       size_t *count) const;

    const uint8_t *bytes_ = nullptr;
    size_t size_ = 0;
    bool mapped_ = false;
    bool owned_ = false;  // bytes_ malloc'ed by us (read-into-memory path)
    uint32_t alignment_ = kDefaultAlignment;
    std::vector<std::pair<std::string, Value>> kv_;
    std::unordered_map<std::string, size_t> kv_index_;
    std::vector<TensorInfo> tensors_;
    std::unordered_map<std::string, size_t> tensor_index_;
};

// Streaming writer: declare metadata and tensors, then write() emits header and asks for each
// tensor's bytes in declaration order, so a model bigger than memory can be written.
class Writer {
  public:
    void add_u32(const std::string &key, uint32_t v);
    void add_i32(const std::string &key, int32_t v);
    void add_f32(const std::string &key, float v);
    void add_bool(const std::string &key, bool v);
    void add_string(const std::string &key, const std::string &v);
    void add_f32_array(const std::string &key, const std::vector<float> &v);
    void add_i32_array(const std::string &key, const std::vector<int32_t> &v);
    void add_string_array(const std::string &key, const std::vector<std::string> &v);
    // A value read by File, written again as it was (a file rewritten with some keys changed).
    void add_value(const std::string &key, const Value &v);

    // general.alignment of the file (default 32); set before the first add_tensor. Any value is
    // written as given, so tests can make files the reader must refuse.
    void set_alignment(uint32_t alignment) { write_alignment_ = alignment ? alignment : 1; }

    // shape is in PyTorch order (outermost first); stored reversed as ne[].
    Status add_tensor(const std::string &name, uint32_t ggml_type,
                      const std::vector<uint64_t> &shape);

    // emit(i, dst, n_bytes) fills tensor i's bytes (dst has exactly n_bytes).
    using EmitFn = std::function<Status(size_t index, uint8_t *dst, size_t n_bytes)>;
    Status write(const std::string &path, const EmitFn &emit) const;

    size_t n_tensors() const { return tensors_.size(); }
    uint64_t tensor_bytes(size_t i) const { return tensors_[i].n_bytes; }

  private:
    std::vector<uint8_t> kv_bytes_;
    uint64_t n_kv_ = 0;
    uint32_t write_alignment_ = kDefaultAlignment;
    std::vector<TensorInfo> tensors_;
};

}  // namespace bh07::gguf
