// A regular file mapped read-only, for the converter's readers (safetensors, torch.save). Opened
// non-blocking so a FIFO or a device cannot hang the converter: only regular files are mapped.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "base/status.h"

namespace bh07 {

class MappedFile {
  public:
    MappedFile() = default;
    MappedFile(const MappedFile &) = delete;
    MappedFile &operator=(const MappedFile &) = delete;
    ~MappedFile();
    // Files shorter than min_size are FORMAT errors saying they are too short for `kind`.
    Status open(const std::string &path, size_t min_size, const char *kind);
    const uint8_t *data() const { return data_; }
    size_t size() const { return size_; }

  private:
    const uint8_t *data_ = nullptr;
    size_t size_ = 0;
};

}  // namespace bh07
