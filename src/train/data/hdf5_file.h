// The few HDF5 reads the dataset needs, through the HDF5 C library, with every size bounded and
// every failure a message (HDF5's own error printing is switched off). Not thread-safe: one
// reader per thread (the loader owns its own).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

namespace bh07::train::data {

class Hdf5File {
  public:
    ~Hdf5File();
    // "" or what is wrong (missing, not HDF5, truncated).
    static std::string open(const std::string &path, std::unique_ptr<Hdf5File> *out);

    // Names of the links in group `path`, in natural order (demo_2 before demo_10).
    std::string list(const std::string &path, std::vector<std::string> *names);
    // A dataset's dims; *is_float: a floating-point type, *bytes: its element size.
    std::string shape(const std::string &path, std::vector<uint64_t> *dims, bool *is_float,
                      size_t *bytes);
    // Rows [row, row + n) of a dataset as floats (any numeric type) or bytes (8-bit unsigned
    // integers only); out holds n * (product of the other dims) values.
    std::string read_f32(const std::string &path, uint64_t row, uint64_t n, float *out);
    std::string read_u8(const std::string &path, uint64_t row, uint64_t n, uint8_t *out);
    // A string attribute of the object at path ("" attribute missing: *found false).
    std::string attribute(const std::string &path, const std::string &name, bool *found,
                          std::string *value);

  private:
    Hdf5File() = default;
    std::string read(const std::string &path, uint64_t row, uint64_t n, bool bytes, void *out);
    int64_t dataset(const std::string &path);  // opened once, kept (at most kMaxOpen)
    int64_t file_ = -1;
    std::unordered_map<std::string, int64_t> open_;  // per-window reads reuse their datasets
};

}  // namespace bh07::train::data
