#!/usr/bin/python3
"""Convert a DeepMesh checkpoint (pytorch_model.bin or .safetensors) to a .mmw model file.

    /usr/bin/python3 weights-format/convert_deepmesh.py pytorch_model.bin deepmesh-0.5b.mmw [--dtype f32|f16|bf16|q8_0]

Every size is inferred from the tensor shapes. The head counts cannot be (a (3C, C) matrix
looks the same for any number of heads) and default to DeepMesh's head sizes: decoder
head_size 128 (C / 128 heads), encoder head dim 64 (width / 64 heads); pass --n-head /
--encoder-heads for other models. The keys are checked strictly: missing and unexpected keys are
listed, every shape is checked, and the Michelangelo parts DeepMesh never runs (pre_kl, post_kl,
transformer.resblocks, geo_decoder, shape_projection) are expected and dropped. The fused
q/k/v matrices are re-laid into q|k|v blocks (weights-format/SPEC.md section 6.4). A checkpoint
that also holds MeshMosaic extension tensors (global_condition.*, boundary_gru.*) gets those
extensions switched on.

torch is used only to read .bin files (torch.load(..., weights_only=True)); .safetensors files
are parsed here with json + numpy.
"""

import argparse
import hashlib
import json
import os
import re
import struct
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mmw  # noqa: E402

CONVERTER_VERSION = 1
TOOL = "convert_deepmesh.py"
MAX_LISTED = 10

# Parts of the Michelangelo VAE inside DeepMesh's checkpoint that inference never uses.
UNUSED_PREFIXES = (
    "conditioner.point_encoder.model.shape_model.pre_kl.",
    "conditioner.point_encoder.model.shape_model.post_kl.",
    "conditioner.point_encoder.model.shape_model.transformer.resblocks.",
    "conditioner.point_encoder.model.shape_model.geo_decoder.",
    "conditioner.point_encoder.model.shape_projection",
)

EXIT_USAGE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 4


class ConvertError(Exception):
    def __init__(self, message, code=EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


def is_unused(key):
    return key.startswith(UNUSED_PREFIXES)


def listed(names):
    names = list(names)
    s = ", ".join(names[:MAX_LISTED])
    if len(names) > MAX_LISTED:
        s += ", ... (%d more)" % (len(names) - MAX_LISTED)
    return s


# ---- reading checkpoints ---------------------------------------------------------------------------

class Source:
    """One checkpoint tensor: its shape now, its float32 values on demand."""

    def __init__(self, shape, load):
        self.shape = tuple(int(s) for s in shape)
        self._load = load

    def values(self):
        a = np.asarray(self._load(), dtype=np.float32)
        if a.shape != self.shape:
            raise ConvertError("internal: tensor shape changed while reading", EXIT_INTERNAL)
        return a


def read_bin(path):
    try:
        import torch
    except ImportError as e:
        raise ConvertError("reading a .bin checkpoint needs torch (use /usr/bin/python3): %s" % e, EXIT_USAGE)
    try:
        sd = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types; report them in one line
        raise ConvertError("%s: cannot read as a PyTorch checkpoint: %s" % (path, str(e).splitlines()[0] if str(e) else type(e).__name__))
    # Accept the usual wrappers around a flat state_dict.
    for wrapper in ("state_dict", "module", "model"):
        if isinstance(sd, dict) and len(sd) == 1 and wrapper in sd and isinstance(sd[wrapper], dict):
            sd = sd[wrapper]
    if not isinstance(sd, dict):
        raise ConvertError("%s: expected a state_dict (a dict of tensors), got %s" % (path, type(sd).__name__))
    if sd and all(isinstance(k, str) and k.startswith("module.") for k in sd):
        sd = {k[len("module."):]: v for k, v in sd.items()}
    out = {}
    for k, v in sd.items():
        if not isinstance(k, str) or not torch.is_tensor(v):
            raise ConvertError("%s: entry %r is not a tensor" % (path, k))
        if not (v.is_floating_point()):
            raise ConvertError("%s: tensor '%s' has dtype %s, expected a floating-point type" % (path, k, v.dtype))
        out[k] = Source(v.shape, lambda v=v: v.detach().to(torch.float32).numpy())
    return out


SAFETENSORS_DTYPES = {"F32": ("<f4", 4), "F16": ("<f2", 2), "BF16": ("<u2", 2), "F64": ("<f8", 8)}


def read_safetensors(path):
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(8)
        if len(head) < 8:
            raise ConvertError("%s: too short for a safetensors file" % path)
        (n,) = struct.unpack("<Q", head)
        if n > 100_000_000 or 8 + n > size:
            raise ConvertError("%s: safetensors header size %d is invalid for a %d-byte file" % (path, n, size))
        try:
            header = json.loads(f.read(n).decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise ConvertError("%s: safetensors header is not valid JSON: %s" % (path, e))
    if not isinstance(header, dict):
        raise ConvertError("%s: safetensors header is not an object" % path)
    data = np.memmap(path, dtype=np.uint8, mode="r")
    base = 8 + n
    out = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        try:
            dt, shape, (begin, end) = info["dtype"], [int(s) for s in info["shape"]], info["data_offsets"]
        except (KeyError, TypeError, ValueError):
            raise ConvertError("%s: tensor '%s': malformed safetensors entry" % (path, name))
        if dt not in SAFETENSORS_DTYPES:
            raise ConvertError("%s: tensor '%s': unsupported dtype %s (F32, F16, BF16, F64)" % (path, name, dt))
        npdt, itemsize = SAFETENSORS_DTYPES[dt]
        numel = int(np.prod(shape, dtype=np.int64)) if shape else 1
        if not (isinstance(begin, int) and isinstance(end, int)) or begin < 0 or end - begin != numel * itemsize or base + end > size:
            raise ConvertError("%s: tensor '%s': data_offsets %s do not fit its shape or the file" % (path, name, [begin, end]))

        def load(begin=begin, end=end, npdt=npdt, dt=dt, shape=shape):
            raw = np.frombuffer(data[base + begin:base + end], dtype=npdt)
            if dt == "BF16":
                raw = mmw.bf16_bits_to_f32(raw)
            return raw.astype(np.float32).reshape(shape)

        out[name] = Source(shape, load)
    return out


def read_checkpoint(path):
    if not os.path.isfile(path):
        raise ConvertError("%s: no such file" % path)
    with open(path, "rb") as f:
        magic = f.read(8)
    if path.endswith(".safetensors"):
        return read_safetensors(path)
    if magic[:2] == b"PK" or path.endswith((".bin", ".pt", ".pth", ".ckpt")):
        return read_bin(path)
    raise ConvertError("%s: unknown checkpoint type (expected .bin / .pt or .safetensors)" % path, EXIT_USAGE)


# ---- inferring the config ---------------------------------------------------------------------------

def need(src, key):
    if key not in src:
        raise ConvertError("missing key '%s' (needed to infer the model's sizes)" % key)
    return src[key].shape


def count_indexed(keys, prefix):
    """max index + 1 of keys '<prefix>.<i>.*' (gaps then show up as missing keys)."""
    pat = re.compile(re.escape(prefix) + r"\.(\d+)\.")
    idx = [int(m.group(1)) for m in (pat.match(k) for k in keys) if m]
    return max(idx) + 1 if idx else 0


def infer_config(src, args):
    keys = list(src)
    cfg = mmw.default_config()
    d, e, x = cfg["decoder"], cfg["encoder"], cfg["extensions"]
    V, C = need(src, "transformer.wte.weight")
    d["vocab_size"], d["n_embd"] = V, C
    if V != 4738:
        raise ConvertError("transformer.wte.weight has %d rows; DeepMesh's token layout has 4738" % V)
    if args.n_head:
        d["n_head"] = args.n_head
    elif C % 128 == 0:
        d["n_head"] = C // 128
    else:
        raise ConvertError("n_embd %d is not a multiple of DeepMesh's head size 128: pass --n-head" % C, EXIT_USAGE)
    if C % d["n_head"] or (C // d["n_head"]) % 2:
        raise ConvertError("--n-head %d: n_embd %d cannot be split into %d heads of even size" % (d["n_head"], C, d["n_head"]),
                           EXIT_USAGE)
    d["head_size"] = C // d["n_head"]
    w1 = sorted(k for k in keys if k.endswith(".mlp.swiglu.w1.weight"))
    if not w1:
        raise ConvertError("no decoder block found (no key ending in .mlp.swiglu.w1.weight)")
    d["intermediate_size"] = src[w1[0]].shape[0]

    levels = []
    while True:
        hp = mmw.hourglass_prefix(len(levels))
        n_pre = count_indexed(keys, hp + ".pre_layer")
        n_post = count_indexed(keys, hp + ".post_layer")
        down = hp + ".downsample.proj.weight"
        if down in src:
            shape = src[down].shape
            if len(shape) != 2 or shape[1] % C:
                raise ConvertError("%s has shape %s, expected (%d, k*%d)" % (down, list(shape), C, C))
            levels.append({"n_pre": n_pre, "n_post": n_post, "shorten": shape[1] // C})
            if len(levels) > 8:
                raise ConvertError("more than 8 hourglass levels")
        else:
            levels.append({"n_pre": n_pre, "n_post": 0, "shorten": 0})
            break
    d["levels"] = levels
    if levels[-1]["n_pre"] == 0:
        raise ConvertError("the innermost hourglass level (%s) has no blocks" % mmw.hourglass_prefix(len(levels) - 1))
    d["window"], d["slide"] = args.window, args.slide
    d["rope_base"], d["norm_eps"] = args.rope_base, args.norm_eps

    P = mmw.ENCODER_PREFIX
    q_rows, W = need(src, P + ".query")
    e["width"], e["n_latents"] = W, q_rows - 1
    n_in = need(src, P + ".input_proj.weight")[1]
    e["point_feats"] = args.point_feats
    if (n_in - 3 - args.point_feats) % 6 or n_in - 3 - args.point_feats < 0:
        raise ConvertError("%s.input_proj.weight has %d inputs, not 3 + 6*n_freqs + %d" % (P, n_in, args.point_feats))
    e["n_freqs"] = (n_in - 3 - args.point_feats) // 6
    e["input_features"] = n_in
    fc = need(src, P + ".cross_attn.mlp.c_fc.weight")[0]
    if fc % W:
        raise ConvertError("%s.cross_attn.mlp.c_fc.weight has %d rows, not a multiple of the width %d" % (P, fc, W))
    e["mlp_ratio"] = fc // W
    e["n_layers"] = count_indexed(keys, P + ".self_attn.resblocks")
    e["n_head"] = args.encoder_heads or (W // 64 if W % 64 == 0 else 0)
    if not e["n_head"] or W % e["n_head"]:
        raise ConvertError("encoder width %d: pass --encoder-heads (DeepMesh's head dim is 64)" % W, EXIT_USAGE)
    e["cond_dim"] = need(src, "conditioner.cond_proj.weight")[0]
    e["n_points"] = args.n_points

    if "global_condition.proj.weight" in src:
        x["global_condition"] = True
    if "boundary_gru.gru.weight_hh_l0" in src:
        x["boundary_gru"] = True
        x["gru_hidden"] = src["boundary_gru.gru.weight_hh_l0"].shape[1]
    x["boundary_prefix"] = bool(args.boundary_prefix)
    x["global_frame"] = args.global_frame
    x["max_boundary_faces"] = args.max_boundary_faces

    total = 1
    for lv in levels[:-1]:
        total *= lv["shorten"]
    if d["window"] % total or d["slide"] % total or not 0 < d["slide"] <= d["window"]:
        raise ConvertError("--window %d / --slide %d must be multiples of %d with 0 < slide <= window"
                           % (d["window"], d["slide"], total), EXIT_USAGE)
    # DeepMesh decodes with x and z swapped (sample.py); models trained on our own frame do not.
    cfg["vocab"]["decode_swap_xz"] = True
    return cfg


# ---- conversion ------------------------------------------------------------------------------------

def relayout_rule(name, cfg):
    """(n_heads, n_parts) of the row permutation applied to `name`, or None."""
    if name.endswith(".attn.attn.weight"):
        return cfg["decoder"]["n_head"], 3
    if name.startswith(mmw.ENCODER_PREFIX) and name.endswith(".attn.c_qkv.weight"):
        return cfg["encoder"]["n_head"], 3
    if name == mmw.ENCODER_PREFIX + ".cross_attn.attn.c_kv.weight":
        return cfg["encoder"]["n_head"], 2
    return None


def check_keys(src, cfg, path):
    expected = mmw.expected_tensors(cfg)
    names = {n for n, _, _ in expected}
    missing = [n for n, _, _ in expected if n not in src]
    dropped = [k for k in src if k not in names and is_unused(k)]
    unexpected = sorted(k for k in src if k not in names and not is_unused(k))
    problems = []
    if missing:
        problems.append("%d missing key(s): %s" % (len(missing), listed(missing)))
    if unexpected:
        problems.append("%d unexpected key(s): %s" % (len(unexpected), listed(unexpected)))
    if problems:
        raise ConvertError("%s: %s" % (path, "; ".join(problems)))
    for name, shape, _ in expected:
        if src[name].shape != shape:
            raise ConvertError("%s: key '%s' has shape %s, the inferred config implies %s"
                               % (path, name, list(src[name].shape), list(shape)))
    return expected, dropped


class Converted:
    """An output tensor: shape now, re-laid values when the writer asks (one at a time)."""

    def __init__(self, source, rule):
        self.shape = source.shape
        self._source, self._rule = source, rule

    def __array__(self, dtype=None):
        a = self._source.values()
        if self._rule is not None:
            a = mmw.interleaved_to_blocks(a, *self._rule)
        return a if dtype is None else a.astype(dtype)


def sha256_of(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 24), b""):
            h.update(chunk)
    return h.hexdigest()


def convert(args):
    if args.dtype not in ("f32", "f16", "bf16", "q8_0"):
        raise ConvertError("--dtype must be f32, f16, bf16 or q8_0", EXIT_USAGE)
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise ConvertError("%s: output directory does not exist" % args.output, EXIT_USAGE)
    src = read_checkpoint(args.checkpoint)
    try:
        cfg = infer_config(src, args)
    except ConvertError as e:
        raise ConvertError("%s: %s" % (args.checkpoint, e), e.code)
    expected, dropped = check_keys(src, cfg, args.checkpoint)
    relaid = [n for n, _, _ in expected if relayout_rule(n, cfg)]
    provenance = {
        "source": os.path.basename(args.checkpoint),
        "source_bytes": os.path.getsize(args.checkpoint),
        "converter": "%s %d" % (TOOL, CONVERTER_VERSION),
        "dtype": args.dtype,
        "dropped_tensors": len(dropped),
        "dropped_parameters": int(sum(int(np.prod(src[k].shape)) for k in dropped)),
        "relayout": "q|k|v blocks (SPEC.md 6.4) for %d tensors" % len(relaid),
        "n_head": "--n-head" if args.n_head else "default head_size 128",
        "encoder_heads": "--encoder-heads" if args.encoder_heads else "default head dim 64",
    }
    if not args.no_hash:
        provenance["source_sha256"] = sha256_of(args.checkpoint)
    tensors = [(n, Converted(src[n], relayout_rule(n, cfg))) for n, _, _ in expected]
    mmw.write_mmw(args.output, cfg, tensors, dtype=args.dtype, provenance=provenance)
    n_params = sum(int(np.prod(s)) for _, s, _ in expected)
    if not args.quiet:
        levels = "/".join("%d+%d" % (lv["n_pre"], lv["n_post"]) for lv in cfg["decoder"]["levels"])
        print("%s: wrote %s: %d tensors, %d parameters (%s), levels %s, %d re-laid, %d unused dropped"
              % (TOOL, args.output, len(expected), n_params, args.dtype, levels, len(relaid), len(dropped)), file=sys.stderr)


def parse_args(argv):
    p = argparse.ArgumentParser(prog=TOOL, description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="pytorch_model.bin or .safetensors")
    p.add_argument("output", help="output .mmw file")
    p.add_argument("--dtype", default="f32", help="f32 (default) | f16 | bf16 | q8_0; 1-D tensors stay f32")
    p.add_argument("--n-head", type=int, default=0, help="decoder heads (default n_embd / 128)")
    p.add_argument("--encoder-heads", type=int, default=0, help="encoder heads (default width / 64)")
    p.add_argument("--window", type=int, default=9000, help="KV window (default 9000, DeepMesh's sample.py)")
    p.add_argument("--slide", type=int, default=4500, help="window slide (default 4500)")
    p.add_argument("--rope-base", type=float, default=10000.0)
    p.add_argument("--norm-eps", type=float, default=1e-5)
    p.add_argument("--point-feats", type=int, default=3, help="per-point features after xyz (3: normals)")
    p.add_argument("--n-points", type=int, default=16384)
    p.add_argument("--boundary-prefix", action="store_true", help="MeshMosaic: the model expects boundary tokens before BOS")
    p.add_argument("--global-frame", default="shape", choices=("shape", "patch"))
    p.add_argument("--max-boundary-faces", type=int, default=512)
    p.add_argument("--no-hash", action="store_true", help="do not record the checkpoint's SHA-256 in the provenance")
    p.add_argument("--quiet", "-q", action="store_true")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    try:
        convert(args)
    except ConvertError as e:
        print("%s: error: %s" % (TOOL, str(e).replace("\n", " ")), file=sys.stderr)
        return e.code
    except mmw.MmwError as e:
        print("%s: error: %s" % (TOOL, e), file=sys.stderr)
        return EXIT_INTERNAL
    except OSError as e:
        print("%s: error: %s" % (TOOL, e), file=sys.stderr)
        return EXIT_INTERNAL
    return 0


if __name__ == "__main__":
    sys.exit(main())
