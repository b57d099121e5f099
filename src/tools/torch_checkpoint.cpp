#include "tools/torch_checkpoint.h"

#include <cstring>
#include <unordered_map>

namespace bh07 {

namespace {

constexpr uint64_t kMaxEntries = 1u << 20;  // zip entries
constexpr size_t kMaxObjects = 1u << 22;    // values the unpickler builds
constexpr size_t kMaxMemo = 1u << 22;       // memo entries
constexpr int kMaxDims = 8;                 // a tensor's dimensions

Status bad(const std::string &what, const char *fmt, uint64_t a = 0, uint64_t b = 0) {
    char msg[200];
    std::snprintf(msg, sizeof(msg), fmt, (unsigned long long)a, (unsigned long long)b);
    return make_error(BH07_ERR_FORMAT, "%s: %s", what.c_str(), msg);
}

uint64_t le(const uint8_t *p, int n) {
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) v = (v << 8) | p[i];
    return v;
}

// ------------------------------------------------------------------------------------ zip

struct ZipEntry {
    uint64_t offset = 0, size = 0;  // the stored bytes
};

Status read_zip(const uint8_t *b, size_t n, const std::string &what,
                std::map<std::string, ZipEntry> *out) {
    if (n < 22) return bad(what, "too short for a zip archive");
    size_t eocd = SIZE_MAX;
    for (size_t at = n - 22 + 1; at-- > 0 && n - at <= 22 + 65535;)
        if (le(b + at, 4) == 0x06054b50) {
            eocd = at;
            break;
        }
    if (eocd == SIZE_MAX) return bad(what, "not a zip archive (no end of central directory)");
    uint64_t entries = le(b + eocd + 10, 2), cd_size = le(b + eocd + 12, 4),
             cd_off = le(b + eocd + 16, 4);
    if (entries == 0xffff || cd_size == 0xffffffff || cd_off == 0xffffffff) {  // zip64
        if (eocd < 20 || le(b + eocd - 20, 4) != 0x07064b50)
            return bad(what, "zip64 sizes without a zip64 locator");
        const uint64_t rec = le(b + eocd - 20 + 8, 8);
        if (rec > n || n - rec < 56 || le(b + rec, 4) != 0x06064b50)
            return bad(what, "the zip64 end of central directory lies outside the file");
        entries = le(b + rec + 32, 8), cd_size = le(b + rec + 40, 8), cd_off = le(b + rec + 48, 8);
    }
    if (entries > kMaxEntries)
        return bad(what, "%llu zip entries (at most %llu)", entries, kMaxEntries);
    if (cd_off > n || cd_size > n - cd_off)
        return bad(what, "the central directory lies outside the file");
    uint64_t at = cd_off;
    const uint64_t end = cd_off + cd_size;
    for (uint64_t e = 0; e < entries; ++e) {
        if (end - at < 46 || le(b + at, 4) != 0x02014b50)
            return bad(what, "central directory entry %llu is truncated or corrupt", e);
        const uint64_t flags = le(b + at + 8, 2), method = le(b + at + 10, 2);
        uint64_t csize = le(b + at + 20, 4), usize = le(b + at + 24, 4);
        const uint64_t nlen = le(b + at + 28, 2), elen = le(b + at + 30, 2),
                       clen = le(b + at + 32, 2);
        uint64_t lho = le(b + at + 42, 4);
        if (end - at - 46 < nlen + elen + clen)
            return bad(what, "entry %llu's name runs past the directory", e);
        std::string name(reinterpret_cast<const char *>(b + at + 46), size_t(nlen));
        // zip64 extra field: the 64-bit values of the fields that read 0xffffffff, in order.
        for (uint64_t x = at + 46 + nlen; x + 4 <= at + 46 + nlen + elen;) {
            const uint64_t id = le(b + x, 2), len = le(b + x + 2, 2);
            if (x + 4 + len > at + 46 + nlen + elen)
                return bad(what, "entry %llu's extra field is truncated", e);
            if (id == 0x0001) {
                uint64_t y = x + 4;
                for (uint64_t *f : {&usize, &csize, &lho})
                    if (*f == 0xffffffff) {
                        if (y + 8 > x + 4 + len)
                            return bad(what, "entry %llu's zip64 field is short", e);
                        *f = le(b + y, 8), y += 8;
                    }
            }
            x += 4 + len;
        }
        if (flags & 1)
            return make_error(BH07_ERR_UNSUPPORTED, "%s: entry %s is encrypted", what.c_str(),
                              name.c_str());
        if (method != 0)
            return make_error(BH07_ERR_UNSUPPORTED,
                              "%s: entry %s is compressed (method %u); torch.save stores its "
                              "entries uncompressed",
                              what.c_str(), name.c_str(), unsigned(method));
        if (csize != usize) return bad(what, "stored entry %llu has two sizes", e);
        if (lho > n || n - lho < 30 || le(b + lho, 4) != 0x04034b50)
            return bad(what, "entry %llu's local header lies outside the file", e);
        const uint64_t data = lho + 30 + le(b + lho + 26, 2) + le(b + lho + 28, 2);
        if (data > n || usize > n - data)
            return bad(what, "entry %llu's data runs past the file", e);
        (*out)[name] = ZipEntry{data, usize};
        at += 46 + nlen + elen + clen;
    }
    return Status::Ok();
}

// ------------------------------------------------------------------------------------ pickle

struct Val {
    enum Kind : uint8_t {
        kNone,
        kBool,
        kInt,
        kFloat,
        kStr,
        kTuple,
        kList,
        kDict,
        kGlobal,
        kStorage,
        kTensor,
        kOpaque
    };
    Kind kind = kNone;
    int64_t i = 0;                              // int, bool; storage: numel; tensor: storage offset
    std::string s;                              // str; global: "module.name"; storage: its key
    std::string dtype;                          // storage: F32, F16, BF16, F64, I64, ...
    std::vector<Val *> items;                   // tuple, list; tensor: {storage}
    std::vector<std::pair<Val *, Val *>> dict;  // dict
    std::vector<int64_t> sizes, strides;        // tensor
};

struct Storage {
    const char *torch_name, *dtype;
    int bytes;
};
const Storage kStorages[] = {
    {"torch.FloatStorage", "F32", 4},     {"torch.HalfStorage", "F16", 2},
    {"torch.BFloat16Storage", "BF16", 2}, {"torch.DoubleStorage", "F64", 8},
    {"torch.LongStorage", "I64", 8},      {"torch.IntStorage", "I32", 4},
    {"torch.ShortStorage", "I16", 2},     {"torch.CharStorage", "I8", 1},
    {"torch.ByteStorage", "U8", 1},       {"torch.BoolStorage", "BOOL", 1},
};
int dtype_bytes(const std::string &dtype) {
    for (const Storage &s : kStorages)
        if (dtype == s.dtype) return s.bytes;
    return 0;
}

class Unpickler {
  public:
    Unpickler(const uint8_t *p, size_t n, const std::string &what) : p_(p), n_(n), what_(what) {}

    Status run(Val **result) {
        while (true) {
            if (at_ >= n_) return bad(what_, "the pickle ends without STOP");
            const uint8_t op = p_[at_++];
            BH07_TRY(step(op));
            if (op == '.') {
                if (stack_.empty()) return bad(what_, "STOP on an empty stack");
                *result = stack_.back();
                return Status::Ok();
            }
        }
    }

  private:
    Status need(size_t k) {
        if (n_ - at_ < k) return bad(what_, "an opcode's argument runs past the pickle");
        return Status::Ok();
    }
    Status make(Val::Kind kind, Val **out) {
        if (pool_.size() >= kMaxObjects)
            return bad(what_, "more than %llu pickled values", kMaxObjects);
        pool_.emplace_back(new Val());
        pool_.back()->kind = kind;
        *out = pool_.back().get();
        return Status::Ok();
    }
    Status push(Val::Kind kind, Val **out = nullptr) {
        Val *v = nullptr;
        BH07_TRY(make(kind, &v));
        stack_.push_back(v);
        if (out) *out = v;
        return Status::Ok();
    }
    Status pop(Val **out) {
        if (stack_.size() <= floor())
            return bad(what_, "pop from an empty stack at byte %llu", at_);
        *out = stack_.back();
        stack_.pop_back();
        return Status::Ok();
    }
    size_t floor() const { return marks_.empty() ? 0 : marks_.back(); }
    // The values above the last mark, removed with it.
    Status take_marked(std::vector<Val *> *out) {
        if (marks_.empty()) return bad(what_, "no MARK before byte %llu", at_);
        const size_t m = marks_.back();
        marks_.pop_back();
        out->assign(stack_.begin() + long(m), stack_.end());
        stack_.resize(m);
        return Status::Ok();
    }
    Status str(size_t len) {
        BH07_TRY(need(len));
        Val *v = nullptr;
        BH07_TRY(push(Val::kStr, &v));
        v->s.assign(reinterpret_cast<const char *>(p_ + at_), len);
        at_ += len;
        return Status::Ok();
    }
    Status integer(int64_t value) {
        Val *v = nullptr;
        BH07_TRY(push(Val::kInt, &v));
        v->i = value;
        return Status::Ok();
    }
    Status memo_put(uint64_t index) {
        if (stack_.empty()) return bad(what_, "memo store from an empty stack");
        if (memo_.size() >= kMaxMemo && !memo_.count(index))
            return bad(what_, "more than %llu memo entries", kMaxMemo);
        memo_[index] = stack_.back();
        return Status::Ok();
    }
    Status memo_get(uint64_t index) {
        auto it = memo_.find(index);
        if (it == memo_.end()) return bad(what_, "memo entry %llu was never stored", index);
        stack_.push_back(it->second);
        if (stack_.size() > kMaxObjects) return bad(what_, "a stack deeper than %llu", kMaxObjects);
        return Status::Ok();
    }
    Status memo_dup() {
        stack_.push_back(stack_.back());
        if (stack_.size() > kMaxObjects) return bad(what_, "a stack deeper than %llu", kMaxObjects);
        return Status::Ok();
    }
    Status tuple_of(std::vector<Val *> items) {
        Val *v = nullptr;
        BH07_TRY(push(Val::kTuple, &v));
        v->items = std::move(items);
        return Status::Ok();
    }
    Status setitems(std::vector<Val *> kv) {
        Val *d = nullptr;
        BH07_TRY(pop(&d));
        if (kv.size() % 2) return bad(what_, "SETITEMS with an odd count");
        if (d->kind == Val::kDict)
            for (size_t k = 0; k < kv.size(); k += 2) d->dict.push_back({kv[k], kv[k + 1]});
        stack_.push_back(d);  // on anything else (an opaque object's state): read past
        return Status::Ok();
    }
    Status appends(std::vector<Val *> items) {
        Val *l = nullptr;
        BH07_TRY(pop(&l));
        if (l->kind == Val::kList) l->items.insert(l->items.end(), items.begin(), items.end());
        stack_.push_back(l);
        return Status::Ok();
    }
    Status reduce(Val *callable, Val *args) {
        const std::string fn = callable->kind == Val::kGlobal ? callable->s : "";
        const std::vector<Val *> &a = args->items;
        if (fn == "collections.OrderedDict") return push(Val::kDict);
        if (fn == "torch._utils._rebuild_tensor_v2" || fn == "torch._utils._rebuild_tensor") {
            if (args->kind != Val::kTuple || a.size() < 4 || a[0]->kind != Val::kStorage ||
                a[1]->kind != Val::kInt || a[2]->kind != Val::kTuple || a[3]->kind != Val::kTuple ||
                a[2]->items.size() != a[3]->items.size() || a[2]->items.size() > size_t(kMaxDims))
                return bad(what_, "a malformed _rebuild_tensor_v2 call at byte %llu", at_);
            Val *t = nullptr;
            BH07_TRY(push(Val::kTensor, &t));
            t->items = {a[0]};
            t->i = a[1]->i;
            for (size_t d = 0; d < a[2]->items.size(); ++d) {
                if (a[2]->items[d]->kind != Val::kInt || a[3]->items[d]->kind != Val::kInt)
                    return bad(what_, "a tensor size or stride that is not an int");
                t->sizes.push_back(a[2]->items[d]->i);
                t->strides.push_back(a[3]->items[d]->i);
            }
            return Status::Ok();
        }
        if ((fn == "torch._utils._rebuild_parameter" ||
             fn == "torch._utils._rebuild_parameter_with_state") &&
            args->kind == Val::kTuple && !a.empty() && a[0]->kind == Val::kTensor) {
            stack_.push_back(a[0]);
            return Status::Ok();
        }
        return push(Val::kOpaque);  // nothing is called
    }

    Status step(uint8_t op) {
        Val *a = nullptr, *b = nullptr;
        std::vector<Val *> items;
        switch (op) {
            case 0x80:
                BH07_TRY(need(1));
                ++at_;
                return Status::Ok();  // PROTO
            case 0x95:
                BH07_TRY(need(8));
                at_ += 8;
                return Status::Ok();  // FRAME
            case '.':
                return Status::Ok();  // STOP
            case '(':                 // MARK
                if (marks_.size() >= kMaxObjects) return bad(what_, "too many marks");
                marks_.push_back(stack_.size());
                return Status::Ok();
            case '}':
                return push(Val::kDict);
            case ']':
                return push(Val::kList);
            case ')':
                return tuple_of({});
            case 't':
                BH07_TRY(take_marked(&items));
                return tuple_of(std::move(items));
            case 0x85:
            case 0x86:
            case 0x87: {  // TUPLE1..3
                const size_t k = size_t(op - 0x84);
                if (stack_.size() < floor() + k) return bad(what_, "TUPLE%llu on a short stack", k);
                items.assign(stack_.end() - long(k), stack_.end());
                stack_.resize(stack_.size() - k);
                return tuple_of(std::move(items));
            }
            case 'q':
                BH07_TRY(need(1));
                return memo_put(p_[at_++]);
            case 'r':
                BH07_TRY(need(4));
                at_ += 4;
                return memo_put(le(p_ + at_ - 4, 4));
            case 0x94:
                return memo_put(memo_.size());  // MEMOIZE
            case 'h':
                BH07_TRY(need(1));
                return memo_get(p_[at_++]);
            case 'j':
                BH07_TRY(need(4));
                at_ += 4;
                return memo_get(le(p_ + at_ - 4, 4));
            case 'X':
            case 'B':
                BH07_TRY(need(4));
                at_ += 4;
                return str(size_t(le(p_ + at_ - 4, 4)));
            case 0x8c:
            case 'C':
                BH07_TRY(need(1));
                return str(p_[at_++]);  // SHORT_BIN*
            case 0x8d:
            case 0x8e: {  // BINUNICODE8/BYTES8
                BH07_TRY(need(8));
                const uint64_t len = le(p_ + at_, 8);
                at_ += 8;
                if (len > n_) return bad(what_, "a string longer than the pickle");
                return str(size_t(len));
            }
            case 'K':
                BH07_TRY(need(1));
                return integer(p_[at_++]);
            case 'M':
                BH07_TRY(need(2));
                at_ += 2;
                return integer(int64_t(le(p_ + at_ - 2, 2)));
            case 'J':
                BH07_TRY(need(4));
                at_ += 4;
                return integer(int32_t(uint32_t(le(p_ + at_ - 4, 4))));
            case 0x8a: {  // LONG1
                BH07_TRY(need(1));
                const size_t len = p_[at_++];
                BH07_TRY(need(len));
                if (len > 8) return bad(what_, "an integer of %llu bytes (at most 8)", len);
                uint64_t v = len ? le(p_ + at_, int(len)) : 0;
                if (len && len < 8 && (p_[at_ + len - 1] & 0x80)) v |= ~uint64_t(0) << (8 * len);
                at_ += len;
                return integer(int64_t(v));
            }
            case 'G': {  // BINFLOAT (big-endian)
                BH07_TRY(need(8));
                uint64_t bits = 0;
                for (int k = 0; k < 8; ++k) bits = (bits << 8) | p_[at_ + size_t(k)];
                at_ += 8;
                BH07_TRY(push(Val::kFloat, &a));
                std::memcpy(&a->i, &bits, 8);
                return Status::Ok();
            }
            case 0x88:
            case 0x89:
                BH07_TRY(push(Val::kBool, &a));
                a->i = op == 0x88;
                return Status::Ok();
            case 'N':
                return push(Val::kNone);
            case 'c': {  // GLOBAL "mod\nname\n"
                std::string parts[2];
                for (std::string &s : parts) {
                    const void *nl = std::memchr(p_ + at_, '\n', n_ - at_);
                    if (!nl) return bad(what_, "GLOBAL without its newline");
                    const size_t len = size_t(static_cast<const uint8_t *>(nl) - (p_ + at_));
                    s.assign(reinterpret_cast<const char *>(p_ + at_), len);
                    at_ += len + 1;
                }
                BH07_TRY(push(Val::kGlobal, &a));
                a->s = parts[0] + "." + parts[1];
                return Status::Ok();
            }
            case 0x93:  // STACK_GLOBAL
                BH07_TRY(pop(&b));
                BH07_TRY(pop(&a));
                if (a->kind != Val::kStr || b->kind != Val::kStr)
                    return bad(what_, "STACK_GLOBAL of non-strings");
                {
                    Val *g = nullptr;
                    BH07_TRY(push(Val::kGlobal, &g));
                    g->s = a->s + "." + b->s;
                }
                return Status::Ok();
            case 'R':  // REDUCE
                BH07_TRY(pop(&b));
                BH07_TRY(pop(&a));
                return reduce(a, b);
            case 0x81:  // NEWOBJ
                BH07_TRY(pop(&b));
                BH07_TRY(pop(&a));
                return push(Val::kOpaque);
            case 'b':
                BH07_TRY(pop(&a));
                return need(0);  // BUILD: state ignored
            case 's':            // SETITEM
                BH07_TRY(pop(&b));
                BH07_TRY(pop(&a));
                return setitems({a, b});
            case 'u':
                BH07_TRY(take_marked(&items));
                return setitems(std::move(items));
            case 'a':
                BH07_TRY(pop(&a));
                return appends({a});
            case 'e':
                BH07_TRY(take_marked(&items));
                return appends(std::move(items));
            case '0':
                return pop(&a);
            case '1':
                return take_marked(&items);
            case '2':
                if (stack_.size() <= floor()) return bad(what_, "DUP on an empty stack");
                return memo_dup();
            case 'Q': {  // BINPERSID
                BH07_TRY(pop(&a));
                const std::vector<Val *> &t = a->items;
                if (a->kind != Val::kTuple || t.size() < 5 || t[0]->kind != Val::kStr ||
                    t[0]->s != "storage" || t[1]->kind != Val::kGlobal || t[2]->kind != Val::kStr ||
                    t[4]->kind != Val::kInt || t[4]->i < 0)
                    return bad(what_, "a persistent id that is not a storage at byte %llu", at_);
                const char *dtype = nullptr;
                for (const Storage &s : kStorages)
                    if (t[1]->s == s.torch_name) dtype = s.dtype;
                BH07_TRY(push(Val::kStorage, &b));
                b->s = t[2]->s, b->i = t[4]->i, b->dtype = dtype ? dtype : t[1]->s;
                return Status::Ok();
            }
            default:
                return bad(what_,
                           "pickle opcode 0x%02llx at byte %llu is not one torch.save writes", op,
                           at_ - 1);
        }
    }

    const uint8_t *p_;
    size_t n_, at_ = 0;
    std::string what_;
    std::vector<std::unique_ptr<Val>> pool_;
    std::vector<Val *> stack_;
    std::vector<size_t> marks_;
    std::unordered_map<uint64_t, Val *> memo_;
};

}  // namespace

Status TorchCheckpoint::open(const std::string &path, std::unique_ptr<TorchCheckpoint> *out) {
    std::unique_ptr<TorchCheckpoint> f(new TorchCheckpoint());
    BH07_TRY(f->file_.open(path, 22, "a torch.save archive"));
    BH07_TRY(f->parse(f->file_.data(), f->file_.size(), path));
    *out = std::move(f);
    return Status::Ok();
}

Status TorchCheckpoint::parse_borrowed(const uint8_t *data, size_t size, const std::string &name,
                                       std::unique_ptr<TorchCheckpoint> *out) {
    std::unique_ptr<TorchCheckpoint> f(new TorchCheckpoint());
    BH07_TRY(f->parse(data, size, name));
    *out = std::move(f);
    return Status::Ok();
}

Status TorchCheckpoint::parse(const uint8_t *bytes, size_t size, const std::string &what) {
    std::map<std::string, ZipEntry> zip;
    BH07_TRY(read_zip(bytes, size, what, &zip));
    // <archive>/data.pkl: the archive folder is torch.save's choice ("archive", the file's stem).
    std::string prefix;
    const ZipEntry *pkl = nullptr;
    for (const auto &kv : zip) {
        const std::string &n = kv.first;
        const size_t slash = n.find('/');
        if (slash != std::string::npos && n.compare(slash, std::string::npos, "/data.pkl") == 0) {
            if (pkl) return bad(what, "two data.pkl entries");
            prefix = n.substr(0, slash + 1), pkl = &kv.second;
        }
    }
    if (!pkl)
        return bad(what,
                   "no <archive>/data.pkl: not a torch.save file (or one from before "
                   "PyTorch 1.6, which this reader does not take)");
    Unpickler up(bytes + pkl->offset, size_t(pkl->size), what);
    Val *root = nullptr;
    BH07_TRY(up.run(&root));
    if (root->kind != Val::kDict) return bad(what, "the saved object is not a dict");

    auto tensor = [&](const std::string &name, const Val &t, SafeTensor *out) -> Status {
        const Val &s = *t.items[0];
        const int esize = dtype_bytes(s.dtype);
        if (esize == 0)
            return make_error(BH07_ERR_UNSUPPORTED, "%s: tensor %s has storage type %s",
                              what.c_str(), name.c_str(), s.dtype.c_str());
        auto it = zip.find(prefix + "data/" + s.s);
        if (it == zip.end()) return bad(what, "a tensor's storage has no data entry");
        const ZipEntry &e = it->second;
        const uint64_t numel = uint64_t(s.i);
        if (numel > e.size / uint64_t(esize) || numel * uint64_t(esize) != e.size)
            return bad(what, "a storage of %llu elements in %llu bytes", numel, e.size);
        // The largest element the view reaches must lie inside the storage.
        uint64_t count = 1, last = uint64_t(t.i), contiguous_stride = 1;
        bool contiguous = t.i >= 0;
        if (t.i < 0 || uint64_t(t.i) > numel)
            return bad(what, "storage offset %llu outside the storage", uint64_t(t.i));
        for (size_t d = t.sizes.size(); d-- > 0;) {
            const int64_t n = t.sizes[d], st = t.strides[d];
            if (n < 0 || st < 0 || uint64_t(n) > numel + 1 || uint64_t(st) > numel + 1)
                return bad(what, "a tensor size %llu or stride %llu out of range", uint64_t(n),
                           uint64_t(st));
            uint64_t reach = 0;
            if (__builtin_mul_overflow(count, uint64_t(n), &count) || count > numel ||
                (n > 0 && (__builtin_mul_overflow(uint64_t(n - 1), uint64_t(st), &reach) ||
                           __builtin_add_overflow(last, reach, &last))))
                return bad(what, "a tensor view larger than its storage");
            if (n > 1 && uint64_t(st) != contiguous_stride) contiguous = false;
            contiguous_stride *= uint64_t(n);  // <= count <= numel
        }
        if (count > 0 && last >= numel) return bad(what, "a tensor view reaches past its storage");
        out->dtype = s.dtype;
        out->shape.clear();
        for (int64_t n : t.sizes) out->shape.push_back(uint64_t(n));
        out->n_elems = count;
        out->n_bytes = count * uint64_t(esize);
        out->file = what;
        const uint8_t *base = bytes + e.offset;
        if (contiguous || count == 0) {
            out->data = base + uint64_t(t.i) * uint64_t(esize);
            return Status::Ok();
        }
        // A strided view: gathered into a copy, element by element.
        copies_.emplace_back(new std::vector<uint8_t>(size_t(out->n_bytes)));
        uint8_t *dst = copies_.back()->data();
        std::vector<int64_t> idx(t.sizes.size(), 0);
        for (uint64_t k = 0; k < count; ++k) {
            uint64_t src = uint64_t(t.i);
            for (size_t d = 0; d < idx.size(); ++d)
                src += uint64_t(idx[d]) * uint64_t(t.strides[d]);
            std::memcpy(dst + k * uint64_t(esize), base + src * uint64_t(esize), size_t(esize));
            for (size_t d = idx.size(); d-- > 0;) {
                if (++idx[d] < t.sizes[d]) break;
                idx[d] = 0;
            }
        }
        out->data = dst;
        return Status::Ok();
    };
    auto collect = [&](const std::string &key, const Val &dict) -> Status {
        std::map<std::string, SafeTensor> tensors;
        for (const auto &kv : dict.dict) {
            if (kv.first->kind != Val::kStr || kv.second->kind != Val::kTensor) continue;
            const std::string &dt = kv.second->items[0]->dtype;
            if (dt != "F32" && dt != "F16" && dt != "BF16") {
                skipped_.push_back((key.empty() ? "" : key + "/") + kv.first->s + " (" + dt + ")");
                continue;
            }
            SafeTensor t;
            BH07_TRY(tensor(kv.first->s, *kv.second, &t));
            if (!tensors.emplace(kv.first->s, t).second)
                return bad(what, "a tensor name saved twice");
        }
        if (!tensors.empty()) dicts_[key] = std::move(tensors);
        return Status::Ok();
    };
    BH07_TRY(collect("", *root));
    for (const auto &kv : root->dict)
        if (kv.first->kind == Val::kStr && kv.second->kind == Val::kDict)
            BH07_TRY(collect(kv.first->s, *kv.second));
    return Status::Ok();
}

}  // namespace bh07
