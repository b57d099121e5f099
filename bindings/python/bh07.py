"""Python bindings for the bh07 C API over ctypes (no compiled extension).

    import numpy as np, bh07
    model = bh07.Model("policy.gguf")
    sess = model.session(n_threads=2)
    sess.push_tokens([1, 2, 3])
    sess.push_image(view=0, rgb=frame_uint8_hxwx3)
    sess.push_state(np.zeros(model.info.state_dim, np.float32))
    sess.forward_latents()
    actions = sess.sample(seed=0)           # numpy [chunk_len, action_dim]

The library is found from $BH07_LIBRARY, else libbh07.so.0 on the loader path. Errors raise
bh07.Error with the status and the library's message. A Session is used by one thread at a time.
"""
import ctypes
import os

import numpy as np

_lib = ctypes.CDLL(os.environ.get("BH07_LIBRARY", "libbh07.so.0"))

_STATUS = {0: "ok", 1: "invalid argument", 2: "i/o error", 3: "bad model file", 4: "unsupported",
           5: "out of memory", 6: "capacity exceeded", 7: "call out of order", 8: "internal error"}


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


class _SessionParams(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("n_threads", ctypes.c_int32),
                ("max_text_tokens", ctypes.c_uint32)]


class _MemoryInfo(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("arena_bytes", ctypes.c_uint64),
                ("weights_bytes", ctypes.c_uint64)]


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
    "bh07_model_load": [ctypes.c_char_p, _p, ctypes.POINTER(_p)],
    "bh07_model_get_info": [_p, ctypes.POINTER(ModelInfo)],
    "bh07_session_create": [_p, ctypes.POINTER(_SessionParams), ctypes.POINTER(_p)],
    "bh07_session_get_memory": [_p, ctypes.POINTER(_MemoryInfo)],
    "bh07_context_reset": [_p],
    "bh07_context_push_tokens": [_p, ctypes.POINTER(ctypes.c_int32), ctypes.c_size_t],
    "bh07_context_push_image": [_p, ctypes.POINTER(_Image)],
    "bh07_context_push_state": [_p, _f32p, ctypes.c_size_t],
    "bh07_forward_latents": [_p],
    "bh07_get_latents": [_p, _f32p, ctypes.c_size_t],
    "bh07_sample_actions": [_p, ctypes.POINTER(_SampleParams), _f32p, ctypes.c_size_t],
}.items():
    fn = getattr(_lib, name)
    fn.argtypes, fn.restype = args, ctypes.c_int
_lib.bh07_model_free.argtypes = [_p]
_lib.bh07_session_free.argtypes = [_p]
_lib.bh07_last_error.restype = ctypes.c_char_p
_lib.bh07_version_string.restype = ctypes.c_char_p


def _check(status):
    if status != 0:
        raise Error(status, _lib.bh07_last_error().decode(errors="replace"))


def _f32(a):
    return np.ascontiguousarray(a, dtype=np.float32)


def version():
    return _lib.bh07_version_string().decode()


class Model:
    def __init__(self, path):
        self._h = _p()
        _check(_lib.bh07_model_load(os.fsencode(path), None, ctypes.byref(self._h)))
        self.info = ModelInfo(struct_size=ctypes.sizeof(ModelInfo))
        _check(_lib.bh07_model_get_info(self._h, ctypes.byref(self.info)))

    def session(self, n_threads=0, max_text_tokens=0):
        return Session(self, n_threads, max_text_tokens)

    def close(self):
        if self._h:
            _lib.bh07_model_free(self._h)
            self._h = _p()

    __del__ = close


class Session:
    def __init__(self, model, n_threads=0, max_text_tokens=0):
        self.model = model  # keeps the model alive for as long as the session
        self.info = model.info
        params = _SessionParams(ctypes.sizeof(_SessionParams), n_threads, max_text_tokens)
        self._h = _p()
        _check(_lib.bh07_session_create(model._h, ctypes.byref(params), ctypes.byref(self._h)))

    def memory(self):
        m = _MemoryInfo(struct_size=ctypes.sizeof(_MemoryInfo))
        _check(_lib.bh07_session_get_memory(self._h, ctypes.byref(m)))
        return {"arena_bytes": m.arena_bytes, "weights_bytes": m.weights_bytes}

    def reset(self):
        _check(_lib.bh07_context_reset(self._h))

    def push_tokens(self, ids):
        a = np.ascontiguousarray(ids, dtype=np.int32)
        _check(_lib.bh07_context_push_tokens(
            self._h, a.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)), a.size))

    def push_image(self, view, rgb):
        """rgb: uint8 array [height, width, 3]; rows may be strided."""
        rgb = np.asarray(rgb)
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.strides[1:] != (3, 1):
            rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        img = _Image(ctypes.sizeof(_Image), view, rgb.shape[1], rgb.shape[0], rgb.strides[0],
                     rgb.ctypes.data_as(ctypes.POINTER(ctypes.c_uint8)))
        _check(_lib.bh07_context_push_image(self._h, ctypes.byref(img)))

    def push_state(self, state):
        a = _f32(state)
        _check(_lib.bh07_context_push_state(self._h, a.ctypes.data_as(_f32p), a.size))

    def forward_latents(self):
        _check(_lib.bh07_forward_latents(self._h))

    def latents(self):
        out = np.empty((self.info.n_latents, self.info.latent_dim), np.float32)
        _check(_lib.bh07_get_latents(self._h, out.ctypes.data_as(_f32p), out.size))
        return out

    def sample(self, seed=0, num_steps=0, noise=None, prefix=None):
        T, A = self.info.chunk_len, self.info.action_dim
        p = _SampleParams(ctypes.sizeof(_SampleParams), num_steps, seed)
        keep = []
        if noise is not None:
            keep.append(_f32(noise))
            p.noise = keep[-1].ctypes.data_as(_f32p)
        if prefix is not None:
            keep.append(_f32(prefix).reshape(-1, A))
            p.prefix = keep[-1].ctypes.data_as(_f32p)
            p.prefix_len = keep[-1].shape[0]
        out = np.empty((T, A), np.float32)
        _check(_lib.bh07_sample_actions(self._h, ctypes.byref(p), out.ctypes.data_as(_f32p), out.size))
        return out

    def close(self):
        if self._h:
            _lib.bh07_session_free(self._h)
            self._h = _p()

    __del__ = close
