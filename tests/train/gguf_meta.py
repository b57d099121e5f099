"""The metadata of a GGUF file (the key/value part of the header), for tests: gguf_meta(path)
returns {key: value}, arrays as lists. Written from the GGUF specification."""
import struct

_SCALAR = {0: "<B", 1: "<b", 2: "<H", 3: "<h", 4: "<I", 5: "<i", 6: "<f", 7: "<?", 10: "<Q",
           11: "<q", 12: "<d"}


def _string(f):
    (n,) = struct.unpack("<Q", f.read(8))
    return f.read(n).decode("utf-8")


def _value(f, t):
    if t == 8:
        return _string(f)
    if t == 9:
        (et,) = struct.unpack("<I", f.read(4))
        (n,) = struct.unpack("<Q", f.read(8))
        return [_value(f, et) for _ in range(n)]
    fmt = _SCALAR[t]
    return struct.unpack(fmt, f.read(struct.calcsize(fmt)))[0]


def gguf_meta(path):
    with open(path, "rb") as f:
        assert f.read(4) == b"GGUF", "not a GGUF file"
        (version,) = struct.unpack("<I", f.read(4))
        assert version >= 2
        _n_tensors, n_kv = struct.unpack("<QQ", f.read(16))
        out = {}
        for _ in range(n_kv):
            key = _string(f)
            (t,) = struct.unpack("<I", f.read(4))
            out[key] = _value(f, t)
        return out
