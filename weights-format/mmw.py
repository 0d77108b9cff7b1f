"""Reader and writer of the .mmw model format (weights-format/SPEC.md), NumPy only.

Used by convert_deepmesh.py, by the PyTorch reference model and by training scripts. The C++
loader (src/weights/weights.cpp) is the authority on validity; this module mirrors its rules:
the tensor list of a config (expected_tensors), the dtypes and the layout. Keep the two in sync
(tests/weights/convert_test.py compares them).

    import mmw
    f = mmw.MmwFile("model.mmw")
    cfg = f.config                       # dict, SPEC.md section 3
    w = f.array("transformer.wte.weight")  # float32 ndarray (vocab, n_embd)

    mmw.write_mmw("out.mmw", cfg, [(name, ndarray), ...], dtype="f16", provenance={...})
"""

import json
import os
import struct

import numpy as np

MAGIC = b"MMW\x00\r\n\x1a\n"
VERSION = 1
ALIGNMENT = 64
FIXED_HEADER = 40
MAX_JSON_BYTES = 16 << 20
DTYPES = ("f32", "f16", "bf16", "q8_0")
Q8_BLOCK = 32
Q8_BLOCK_BYTES = 34
ENCODER_PREFIX = "conditioner.point_encoder.model.shape_model.encoder"


class MmwError(Exception):
    """A malformed file or an inconsistent config; the message is one line."""


def align_up(v, a=ALIGNMENT):
    return (v + a - 1) // a * a


# ---- dtypes --------------------------------------------------------------------------------------

def tensor_bytes(dtype, shape):
    n = int(np.prod(shape, dtype=np.int64)) if len(shape) else 1
    if dtype == "f32":
        return 4 * n
    if dtype in ("f16", "bf16"):
        return 2 * n
    if dtype == "q8_0":
        if len(shape) == 0 or shape[-1] % Q8_BLOCK:
            raise MmwError("q8_0 needs the last dimension a multiple of 32, got shape %s" % (list(shape),))
        return n // Q8_BLOCK * Q8_BLOCK_BYTES
    raise MmwError("unknown dtype %r" % (dtype,))


def storage_dtype(requested, shape):
    """The dtype a tensor is stored in when a model is written "in" `requested` (SPEC.md section 5)."""
    if len(shape) <= 1:
        return "f32"
    if requested == "q8_0" and shape[-1] % Q8_BLOCK:
        return "f32"
    return requested


def f32_to_bf16_bits(x):
    """Round-to-nearest-even float32 -> bfloat16 bits (uint16); NaN stays NaN."""
    u = np.ascontiguousarray(x, dtype=np.float32).view(np.uint32)
    nan = (u & 0x7FFFFFFF) > 0x7F800000
    r = ((u + np.uint32(0x7FFF) + ((u >> 16) & np.uint32(1))) >> 16).astype(np.uint16)
    if nan.any():
        r[nan] = ((u[nan] >> 16) | 0x40).astype(np.uint16)
    return r


def bf16_bits_to_f32(h):
    return (np.asarray(h, dtype=np.uint16).astype(np.uint32) << 16).view(np.float32)


def quantize_q8_0(x):
    """float32 (..., k*32) -> bytes of q8_0 blocks (GGUF's Q8_0: f16 scale, 32 x int8)."""
    x = np.ascontiguousarray(x, dtype=np.float32).reshape(-1, Q8_BLOCK)
    amax = np.abs(x).max(axis=1)
    d = amax / np.float32(127.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(d != 0, np.float32(1.0) / d, np.float32(0.0)).astype(np.float32)
    # C's lround (halves away from zero) of the float32 product, evaluated exactly in float64.
    v = (x * inv[:, None]).astype(np.float64)
    q = (np.sign(v) * np.floor(np.abs(v) + 0.5)).astype(np.int8)
    out = np.empty((x.shape[0], Q8_BLOCK_BYTES), dtype=np.uint8)
    out[:, 0:2] = d.astype(np.float16).view(np.uint8).reshape(-1, 2)
    out[:, 2:] = q.view(np.uint8)
    return out.reshape(-1)


def dequantize_q8_0(raw, n):
    blocks = np.frombuffer(raw, dtype=np.uint8, count=n // Q8_BLOCK * Q8_BLOCK_BYTES).reshape(-1, Q8_BLOCK_BYTES)
    d = blocks[:, 0:2].copy().view(np.float16).astype(np.float32)
    q = blocks[:, 2:].copy().view(np.int8).astype(np.float32)
    return (d * q).reshape(-1)


def encode(array, dtype):
    """float array -> the bytes stored for `dtype`."""
    a = np.ascontiguousarray(array, dtype=np.float32)
    if dtype == "f32":
        return a.astype("<f4", copy=False).tobytes()
    if dtype == "f16":
        return a.astype("<f2").tobytes()
    if dtype == "bf16":
        return f32_to_bf16_bits(a).astype("<u2", copy=False).tobytes()
    if dtype == "q8_0":
        return quantize_q8_0(a).tobytes()
    raise MmwError("unknown dtype %r" % (dtype,))


def decode(raw, dtype, shape):
    """Stored bytes -> float32 ndarray of `shape`."""
    n = int(np.prod(shape, dtype=np.int64)) if len(shape) else 1
    if dtype == "f32":
        a = np.frombuffer(raw, dtype="<f4", count=n)
    elif dtype == "f16":
        a = np.frombuffer(raw, dtype="<f2", count=n).astype(np.float32)
    elif dtype == "bf16":
        a = bf16_bits_to_f32(np.frombuffer(raw, dtype="<u2", count=n))
    elif dtype == "q8_0":
        a = dequantize_q8_0(raw, n)
    else:
        raise MmwError("unknown dtype %r" % (dtype,))
    return a.reshape(shape)


# ---- re-layouts (SPEC.md section 6.4) ------------------------------------------------------------

def interleaved_to_blocks(w, n_heads, n_parts):
    """Rows h*(n*d) + j*d + i  ->  j*(G*d) + h*d + i  (per-head [q,k,v] -> [Q; K; V])."""
    rows, cols = w.shape
    d = rows // (n_heads * n_parts)
    if d * n_heads * n_parts != rows:
        raise MmwError("cannot split %d rows into %d heads x %d parts" % (rows, n_heads, n_parts))
    return np.ascontiguousarray(w.reshape(n_heads, n_parts, d, cols).transpose(1, 0, 2, 3).reshape(rows, cols))


def blocks_to_interleaved(w, n_heads, n_parts):
    """Inverse of interleaved_to_blocks."""
    rows, cols = w.shape
    d = rows // (n_heads * n_parts)
    return np.ascontiguousarray(w.reshape(n_parts, n_heads, d, cols).transpose(1, 0, 2, 3).reshape(rows, cols))


# ---- the tensor list of a config (mirror of the tensor table in src/arch/tensors.cpp) -------------

def hourglass_prefix(level):
    return "transformer.h" + ".hourglass" * level


def decoder_block_prefix(level, post, index):
    return "%s.%s.%d" % (hourglass_prefix(level), "post_layer" if post else "pre_layer", index)


def expected_tensors(config):
    """[(name, shape tuple, role)] in file order for a config dict (SPEC.md section 3)."""
    d, e, x = config["decoder"], config["encoder"], config.get("extensions", {})
    C, I, V = d["n_embd"], d["intermediate_size"], d["vocab_size"]
    out = []

    def add(name, shape, role):
        out.append((name, tuple(int(s) for s in shape), role))

    def block(p):
        add(p + ".norm_1.weight", (C,), "norm_weight")
        add(p + ".attn.attn.weight", (3 * C, C), "linear")
        add(p + ".attn.proj.weight", (C, C), "residual_out")
        add(p + ".norm_2.weight", (C,), "norm_weight")
        add(p + ".mlp.swiglu.w1.weight", (I, C), "linear")
        add(p + ".mlp.swiglu.w2.weight", (I, C), "linear")
        add(p + ".mlp.swiglu.w3.weight", (C, I), "residual_out")
        add(p + ".cross_attn.q_proj.weight", (C, C), "linear")
        add(p + ".cross_attn.kv_proj.weight", (2 * C, C), "linear")
        add(p + ".cross_attn.out_proj.weight", (C, C), "residual_out")
        add(p + ".norm_cross.weight", (C,), "norm_weight")

    levels = d["levels"]

    def level(l):
        lv = levels[l]
        hp = hourglass_prefix(l)
        for i in range(lv["n_pre"]):
            block(decoder_block_prefix(l, False, i))
        if l + 1 < len(levels):
            K = lv["shorten"]
            add(hp + ".downsample.proj.weight", (C, K * C), "linear")
            add(hp + ".downsample.proj.bias", (C,), "bias")
            add(hp + ".upsample.proj.weight", (K * C, C), "residual_out")
            add(hp + ".upsample.proj.bias", (K * C,), "bias")
            level(l + 1)
            for i in range(lv["n_post"]):
                block(decoder_block_prefix(l, True, i))

    add("lm_head.weight", (V, C), "lm_head")
    add("transformer.wte.weight", (V, C), "embedding")
    level(0)
    add("transformer.ln_f.weight", (C,), "norm_weight")

    W = e["width"]
    H = e["mlp_ratio"] * W
    P = ENCODER_PREFIX
    n_in = 3 + 6 * e["n_freqs"] + e["point_feats"]

    def ln(p):
        add(p + ".weight", (W,), "norm_weight")
        add(p + ".bias", (W,), "norm_bias")

    def mlp(p):
        add(p + ".mlp.c_fc.weight", (H, W), "linear")
        add(p + ".mlp.c_fc.bias", (H,), "bias")
        add(p + ".mlp.c_proj.weight", (W, H), "residual_out")
        add(p + ".mlp.c_proj.bias", (W,), "bias")

    add(P + ".query", (e["n_latents"] + 1, W), "latent_query")
    add(P + ".input_proj.weight", (W, n_in), "linear")
    add(P + ".input_proj.bias", (W,), "bias")
    xa = P + ".cross_attn"
    add(xa + ".attn.c_q.weight", (W, W), "linear")
    add(xa + ".attn.c_kv.weight", (2 * W, W), "linear")
    add(xa + ".attn.c_proj.weight", (W, W), "residual_out")
    add(xa + ".attn.c_proj.bias", (W,), "bias")
    ln(xa + ".ln_1")
    ln(xa + ".ln_2")
    mlp(xa)
    ln(xa + ".ln_3")
    for i in range(e["n_layers"]):
        b = "%s.self_attn.resblocks.%d" % (P, i)
        add(b + ".attn.c_qkv.weight", (3 * W, W), "linear")
        add(b + ".attn.c_proj.weight", (W, W), "residual_out")
        add(b + ".attn.c_proj.bias", (W,), "bias")
        ln(b + ".ln_1")
        mlp(b)
        ln(b + ".ln_2")
    ln(P + ".ln_post")
    D = e["cond_dim"]
    add("conditioner.cond_head_proj.weight", (D, W), "linear")
    add("conditioner.cond_head_proj.bias", (D,), "bias")
    add("conditioner.cond_proj.weight", (D, W), "linear")
    add("conditioner.cond_proj.bias", (D,), "bias")
    add("norm.weight", (C,), "norm_weight")
    add("norm.bias", (C,), "norm_bias")
    add("linear.weight", (C, D), "linear")
    add("linear.bias", (C,), "bias")
    if x.get("global_condition", False):
        add("global_condition.proj.weight", (C, C), "extension_out")
        add("global_condition.proj.bias", (C,), "extension_out_bias")
    if x.get("boundary_gru", False):
        G = x["gru_hidden"]
        add("boundary_gru.gru.weight_ih_l0", (3 * G, C), "gru_weight")
        add("boundary_gru.gru.weight_hh_l0", (3 * G, G), "gru_weight")
        add("boundary_gru.gru.bias_ih_l0", (3 * G,), "gru_bias")
        add("boundary_gru.gru.bias_hh_l0", (3 * G,), "gru_bias")
        add("boundary_gru.proj.weight", (C, G), "extension_out")
        add("boundary_gru.proj.bias", (C,), "extension_out_bias")
    return out


def default_config():
    """DeepMesh 0.5B (the defaults of include/meshmosaic/arch/config.h), extensions off."""
    return {
        "architecture": "meshmosaic-hourglass",
        "decoder": {
            "n_embd": 1280, "n_head": 10, "head_size": 128, "intermediate_size": 5120, "vocab_size": 4738,
            "levels": [{"n_pre": 4, "n_post": 4, "shorten": 3}, {"n_pre": 4, "n_post": 4, "shorten": 3},
                       {"n_pre": 5, "n_post": 0, "shorten": 0}],
            "rope_base": 10000.0, "rope_bf16": True, "norm_eps": 1e-05, "window": 9000, "slide": 4500,
        },
        "encoder": {
            "width": 768, "n_head": 12, "n_latents": 256, "n_layers": 8, "n_freqs": 8, "include_pi": False,
            "point_feats": 3, "input_features": 54, "mlp_ratio": 4, "norm_eps": 1e-05, "cond_dim": 1024,
            "n_points": 16384,
        },
        "extensions": {
            "global_condition": False, "boundary_gru": False, "gru_hidden": 0, "boundary_prefix": False,
            "max_boundary_faces": 512, "global_frame": "shape",
        },
        "vocab": {"n_patch": 64, "n_block": 512, "n_offset": 4096, "bos": 4736, "eos": 4737, "quant_levels": 512},
    }


# ---- writing -------------------------------------------------------------------------------------

def write_mmw(path, config, tensors, dtype="f32", provenance=None, alignment=ALIGNMENT):
    """Writes `tensors` (iterable of (name, array-like)) in the given order.

    Each array is stored as storage_dtype(dtype, shape); arrays are converted one at a time, so a
    caller can pass a generator to keep memory at one tensor. Writes "<path>.tmp" and renames it;
    on any error the temporary file is removed.
    """
    if dtype not in DTYPES:
        raise MmwError("unknown dtype %r (f32, f16, bf16, q8_0)" % (dtype,))
    tensors = list(tensors)
    index, offset = [], 0
    for name, arr in tensors:
        shape = [int(s) for s in np.shape(arr)]
        dt = storage_dtype(dtype, shape)
        size = tensor_bytes(dt, shape)
        index.append({"name": name, "dtype": dt, "shape": shape, "offset": offset, "size": size})
        offset = align_up(offset + size, alignment)
    data_size = offset
    header = {"format": "meshmosaic-weights", "config": config, "provenance": provenance or {}, "tensors": index}
    text = json.dumps(header, separators=(",", ":"), ensure_ascii=True).encode("utf-8")
    if len(text) > MAX_JSON_BYTES:
        raise MmwError("JSON header larger than 16 MiB")
    data_offset = align_up(FIXED_HEADER + len(text), alignment)
    tmp = path + ".tmp"
    try:
        with open(tmp, "wb") as f:
            f.write(MAGIC + struct.pack("<IIQQQ", VERSION, alignment, len(text), data_offset, data_size))
            f.write(text)
            f.write(b"\0" * (data_offset - FIXED_HEADER - len(text)))
            written = 0
            for (name, arr), entry in zip(tensors, index):
                raw = encode(np.asarray(arr), entry["dtype"])
                assert len(raw) == entry["size"], name
                f.write(raw)
                written += len(raw)
                pad = align_up(written, alignment) - written
                f.write(b"\0" * pad)
                written += pad
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


# ---- reading -------------------------------------------------------------------------------------

class MmwFile:
    """A .mmw file, memory-mapped. Checks the layout (magic, version, sizes, offsets); the C++
    loader additionally checks the config and the tensor set."""

    def __init__(self, path):
        self.path = path
        size = os.path.getsize(path)
        if size < FIXED_HEADER:
            raise MmwError("%s: file is %d bytes, smaller than the 40-byte header" % (path, size))
        self._map = np.memmap(path, dtype=np.uint8, mode="r")
        head = bytes(self._map[:FIXED_HEADER])
        if head[:8] != MAGIC:
            raise MmwError("%s: bad magic: not a .mmw model file" % path)
        version, alignment, json_size, data_offset, data_size = struct.unpack("<IIQQQ", head[8:])
        if version != VERSION:
            raise MmwError("%s: unsupported version %d" % (path, version))
        if alignment < 64 or alignment > 65536 or alignment & (alignment - 1):
            raise MmwError("%s: header.alignment %d" % (path, alignment))
        if not 2 <= json_size <= MAX_JSON_BYTES or FIXED_HEADER + json_size > size:
            raise MmwError("%s: header.json_size %d" % (path, json_size))
        if data_offset != align_up(FIXED_HEADER + json_size, alignment) or data_offset + data_size != size:
            raise MmwError("%s: header.data_offset/data_size do not match the file size %d" % (path, size))
        try:
            self.header = json.loads(bytes(self._map[FIXED_HEADER:FIXED_HEADER + json_size]).decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise MmwError("%s: JSON header: %s" % (path, e))
        if not isinstance(self.header, dict) or self.header.get("format") != "meshmosaic-weights":
            raise MmwError('%s: JSON header: "format" must be "meshmosaic-weights"' % path)
        self.version, self.alignment, self.data_offset = version, alignment, data_offset
        self.config = self.header["config"]
        self.provenance = self.header.get("provenance", {})
        self.tensors = self.header["tensors"]
        self._by_name = {}
        expected = 0
        for t in self.tensors:
            name = t["name"]
            if name in self._by_name:
                raise MmwError("%s: tensor '%s': appears twice" % (path, name))
            if t["dtype"] not in DTYPES:
                raise MmwError("%s: tensor '%s': unknown dtype %r" % (path, name, t["dtype"]))
            if t["size"] != tensor_bytes(t["dtype"], t["shape"]) or t["offset"] != expected or t["offset"] + t["size"] > data_size:
                raise MmwError("%s: tensor '%s': bad size or offset" % (path, name))
            expected = align_up(t["offset"] + t["size"], alignment)
            self._by_name[name] = t
        if expected != data_size:
            raise MmwError("%s: header.data_size %d, but the tensors end at %d" % (path, data_size, expected))

    def names(self):
        return [t["name"] for t in self.tensors]

    def info(self, name):
        return self._by_name[name]

    def raw(self, name):
        t = self._by_name[name]
        start = self.data_offset + t["offset"]
        return self._map[start:start + t["size"]]

    def array(self, name):
        """float32 ndarray (a copy for f16/bf16/q8_0, a read-only view of the mapping for f32)."""
        t = self._by_name[name]
        return decode(self.raw(name), t["dtype"], tuple(t["shape"]))
