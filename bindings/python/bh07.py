"""Python bindings for the bh07 C API over ctypes (no compiled extension).

    import numpy as np, bh07
    model = bh07.Model("policy.gguf")
    sess = model.session(n_threads=2)
    sess.push_tokens([1, 2, 3])
    sess.push_image(view=0, rgb=frame_uint8_hxwx3)
    sess.push_state(np.zeros(model.info.state_dim, np.float32))
    sess.forward_latents()
    actions = sess.sample(seed=0)           # numpy [chunk_len, action_dim]

The library is found from $BH07_LIBRARY, else libbh07.so.<ABI version> on the loader path.

What the binding guarantees, so that no argument can crash the interpreter:
  - Arrays are checked before any pointer reaches C: dtype (TypeError), shape and exact length
    (ValueError). Token ids: integer arrays whose values fit int32. State, noise and prefix:
    float32 or float64 (converted to float32), of exactly the model's length. Images: uint8 arrays
    of shape (height, width, 3) only (no RGBA, CHW or batched layouts, no float pixels). Row
    strides are passed to C as they are; images with negative or non-contiguous strides (flipped
    or column-sliced views) are copied into a contiguous array first.
  - Integers (view, seed, steps, threads) are range-checked in Python: nothing wraps silently.
  - A Session keeps its Model (and a Model its memory buffer) alive; closing a Model while
    sessions live is safe (the library frees it with the last session); any call on a closed
    object raises ValueError.
  - Library errors raise bh07.Error with the status and the library's message.
A Session is used by one thread at a time.
"""
import ctypes
import os

import numpy as np

ABI_VERSION = 1
_lib = ctypes.CDLL(os.environ.get("BH07_LIBRARY", f"libbh07.so.{ABI_VERSION}"))

_STATUS = {0: "ok", 1: "invalid argument", 2: "i/o error", 3: "bad model file", 4: "unsupported",
           5: "out of memory", 6: "capacity exceeded", 7: "call out of order", 8: "internal error",
           9: "non-finite result"}


class Error(RuntimeError):
    def __init__(self, status, message):
        super().__init__(f"{_STATUS.get(status, status)}: {message}")
        self.status = status


class ModelInfo(ctypes.Structure):
    _fields_ = [(n, ctypes.c_uint32) for n in (
        "struct_size", "action_dim", "state_dim", "chunk_len", "n_latents", "latent_dim", "n_views",
        "n_frames", "image_size", "default_steps", "n_layers", "has_tokenizer")] + [
        ("n_params", ctypes.c_uint64), ("vocab_size", ctypes.c_uint32),
        ("max_text_tokens", ctypes.c_uint32)]


class _ModelParams(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("use_mmap", ctypes.c_uint32),
                ("log", ctypes.c_void_p), ("log_user_data", ctypes.c_void_p)]


class _SessionParams(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("n_threads", ctypes.c_int32),
                ("max_text_tokens", ctypes.c_uint32)]


class _MemoryInfo(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("arena_bytes", ctypes.c_uint64),
                ("weights_bytes", ctypes.c_uint64)]


class _PlanInfo(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("n_threads", ctypes.c_uint32),
                ("arena_bytes", ctypes.c_uint64), ("arena_alignment", ctypes.c_uint64),
                ("flops_image", ctypes.c_uint64), ("flops_forward", ctypes.c_uint64),
                ("flops_step", ctypes.c_uint64), ("flops_sample", ctypes.c_uint64),
                ("n_slots", ctypes.c_uint32), ("max_text_tokens", ctypes.c_uint32)]


class _Image(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("view", ctypes.c_uint32),
                ("width", ctypes.c_uint32), ("height", ctypes.c_uint32),
                ("stride_bytes", ctypes.c_uint32), ("rgb", ctypes.POINTER(ctypes.c_uint8))]


class _SampleParams(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("num_steps", ctypes.c_uint32),
                ("seed", ctypes.c_uint64), ("noise", ctypes.POINTER(ctypes.c_float)),
                ("prefix", ctypes.POINTER(ctypes.c_float)), ("prefix_len", ctypes.c_uint32)]


_p = ctypes.c_void_p
_f32p = ctypes.POINTER(ctypes.c_float)
for name, args in {
    "bh07_model_load": [ctypes.c_char_p, ctypes.POINTER(_ModelParams), ctypes.POINTER(_p)],
    "bh07_model_load_from_memory": [_p, ctypes.c_size_t, ctypes.POINTER(_ModelParams),
                                    ctypes.POINTER(_p)],
    "bh07_model_get_info": [_p, ctypes.POINTER(ModelInfo)],
    "bh07_session_plan": [_p, ctypes.POINTER(_SessionParams), ctypes.POINTER(_PlanInfo)],
    "bh07_session_create": [_p, ctypes.POINTER(_SessionParams), ctypes.POINTER(_p)],
    "bh07_session_get_memory": [_p, ctypes.POINTER(_MemoryInfo)],
    "bh07_context_reset": [_p],
    "bh07_context_push_tokens": [_p, ctypes.POINTER(ctypes.c_int32), ctypes.c_size_t],
    "bh07_context_push_text": [_p, ctypes.c_char_p],
    "bh07_tokenize": [_p, ctypes.c_char_p, ctypes.c_size_t, ctypes.POINTER(ctypes.c_int32),
                      ctypes.c_size_t, ctypes.POINTER(ctypes.c_size_t)],
    "bh07_context_push_image": [_p, ctypes.POINTER(_Image)],
    "bh07_context_push_state": [_p, _f32p, ctypes.c_size_t],
    "bh07_forward_latents": [_p],
    "bh07_get_latents": [_p, _f32p, ctypes.c_size_t],
    "bh07_sample_actions": [_p, ctypes.POINTER(_SampleParams), _f32p, ctypes.c_size_t],
}.items():
    fn = getattr(_lib, name)
    fn.argtypes, fn.restype = args, ctypes.c_int
_lib.bh07_model_free.argtypes = [_p]
_lib.bh07_model_free.restype = None
_lib.bh07_session_free.argtypes = [_p]
_lib.bh07_session_free.restype = None
_lib.bh07_abi_version.restype = ctypes.c_uint32
_lib.bh07_model_camera_name.argtypes = [_p, ctypes.c_uint32]
_lib.bh07_model_camera_name.restype = ctypes.c_char_p
for _name in ("bh07_last_error", "bh07_version_string", "bh07_kernel_path"):
    getattr(_lib, _name).restype = ctypes.c_char_p
if _lib.bh07_abi_version() != ABI_VERSION:
    raise ImportError(f"bh07 library has ABI {_lib.bh07_abi_version()}, this binding {ABI_VERSION}")

_U32, _U64, _I32 = (1 << 32) - 1, (1 << 64) - 1, (1 << 31) - 1


def _check(status):
    if status != 0:
        raise Error(status, _lib.bh07_last_error().decode(errors="replace"))


def _utf8(text, name):
    if isinstance(text, str):
        return text.encode("utf-8", errors="surrogatepass")  # lone surrogates reach the C check
    if isinstance(text, (bytes, bytearray)):
        return bytes(text)
    raise TypeError(f"{name} must be str or bytes, not {type(text).__name__}")


def _int(value, name, lo, hi):
    """A Python or numpy integer in [lo, hi]; bool and floats are refused."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, not {type(value).__name__}")
    if not lo <= int(value) <= hi:
        raise ValueError(f"{name} = {value} is outside {lo} .. {hi}")
    return int(value)


def _floats(a, name, shapes):
    """A float32 C-contiguous copy/view of a float32/float64 array whose shape is one of `shapes`."""
    a = np.asarray(a)
    if a.dtype not in (np.float32, np.float64):
        raise TypeError(f"{name} must be float32 or float64, not {a.dtype}")
    if a.shape not in shapes:
        raise ValueError(f"{name} has shape {a.shape}, expected {' or '.join(map(str, shapes))}")
    return np.ascontiguousarray(a, dtype=np.float32)


def version():
    return _lib.bh07_version_string().decode()


def kernel_path():
    return _lib.bh07_kernel_path().decode()


class Model:
    """A loaded model. Model(path, use_mmap=True) or Model.from_memory(bytes_like)."""

    def __init__(self, path, use_mmap=True):
        self._h = _p()
        self._buffer = None  # the bytes of a model loaded from memory: they must outlive it
        params = _ModelParams(ctypes.sizeof(_ModelParams), 1 if use_mmap else 0)
        _check(_lib.bh07_model_load(os.fsencode(path), ctypes.byref(params), ctypes.byref(self._h)))
        self._read_info()

    @classmethod
    def from_memory(cls, data):
        """Loads from a bytes-like object; the bytes are copied once into an aligned buffer that
        the Model (and through it every Session) keeps alive."""
        raw = np.frombuffer(memoryview(data).cast("B"), dtype=np.uint8)
        buf = np.empty(raw.size + 64, np.uint8)
        start = (-buf.ctypes.data) % 64
        buf = buf[start:start + raw.size]
        buf[:] = raw
        self = cls.__new__(cls)
        self._h = _p()
        self._buffer = buf
        _check(_lib.bh07_model_load_from_memory(buf.ctypes.data, buf.size, None,
                                                ctypes.byref(self._h)))
        self._read_info()
        return self

    def _read_info(self):
        self.info = ModelInfo(struct_size=ctypes.sizeof(ModelInfo))
        _check(_lib.bh07_model_get_info(self._h, ctypes.byref(self.info)))

    def _handle(self):
        if not getattr(self, "_h", None):
            raise ValueError("the model is closed")
        return self._h

    @staticmethod
    def _params(n_threads, max_text_tokens):
        return _SessionParams(ctypes.sizeof(_SessionParams),
                              _int(n_threads, "n_threads", 0, _I32),
                              _int(max_text_tokens, "max_text_tokens", 0, _U32))

    def plan(self, n_threads=0, max_text_tokens=0):
        """What a session with these params costs (bytes, flops), without allocating it."""
        info = _PlanInfo(struct_size=ctypes.sizeof(_PlanInfo))
        params = self._params(n_threads, max_text_tokens)
        _check(_lib.bh07_session_plan(self._handle(), ctypes.byref(params), ctypes.byref(info)))
        return {name: getattr(info, name) for name, _ in _PlanInfo._fields_[1:]}

    def session(self, n_threads=0, max_text_tokens=0):
        return Session(self, n_threads, max_text_tokens)

    def camera_names(self):
        """The views' camera names (bh07-convert --cameras), or None when the model has none."""
        h = self._handle()
        names = [_lib.bh07_model_camera_name(h, v) for v in range(self.info.n_views)]
        return None if names[0] is None else [n.decode() for n in names]

    def tokenize(self, text):
        """Token ids (int32 array) of text (str, or UTF-8 bytes) under the model's tokenizer, as
        Hugging Face's tokenizers gives them; no template, no BOS. Bytes that are not UTF-8 raise
        bh07.Error (INVALID_ARGUMENT), as a model without a tokenizer does (UNSUPPORTED)."""
        data = _utf8(text, "text")
        n = ctypes.c_size_t(0)
        status = _lib.bh07_tokenize(self._handle(), data, len(data), None, 0, ctypes.byref(n))
        if status not in (0, 6):  # 6: CAPACITY, the measuring call's answer when there are ids
            _check(status)
        ids = np.zeros(n.value, dtype=np.int32)
        _check(_lib.bh07_tokenize(self._handle(), data, len(data),
                                  ids.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)), ids.size,
                                  ctypes.byref(n)))
        return ids

    def close(self):
        """Drops this handle; live sessions keep the model itself until they close."""
        h = getattr(self, "_h", None)
        if h:
            self._h = _p()
            _lib.bh07_model_free(h)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    __del__ = close


class Session:
    def __init__(self, model, n_threads=0, max_text_tokens=0):
        if not isinstance(model, Model):
            raise TypeError("model must be a bh07.Model")
        self._h = _p()
        self.model = model  # keeps the Model (and its memory buffer) alive as long as the session
        self.info = model.info
        params = Model._params(n_threads, max_text_tokens)
        _check(_lib.bh07_session_create(model._handle(), ctypes.byref(params),
                                        ctypes.byref(self._h)))

    def _handle(self):
        if not getattr(self, "_h", None):
            raise ValueError("the session is closed")
        return self._h

    def memory(self):
        m = _MemoryInfo(struct_size=ctypes.sizeof(_MemoryInfo))
        _check(_lib.bh07_session_get_memory(self._handle(), ctypes.byref(m)))
        return {"arena_bytes": m.arena_bytes, "weights_bytes": m.weights_bytes}

    def reset(self):
        _check(_lib.bh07_context_reset(self._handle()))

    def push_tokens(self, ids):
        """ids: a 1-D sequence or array of integer token ids (each must fit int32)."""
        a = np.asarray(ids)
        if a.size == 0:
            a = a.astype(np.int32)  # [] comes in as float64: an empty instruction is fine
        if a.dtype == np.bool_ or not np.issubdtype(a.dtype, np.integer):
            raise TypeError(f"token ids must be integers, not {a.dtype}")
        if a.ndim != 1:
            raise ValueError(f"token ids must be 1-D, got shape {a.shape}")
        if a.size and (a.min() < -(1 << 31) or a.max() > _I32):
            raise ValueError("a token id does not fit int32")
        a = np.ascontiguousarray(a, dtype=np.int32)
        _check(_lib.bh07_context_push_tokens(
            self._handle(), a.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)), a.size))

    def push_text(self, text):
        """The instruction as text (str, or UTF-8 bytes without NUL), through the model's
        instruction template and tokenizer; bh07.Error when the model has none."""
        data = _utf8(text, "text")
        if b"\0" in data:
            raise ValueError("text holds a NUL byte (the C call reads up to the first one)")
        _check(_lib.bh07_context_push_text(self._handle(), data))

    def push_image(self, view, rgb):
        """rgb: uint8 array of shape (height, width, 3). Rows may be strided (a crop of a larger
        frame is passed without a copy); flipped or column-strided views are copied first."""
        view = _int(view, "view", 0, self.info.n_views - 1)
        if not isinstance(rgb, np.ndarray):
            raise TypeError(f"rgb must be a numpy uint8 array, not {type(rgb).__name__}")
        if rgb.dtype != np.uint8:
            raise TypeError(f"rgb must be uint8 (0..255 RGB), not {rgb.dtype}")
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"rgb must have shape (height, width, 3), got {rgb.shape} "
                             "(no RGBA, CHW or batched layouts)")
        h, w = rgb.shape[:2]
        if h == 0 or w == 0:
            raise ValueError(f"rgb is empty: shape {rgb.shape}")
        if not (rgb.strides[2] == 1 and rgb.strides[1] == 3 and 3 * w <= rgb.strides[0] <= _U32):
            rgb = np.ascontiguousarray(rgb)
        img = _Image(ctypes.sizeof(_Image), view, w, h, rgb.strides[0],
                     rgb.ctypes.data_as(ctypes.POINTER(ctypes.c_uint8)))
        _check(_lib.bh07_context_push_image(self._handle(), ctypes.byref(img)))

    def push_state(self, state):
        """state: float array of exactly state_dim values."""
        a = _floats(state, "state", [(self.info.state_dim,)])
        _check(_lib.bh07_context_push_state(self._handle(), a.ctypes.data_as(_f32p), a.size))

    def forward_latents(self):
        _check(_lib.bh07_forward_latents(self._handle()))

    def latents(self):
        out = np.empty((self.info.n_latents, self.info.latent_dim), np.float32)
        _check(_lib.bh07_get_latents(self._handle(), out.ctypes.data_as(_f32p), out.size))
        return out

    def sample(self, seed=0, num_steps=0, noise=None, prefix=None):
        """Returns [chunk_len, action_dim] float32. noise: (chunk_len, action_dim) or flat;
        prefix: (d, action_dim) rows to inpaint, d <= chunk_len."""
        T, A = self.info.chunk_len, self.info.action_dim
        p = _SampleParams(ctypes.sizeof(_SampleParams), _int(num_steps, "num_steps", 0, _U32),
                          _int(seed, "seed", 0, _U64))
        keep = []
        if noise is not None:
            keep.append(_floats(noise, "noise", [(T, A), (T * A,)]))
            p.noise = keep[-1].ctypes.data_as(_f32p)
        if prefix is not None:
            pre = np.asarray(prefix)
            if pre.ndim != 2 or pre.shape[1] != A or pre.shape[0] > T:
                raise ValueError(f"prefix has shape {pre.shape}, expected (d, {A}) with d <= {T}")
            keep.append(_floats(pre, "prefix", [pre.shape]))
            p.prefix = keep[-1].ctypes.data_as(_f32p)
            p.prefix_len = pre.shape[0]
        out = np.empty((T, A), np.float32)
        _check(_lib.bh07_sample_actions(self._handle(), ctypes.byref(p), out.ctypes.data_as(_f32p),
                                        out.size))
        return out

    def close(self):
        h = getattr(self, "_h", None)
        if h:
            self._h = _p()
            _lib.bh07_session_free(h)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    __del__ = close
