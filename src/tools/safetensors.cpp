#include "tools/safetensors.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "base/half.h"
#include "tools/json.h"

namespace bh07 {

SafetensorsFile::~SafetensorsFile() {
    if (map_) munmap(const_cast<uint8_t *>(map_), size_);
}

Status SafetensorsFile::open(const std::string &path, std::unique_ptr<SafetensorsFile> *out) {
    int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return make_error(BH07_ERR_IO, "cannot open '%s': %s", path.c_str(), std::strerror(errno));
    struct stat st;
    if (fstat(fd, &st) != 0 || st.st_size < 8) {
        ::close(fd);
        return make_error(BH07_ERR_FORMAT, "'%s' is too short for safetensors", path.c_str());
    }
    std::unique_ptr<SafetensorsFile> f(new SafetensorsFile());
    f->size_ = size_t(st.st_size);
    void *m = mmap(nullptr, f->size_, PROT_READ, MAP_PRIVATE, fd, 0);
    ::close(fd);
    if (m == MAP_FAILED) return make_error(BH07_ERR_IO, "cannot map '%s'", path.c_str());
    f->map_ = static_cast<const uint8_t *>(m);
    uint64_t hlen;
    std::memcpy(&hlen, f->map_, 8);
    if (hlen > f->size_ - 8)
        return make_error(BH07_ERR_FORMAT, "'%s': header length %llu exceeds the file",
                          path.c_str(), (unsigned long long)hlen);
    json::Value head;
    BH07_TRY(
        with_context(json::parse(reinterpret_cast<const char *>(f->map_ + 8), size_t(hlen), &head),
                     path.c_str()));
    if (head.type != json::Value::kObject)
        return make_error(BH07_ERR_FORMAT, "'%s': header is not an object", path.c_str());
    const uint8_t *data = f->map_ + 8 + hlen;
    const uint64_t data_size = f->size_ - 8 - hlen;
    for (const auto &kv : head.obj) {
        if (kv.first == "__metadata__") continue;
        const json::Value *dt = kv.second.get("dtype"), *sh = kv.second.get("shape"),
                          *off = kv.second.get("data_offsets");
        if (!dt || dt->type != json::Value::kString || !sh || sh->type != json::Value::kArray ||
            !off || off->type != json::Value::kArray || off->arr.size() != 2)
            return make_error(BH07_ERR_FORMAT, "'%s': tensor '%s' has a bad header entry",
                              path.c_str(), kv.first.c_str());
        SafeTensor t;
        t.dtype = dt->str;
        t.file = path;
        uint64_t esize = t.dtype == "F32" ? 4 : (t.dtype == "F16" || t.dtype == "BF16") ? 2 : 0;
        if (!esize)
            return make_error(BH07_ERR_UNSUPPORTED,
                              "'%s': tensor '%s' has dtype %s (F32/F16/BF16 only)", path.c_str(),
                              kv.first.c_str(), t.dtype.c_str());
        t.n_elems = 1;
        for (const auto &d : sh->arr) {
            if (!d.is_number() || d.num < 0 || d.num > 1e12)
                return make_error(BH07_ERR_FORMAT, "'%s': tensor '%s' has a bad shape",
                                  path.c_str(), kv.first.c_str());
            t.shape.push_back(uint64_t(d.num));
            t.n_elems *= uint64_t(d.num);
        }
        uint64_t b = uint64_t(off->arr[0].num), e = uint64_t(off->arr[1].num);
        if (b > e || e > data_size || e - b != t.n_elems * esize)
            return make_error(BH07_ERR_FORMAT, "'%s': tensor '%s' data offsets do not fit",
                              path.c_str(), kv.first.c_str());
        t.data = data + b;
        t.n_bytes = e - b;
        f->tensors_[kv.first] = std::move(t);
    }
    *out = std::move(f);
    return Status::Ok();
}

void safetensor_to_f32(const SafeTensor &t, float *out) {
    const size_t n = size_t(t.n_elems);
    if (t.dtype == "F32") {
        std::memcpy(out, t.data, n * 4);
        return;
    }
    const bool bf = t.dtype == "BF16";
    for (size_t i = 0; i < n; ++i) {
        uint16_t h;
        std::memcpy(&h, t.data + 2 * i, 2);
        out[i] = bf ? bf16_to_f32(h) : f16_to_f32(h);
    }
}

}  // namespace bh07
