#include "train/data/hdf5_file.h"

#include <hdf5.h>

#include <algorithm>
#include <cctype>
#include <cstring>

namespace bh07::train::data {

namespace {

constexpr int kMaxRank = 8;
constexpr size_t kMaxAttribute = 1 << 16;  // bytes of an instruction attribute

// Closes an HDF5 handle at scope exit.
struct Handle {
    hid_t id;
    herr_t (*close)(hid_t);
    ~Handle() {
        if (id >= 0) close(id);
    }
};

// demo_2 < demo_10: digit runs compare by value.
bool natural_less(const std::string &a, const std::string &b) {
    size_t i = 0, j = 0;
    while (i < a.size() && j < b.size()) {
        if (std::isdigit((unsigned char)a[i]) && std::isdigit((unsigned char)b[j])) {
            size_t i2 = i, j2 = j;
            while (i2 < a.size() && a[i2] == '0') ++i2;
            while (j2 < b.size() && b[j2] == '0') ++j2;
            size_t ie = i2, je = j2;
            while (ie < a.size() && std::isdigit((unsigned char)a[ie])) ++ie;
            while (je < b.size() && std::isdigit((unsigned char)b[je])) ++je;
            if (ie - i2 != je - j2) return ie - i2 < je - j2;
            const int c = a.compare(i2, ie - i2, b, j2, je - j2);
            if (c) return c < 0;
            i = ie, j = je;
        } else {
            if (a[i] != b[j]) return a[i] < b[j];
            ++i, ++j;
        }
    }
    return a.size() - i < b.size() - j;
}

}  // namespace

Hdf5File::~Hdf5File() {
    for (auto &d : open_) H5Dclose(hid_t(d.second));
    if (file_ >= 0) H5Fclose(hid_t(file_));
}

int64_t Hdf5File::dataset(const std::string &path) {
    constexpr size_t kMaxOpen = 4096;
    auto it = open_.find(path);
    if (it != open_.end()) return it->second;
    if (open_.size() >= kMaxOpen) {
        for (auto &d : open_) H5Dclose(hid_t(d.second));
        open_.clear();
    }
    const hid_t d = H5Dopen2(hid_t(file_), path.c_str(), H5P_DEFAULT);
    if (d >= 0) open_[path] = d;
    return d;
}

std::string Hdf5File::open(const std::string &path, std::unique_ptr<Hdf5File> *out) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
#if H5_VERSION_GE(1, 12, 0)
    const htri_t is_hdf5 = H5Fis_accessible(path.c_str(), H5P_DEFAULT);
#else
    const htri_t is_hdf5 = H5Fis_hdf5(path.c_str());
#endif
    if (is_hdf5 <= 0)
        return path + ": not a readable HDF5 file (missing, truncated or another format)";
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    if (f < 0) return path + ": HDF5 cannot open it (truncated or damaged)";
    out->reset(new Hdf5File());
    (*out)->file_ = f;
    return "";
}

std::string Hdf5File::list(const std::string &path, std::vector<std::string> *names) {
    Handle g{H5Gopen2(hid_t(file_), path.c_str(), H5P_DEFAULT), H5Gclose};
    if (g.id < 0) return path + ": no such group";
    H5G_info_t info;
    if (H5Gget_info(g.id, &info) < 0) return path + ": unreadable group";
    if (info.nlinks > 1000000) return path + ": more than a million entries";
    names->clear();
    for (hsize_t i = 0; i < info.nlinks; ++i) {
        char buf[256];
        const ssize_t n = H5Lget_name_by_idx(g.id, ".", H5_INDEX_NAME, H5_ITER_INC, i, buf,
                                             sizeof(buf), H5P_DEFAULT);
        if (n < 0 || size_t(n) >= sizeof(buf)) return path + ": an entry's name is unreadable";
        names->push_back(std::string(buf, size_t(n)));
    }
    std::sort(names->begin(), names->end(), natural_less);
    return "";
}

std::string Hdf5File::shape(const std::string &path, std::vector<uint64_t> *dims, bool *is_float,
                            size_t *bytes) {
    Handle d{H5Dopen2(hid_t(file_), path.c_str(), H5P_DEFAULT), H5Dclose};
    if (d.id < 0) return "no dataset " + path;
    Handle sp{H5Dget_space(d.id), H5Sclose};
    Handle ty{H5Dget_type(d.id), H5Tclose};
    if (sp.id < 0 || ty.id < 0) return path + ": unreadable";
    const int rank = H5Sget_simple_extent_ndims(sp.id);
    if (rank < 1 || rank > kMaxRank) return path + ": rank " + std::to_string(rank) + " (1 .. 8)";
    hsize_t h[kMaxRank];
    if (H5Sget_simple_extent_dims(sp.id, h, nullptr) != rank) return path + ": unreadable dims";
    dims->assign(h, h + rank);
    const H5T_class_t c = H5Tget_class(ty.id);
    if (c != H5T_INTEGER && c != H5T_FLOAT) return path + ": not a numeric dataset";
    *is_float = c == H5T_FLOAT;
    *bytes = H5Tget_size(ty.id);
    return "";
}

std::string Hdf5File::read(const std::string &path, uint64_t row, uint64_t n, bool u8, void *out) {
    const hid_t d = hid_t(dataset(path));  // kept open for the next window
    if (d < 0) return "no dataset " + path;
    Handle sp{H5Dget_space(d), H5Sclose};
    Handle ty{H5Dget_type(d), H5Tclose};
    const int rank = sp.id >= 0 ? H5Sget_simple_extent_ndims(sp.id) : -1;
    if (rank < 1 || rank > kMaxRank) return path + ": unreadable";
    hsize_t dims[kMaxRank], start[kMaxRank] = {0}, count[kMaxRank];
    H5Sget_simple_extent_dims(sp.id, dims, nullptr);
    if (row > dims[0] || n > dims[0] - row)
        return path + ": rows " + std::to_string(row) + " .. " + std::to_string(row + n) +
               " past its " + std::to_string(dims[0]);
    if (u8 && (H5Tget_class(ty.id) != H5T_INTEGER || H5Tget_size(ty.id) != 1 ||
               H5Tget_sign(ty.id) != H5T_SGN_NONE))
        return path + ": images must be 8-bit unsigned";
    for (int i = 0; i < rank; ++i) count[i] = dims[i];
    start[0] = row, count[0] = n;
    if (H5Sselect_hyperslab(sp.id, H5S_SELECT_SET, start, nullptr, count, nullptr) < 0)
        return path + ": cannot select rows";
    Handle mem{H5Screate_simple(rank, count, nullptr), H5Sclose};
    if (mem.id < 0) return path + ": cannot select rows";
    if (H5Dread(d, u8 ? H5T_NATIVE_UINT8 : H5T_NATIVE_FLOAT, mem.id, sp.id, H5P_DEFAULT, out) < 0)
        return path + ": the read failed (truncated or damaged data)";
    return "";
}

std::string Hdf5File::read_f32(const std::string &path, uint64_t row, uint64_t n, float *out) {
    return read(path, row, n, false, out);
}

std::string Hdf5File::read_u8(const std::string &path, uint64_t row, uint64_t n, uint8_t *out) {
    return read(path, row, n, true, out);
}

std::string Hdf5File::attribute(const std::string &path, const std::string &name, bool *found,
                                std::string *value) {
    *found = false;
    Handle o{H5Oopen(hid_t(file_), path.c_str(), H5P_DEFAULT), H5Oclose};
    if (o.id < 0) return "no object " + path;
    if (H5Aexists(o.id, name.c_str()) <= 0) return "";
    Handle a{H5Aopen(o.id, name.c_str(), H5P_DEFAULT), H5Aclose};
    Handle ty{a.id >= 0 ? H5Aget_type(a.id) : -1, H5Tclose};
    if (ty.id < 0 || H5Tget_class(ty.id) != H5T_STRING)
        return path + ": attribute " + name + " is not a string";
    Handle sp{H5Aget_space(a.id), H5Sclose};
    if (H5Sget_simple_extent_npoints(sp.id) != 1)
        return path + ": attribute " + name + " is not one string";
    if (H5Tis_variable_str(ty.id) > 0) {
        Handle mt{H5Tcopy(H5T_C_S1), H5Tclose};
        H5Tset_size(mt.id, H5T_VARIABLE);
        H5Tset_cset(mt.id, H5Tget_cset(ty.id));
        char *s = nullptr;
        if (H5Aread(a.id, mt.id, &s) < 0 || !s)
            return path + ": attribute " + name + " is unreadable";
        const size_t len = strnlen(s, kMaxAttribute + 1);
        const bool too_long = len > kMaxAttribute;
        value->assign(s, std::min(len, kMaxAttribute));
        H5free_memory(s);
        if (too_long) return path + ": attribute " + name + " is longer than 64 KiB";
    } else {
        const size_t size = H5Tget_size(ty.id);
        if (size == 0 || size > kMaxAttribute)
            return path + ": attribute " + name + " is empty or longer than 64 KiB";
        std::vector<char> buf(size + 1, 0);
        if (H5Aread(a.id, ty.id, buf.data()) < 0)
            return path + ": attribute " + name + " is unreadable";
        value->assign(buf.data(), strnlen(buf.data(), size));
    }
    *found = true;
    return "";
}

}  // namespace bh07::train::data
