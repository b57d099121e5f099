#include "tools/mapped_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace bh07 {

MappedFile::~MappedFile() {
    if (data_) munmap(const_cast<uint8_t *>(data_), size_);
}

Status MappedFile::open(const std::string &path, size_t min_size, const char *kind) {
    int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
    if (fd < 0)
        return make_error(BH07_ERR_IO, "cannot open '%s': %s", path.c_str(), std::strerror(errno));
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        ::close(fd);
        return make_error(BH07_ERR_IO, "'%s' is not a regular file", path.c_str());
    }
    if (uint64_t(st.st_size) < min_size || st.st_size == 0) {
        ::close(fd);
        return make_error(BH07_ERR_FORMAT, "'%s' is too short for %s", path.c_str(), kind);
    }
    void *m = mmap(nullptr, size_t(st.st_size), PROT_READ, MAP_PRIVATE, fd, 0);
    ::close(fd);
    if (m == MAP_FAILED) return make_error(BH07_ERR_IO, "cannot map '%s'", path.c_str());
    data_ = static_cast<const uint8_t *>(m);
    size_ = size_t(st.st_size);
    return Status::Ok();
}

}  // namespace bh07
