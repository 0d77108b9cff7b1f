"""convert_deepmesh.py end to end: a tiny state_dict with DeepMesh's exact key structure is
saved as .bin (torch.save) and .safetensors (written by hand), converted, loaded by the C++
loader (meshmosaic-weights info --json / dump) and compared tensor by tensor after undoing the
documented re-layout. Also: key errors, extension keys, and the Python/C++ tensor lists in sync.

Run by ctest with MESHMOSAIC_BUILD_DIR and MESHMOSAIC_SOURCE_DIR set, or by hand:
    MESHMOSAIC_BUILD_DIR=build/rel /usr/bin/python3 tests/weights/convert_test.py
"""

import collections
import contextlib
import io
import json
import os
import struct
import subprocess
import sys
import tempfile

import numpy as np
import torch

SRC = os.environ.get("MESHMOSAIC_SOURCE_DIR", os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..")))
BUILD = os.environ.get("MESHMOSAIC_BUILD_DIR", os.path.join(SRC, "build", "rel"))
sys.path.insert(0, os.path.join(SRC, "weights-format"))
import convert_deepmesh  # noqa: E402
import mmw  # noqa: E402

TOOL = os.path.join(BUILD, "meshmosaic-weights")
CONVERTER = os.path.join(SRC, "weights-format", "convert_deepmesh.py")
KEYS_FILE = os.path.join(SRC, "tests", "data", "deepmesh-state-dict-keys.txt")
SM = "conditioner.point_encoder.model.shape_model"

FAILURES = []
CHECKS = [0]


def check(cond, what):
    CHECKS[0] += 1
    if not cond:
        FAILURES.append(what)
        print("FAIL:", what)


# ---- DeepMesh's state_dict structure, at any size ---------------------------------------------------

def deepmesh_shapes(C, I, V, levels, W, latents, enc_layers, n_in, mlp_ratio, cond_dim, dec_layers, embed_dim):
    """name -> shape in the order of DeepMesh's checkpoint (deepmesh-state-dict-keys.txt)."""
    s = collections.OrderedDict()
    H = mlp_ratio * W

    def block(p):
        s[p + ".norm_1.weight"] = (C,)
        s[p + ".attn.attn.weight"] = (3 * C, C)
        s[p + ".attn.proj.weight"] = (C, C)
        s[p + ".norm_2.weight"] = (C,)
        s[p + ".mlp.swiglu.w1.weight"] = (I, C)
        s[p + ".mlp.swiglu.w2.weight"] = (I, C)
        s[p + ".mlp.swiglu.w3.weight"] = (C, I)
        s[p + ".cross_attn.q_proj.weight"] = (C, C)
        s[p + ".cross_attn.kv_proj.weight"] = (2 * C, C)
        s[p + ".cross_attn.out_proj.weight"] = (C, C)
        s[p + ".norm_cross.weight"] = (C,)

    def level(l, prefix):
        n_pre, n_post, k = levels[l]
        for i in range(n_pre):
            block("%s.pre_layer.%d" % (prefix, i))
        if l + 1 < len(levels):
            s[prefix + ".downsample.proj.weight"] = (C, k * C)
            s[prefix + ".downsample.proj.bias"] = (C,)
            s[prefix + ".upsample.proj.weight"] = (k * C, C)
            s[prefix + ".upsample.proj.bias"] = (k * C,)
            level(l + 1, prefix + ".hourglass")
            for i in range(n_post):
                block("%s.post_layer.%d" % (prefix, i))

    def ln(p, w):
        s[p + ".weight"] = (w,)
        s[p + ".bias"] = (w,)

    def attn_block(p):  # ResidualAttentionBlock
        s[p + ".attn.c_qkv.weight"] = (3 * W, W)
        s[p + ".attn.c_proj.weight"] = (W, W)
        s[p + ".attn.c_proj.bias"] = (W,)
        ln(p + ".ln_1", W)
        s[p + ".mlp.c_fc.weight"] = (H, W)
        s[p + ".mlp.c_fc.bias"] = (H,)
        s[p + ".mlp.c_proj.weight"] = (W, H)
        s[p + ".mlp.c_proj.bias"] = (W,)
        ln(p + ".ln_2", W)

    def cross_block(p):  # ResidualCrossAttentionBlock
        s[p + ".attn.c_q.weight"] = (W, W)
        s[p + ".attn.c_kv.weight"] = (2 * W, W)
        s[p + ".attn.c_proj.weight"] = (W, W)
        s[p + ".attn.c_proj.bias"] = (W,)
        ln(p + ".ln_1", W)
        ln(p + ".ln_2", W)
        s[p + ".mlp.c_fc.weight"] = (H, W)
        s[p + ".mlp.c_fc.bias"] = (H,)
        s[p + ".mlp.c_proj.weight"] = (W, H)
        s[p + ".mlp.c_proj.bias"] = (W,)
        ln(p + ".ln_3", W)

    s["lm_head.weight"] = (V, C)
    s["transformer.wte.weight"] = (V, C)
    level(0, "transformer.h")
    s["transformer.ln_f.weight"] = (C,)
    s[SM + ".encoder.query"] = (latents + 1, W)
    s[SM + ".encoder.input_proj.weight"] = (W, n_in)
    s[SM + ".encoder.input_proj.bias"] = (W,)
    cross_block(SM + ".encoder.cross_attn")
    for i in range(enc_layers):
        attn_block("%s.encoder.self_attn.resblocks.%d" % (SM, i))
    ln(SM + ".encoder.ln_post", W)
    s[SM + ".pre_kl.weight"] = (2 * embed_dim, W)
    s[SM + ".pre_kl.bias"] = (2 * embed_dim,)
    s[SM + ".post_kl.weight"] = (W, embed_dim)
    s[SM + ".post_kl.bias"] = (W,)
    for i in range(dec_layers):
        attn_block("%s.transformer.resblocks.%d" % (SM, i))
    s[SM + ".geo_decoder.query_proj.weight"] = (W, n_in - 3)
    s[SM + ".geo_decoder.query_proj.bias"] = (W,)
    cross_block(SM + ".geo_decoder.cross_attn_decoder")
    ln(SM + ".geo_decoder.ln_post", W)
    s[SM + ".geo_decoder.output_proj.weight"] = (1, W)
    s[SM + ".geo_decoder.output_proj.bias"] = (1,)
    s["conditioner.point_encoder.model.shape_projection"] = (W, W)
    s["conditioner.cond_head_proj.weight"] = (cond_dim, W)
    s["conditioner.cond_head_proj.bias"] = (cond_dim,)
    s["conditioner.cond_proj.weight"] = (cond_dim, W)
    s["conditioner.cond_proj.bias"] = (cond_dim,)
    ln("norm", C)
    s["linear.weight"] = (C, cond_dim)
    s["linear.bias"] = (C,)
    return s


DEEPMESH = dict(C=1280, I=5120, V=4738, levels=[(4, 4, 3), (4, 4, 3), (5, 0, 0)], W=768, latents=256, enc_layers=8,
                n_in=54, mlp_ratio=4, cond_dim=1024, dec_layers=16, embed_dim=64)
# Tiny, with uneven block counts so that the level inference is exercised.
TINY = dict(C=16, I=40, V=4738, levels=[(2, 1, 3), (1, 2, 3), (3, 0, 0)], W=24, latents=16, enc_layers=2,
            n_in=54, mlp_ratio=4, cond_dim=20, dec_layers=2, embed_dim=8)
TINY_HEADS = ["--n-head", "2", "--encoder-heads", "2"]


def read_key_file():
    out = collections.OrderedDict()
    with open(KEYS_FILE) as f:
        for line in f:
            name, shape = line.strip().split(" ", 1)
            out[name] = tuple(json.loads(shape))
    return out


def random_state_dict(shapes, seed=0):
    g = torch.Generator().manual_seed(seed)
    return collections.OrderedDict((k, torch.randn(*s, generator=g)) for k, s in shapes.items())


def save_safetensors(path, sd, dtypes=None):
    """Hand-written safetensors: u64 header size, JSON, packed little-endian data."""
    dtypes = dtypes or {}
    header, blobs, offset = {"__metadata__": {"format": "pt"}}, [], 0
    for k, t in sd.items():
        dt = dtypes.get(k, "F32")
        a = t.numpy()
        if dt == "F32":
            raw = a.astype("<f4").tobytes()
        elif dt == "F16":
            raw = a.astype("<f2").tobytes()
        elif dt == "BF16":
            raw = t.to(torch.bfloat16).view(torch.int16).numpy().astype("<i2").tobytes()
        header[k] = {"dtype": dt, "shape": list(a.shape), "data_offsets": [offset, offset + len(raw)]}
        blobs.append(raw)
        offset += len(raw)
    text = json.dumps(header).encode()
    text += b" " * ((8 - len(text) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for b in blobs:
            f.write(b)


def run(cmd):
    return subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


class Completed:
    def __init__(self, returncode, stderr):
        self.returncode, self.stderr = returncode, stderr


def convert(ckpt, out, *extra, subprocess_run=False):
    """The converter's command line; in-process by default (torch is imported once)."""
    argv = [ckpt, out, "--no-hash", "-q"] + list(extra)
    if subprocess_run:
        return run([sys.executable, CONVERTER] + argv)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = convert_deepmesh.main(argv)
    return Completed(code, err.getvalue())


def load_cpp(path, tmp):
    """(info json, name -> float32 array) through the C++ loader."""
    info = run([TOOL, "info", "--json", path])
    if info.returncode != 0:
        raise RuntimeError("meshmosaic-weights info failed: " + info.stderr.strip())
    meta = json.loads(info.stdout)
    dump = os.path.join(tmp, "dump.f32")
    d = run([TOOL, "dump", path, "-o", dump])
    if d.returncode != 0:
        raise RuntimeError("meshmosaic-weights dump failed: " + d.stderr.strip())
    values = np.fromfile(dump, dtype="<f4")
    out, at = {}, 0
    for t in meta["tensors"]:
        n = int(np.prod(t["shape"])) if t["shape"] else 1
        out[t["name"]] = values[at:at + n].reshape(t["shape"])
        at += n
    check(at == values.size, "dump size matches the tensor table")
    return meta, out


def relayout_of(name, n_head, enc_heads):
    if name.endswith(".attn.attn.weight"):
        return n_head, 3
    if name.startswith(SM + ".encoder.") and name.endswith(".attn.c_qkv.weight"):
        return enc_heads, 3
    if name == SM + ".encoder.cross_attn.attn.c_kv.weight":
        return enc_heads, 2
    return None


def is_unused(name):
    return name.startswith((SM + ".pre_kl.", SM + ".post_kl.", SM + ".transformer.", SM + ".geo_decoder.",
                            "conditioner.point_encoder.model.shape_projection"))


# ---- tests -------------------------------------------------------------------------------------

def test_structure_matches_key_file():
    if not os.path.exists(KEYS_FILE):
        print("skip: %s not found" % KEYS_FILE)
        return
    ref = read_key_file()
    ours = deepmesh_shapes(**DEEPMESH)
    check(len(ref) == 558, "the key file lists 558 keys")
    check(list(ours.items()) == list(ref.items()), "generated DeepMesh structure equals the 558 keys, shapes and order")
    used = {k: v for k, v in ref.items() if not is_unused(k)}
    py = {n: s for n, s, _ in mmw.expected_tensors(mmw.default_config())}
    check(py == used, "mmw.expected_tensors(default_config()) equals DeepMesh's used keys")


def compare_converted(meta, got, sd, n_head, enc_heads, dtype, label):
    """Every tensor of the converted file against the checkpoint, re-layout undone."""
    src_used = [k for k in sd if not is_unused(k)]
    check(sorted(got) == sorted(src_used), "%s: tensor set = checkpoint keys minus the unused Michelangelo parts" % label)
    by_name = {t["name"]: t for t in meta["tensors"]}
    n_relaid = 0
    for k in src_used:
        if k not in got:
            continue
        a = got[k]
        rule = relayout_of(k, n_head, enc_heads)
        if rule:
            a = mmw.blocks_to_interleaved(a, *rule)
            n_relaid += 1
        ref = sd[k].float()
        stored = by_name[k]["dtype"]
        if stored == "f16":
            ref = ref.to(torch.float16).float()
        elif stored == "bf16":
            ref = ref.to(torch.bfloat16).float()
        ref = ref.numpy()
        if stored == "q8_0":
            ok = np.array_equal(a, mmw.decode(mmw.encode(ref, "q8_0"), "q8_0", ref.shape))
            ok = ok and np.abs(a - ref).max() <= np.abs(ref).max() / 127.0
        else:
            ok = np.array_equal(a, ref)
        check(ok, "%s: %s (%s) equals the checkpoint" % (label, k, stored))
        if len(a.shape) <= 1:
            check(stored == "f32", "%s: 1-D %s stays f32" % (label, k))
        elif dtype != "q8_0":
            check(stored == dtype, "%s: %s stored as %s" % (label, k, dtype))
    n_blocks = sum(p + q for p, q, _ in TINY["levels"])
    check(n_relaid == n_blocks + TINY["enc_layers"] + 1, "%s: %d tensors re-laid" % (label, n_relaid))


def test_convert_bin_and_safetensors(tmp):
    shapes = deepmesh_shapes(**TINY)
    sd = random_state_dict(shapes)
    ckpt = os.path.join(tmp, "pytorch_model.bin")
    torch.save(sd, ckpt)
    out = os.path.join(tmp, "tiny.mmw")
    r = convert(ckpt, out, *TINY_HEADS, subprocess_run=True)
    check(r.returncode == 0, "convert .bin: " + r.stderr.strip())
    if r.returncode != 0:
        return
    meta, got = load_cpp(out, tmp)
    cfg = meta["config"]
    check(cfg["decoder"]["levels"] == [{"n_pre": 2, "n_post": 1, "shorten": 3}, {"n_pre": 1, "n_post": 2, "shorten": 3},
                                       {"n_pre": 3, "n_post": 0, "shorten": 0}], "levels inferred: %s" % cfg["decoder"]["levels"])
    check((cfg["decoder"]["n_embd"], cfg["decoder"]["n_head"], cfg["decoder"]["head_size"], cfg["decoder"]["intermediate_size"])
          == (16, 2, 8, 40), "decoder sizes inferred")
    e = cfg["encoder"]
    check((e["width"], e["n_head"], e["n_latents"], e["n_layers"], e["n_freqs"], e["mlp_ratio"], e["cond_dim"])
          == (24, 2, 16, 2, 8, 4, 20), "encoder sizes inferred: %s" % e)
    x = cfg["extensions"]
    check(not x["global_condition"] and not x["boundary_gru"] and not x["boundary_prefix"], "DeepMesh: extensions off")
    check(meta["provenance"]["dropped_tensors"] == sum(1 for k in sd if is_unused(k)), "unused tensors dropped")
    compare_converted(meta, got, sd, 2, 2, "f32", "bin f32")

    # The re-layout, checked against the spec's index formula (not the reshape used above):
    # checkpoint row r -> head r // (3d), part (r % 3d) // d, dim r % d; .mmw row = part*C + head*d + dim.
    k = "transformer.h.hourglass.pre_layer.0.attn.attn.weight"
    W_src, W_out, d, C = sd[k].numpy(), got[k], 8, 16
    ok = all(np.array_equal(W_out[(r % (3 * d)) // d * C + (r // (3 * d)) * d + r % d], W_src[r]) for r in range(3 * C))
    check(ok, "attn.attn.weight rows follow SPEC.md 6.4")
    k = SM + ".encoder.cross_attn.attn.c_kv.weight"
    W_src, W_out, d, Wd = sd[k].numpy(), got[k], 12, 24
    ok = all(np.array_equal(W_out[(r % (2 * d)) // d * Wd + (r // (2 * d)) * d + r % d], W_src[r]) for r in range(2 * Wd))
    check(ok, "c_kv rows follow SPEC.md 6.4")

    # The Python reader sees what the C++ loader sees.
    f = mmw.MmwFile(out)
    check(all(np.array_equal(f.array(n), got[n]) for n in f.names()), "mmw.MmwFile agrees with the C++ dump")

    # Half precision and q8_0 from the same checkpoint.
    for dt in ("f16", "bf16", "q8_0"):
        out_dt = os.path.join(tmp, "tiny-%s.mmw" % dt)
        r = convert(ckpt, out_dt, "--dtype", dt, *TINY_HEADS)
        check(r.returncode == 0, "convert --dtype %s: %s" % (dt, r.stderr.strip()))
        if r.returncode == 0:
            meta_dt, got_dt = load_cpp(out_dt, tmp)
            compare_converted(meta_dt, got_dt, sd, 2, 2, dt, "bin " + dt)
            if dt == "q8_0":
                check(any(t["dtype"] == "q8_0" for t in meta_dt["tensors"]), "some tensors stored as q8_0")

    # The same checkpoint as .safetensors, with a few tensors stored in F16 / BF16.
    st_dtypes = {"transformer.wte.weight": "BF16", "lm_head.weight": "F16"}
    st = os.path.join(tmp, "model.safetensors")
    save_safetensors(st, sd, st_dtypes)
    out_st = os.path.join(tmp, "tiny-st.mmw")
    r = convert(st, out_st, *TINY_HEADS)
    check(r.returncode == 0, "convert .safetensors: " + r.stderr.strip())
    if r.returncode == 0:
        sd_st = collections.OrderedDict(sd)
        sd_st["transformer.wte.weight"] = sd["transformer.wte.weight"].to(torch.bfloat16).float()
        sd_st["lm_head.weight"] = sd["lm_head.weight"].to(torch.float16).float()
        meta_st, got_st = load_cpp(out_st, tmp)
        compare_converted(meta_st, got_st, sd_st, 2, 2, "f32", "safetensors")


def expect_error(tmp, sd, label, code, *needles, extra=()):
    ckpt = os.path.join(tmp, "bad.bin")
    torch.save(sd, ckpt)
    out = os.path.join(tmp, "bad.mmw")
    r = convert(ckpt, out, *(list(TINY_HEADS) + list(extra)))
    check(r.returncode == code, "%s: exit code %d, expected %d (%s)" % (label, r.returncode, code, r.stderr.strip()))
    line = r.stderr.strip()
    check(line.count("\n") == 0 and line.startswith("convert_deepmesh.py: error: "), "%s: one error line: %r" % (label, line))
    for n in needles:
        check(n in line, "%s: message names %r: %r" % (label, n, line))
    check(not os.path.exists(out) and not os.path.exists(out + ".tmp"), "%s: no output file" % label)


def test_key_errors(tmp):
    sd = random_state_dict(deepmesh_shapes(**TINY), seed=1)
    a = collections.OrderedDict(sd)
    del a["transformer.h.hourglass.post_layer.1.cross_attn.kv_proj.weight"]
    expect_error(tmp, a, "missing key", 2, "1 missing key(s): transformer.h.hourglass.post_layer.1.cross_attn.kv_proj.weight")
    b = collections.OrderedDict(sd)
    b["transformer.h.pre_layer.0.attn.bias"] = torch.zeros(48)
    b["foo.weight"] = torch.zeros(3)
    expect_error(tmp, b, "unexpected keys", 2, "2 unexpected key(s): foo.weight, transformer.h.pre_layer.0.attn.bias")
    c = collections.OrderedDict(sd)
    c["transformer.h.pre_layer.1.mlp.swiglu.w3.weight"] = torch.zeros(40, 16)
    expect_error(tmp, c, "wrong shape", 2, "transformer.h.pre_layer.1.mlp.swiglu.w3.weight", "has shape [40, 16]", "[16, 40]")
    d = collections.OrderedDict(sd)
    del d["conditioner.point_encoder.model.shape_model.encoder.query"]
    expect_error(tmp, d, "missing sizing key", 2, "missing key 'conditioner.point_encoder.model.shape_model.encoder.query'")
    e = collections.OrderedDict(sd)
    del e["transformer.h.pre_layer.0.norm_1.weight"]
    del e["transformer.h.hourglass.downsample.proj.bias"]
    expect_error(tmp, e, "two missing", 2, "2 missing key(s)", "transformer.h.pre_layer.0.norm_1.weight",
                 "transformer.h.hourglass.downsample.proj.bias")
    expect_error(tmp, sd, "bad heads", 1, "--n-head", extra=["--n-head", "3"])
    expect_error(tmp, sd, "bad window", 1, "--window", extra=["--window", "100"])
    # Unused Michelangelo keys are optional: a checkpoint without them converts.
    stripped = collections.OrderedDict((k, v) for k, v in sd.items() if not is_unused(k))
    ckpt = os.path.join(tmp, "stripped.bin")
    torch.save(stripped, ckpt)
    r = convert(ckpt, os.path.join(tmp, "stripped.mmw"), *TINY_HEADS)
    check(r.returncode == 0, "stripped checkpoint converts: " + r.stderr.strip())
    # Not a checkpoint at all.
    junk = os.path.join(tmp, "junk.bin")
    with open(junk, "wb") as f:
        f.write(b"PK\x03\x04 not really a zip")
    r = convert(junk, os.path.join(tmp, "junk.mmw"))
    check(r.returncode == 2 and "cannot read" in r.stderr, "junk .bin rejected: " + r.stderr.strip())
    bad_st = os.path.join(tmp, "bad.safetensors")
    with open(bad_st, "wb") as f:
        f.write(struct.pack("<Q", 1 << 40) + b"{}")
    r = convert(bad_st, os.path.join(tmp, "bad-st.mmw"))
    check(r.returncode == 2 and "header size" in r.stderr, "bad safetensors rejected: " + r.stderr.strip())


def test_extension_keys(tmp):
    sd = random_state_dict(deepmesh_shapes(**TINY), seed=2)
    g = torch.Generator().manual_seed(5)
    H, C = 6, 16
    ext = {"global_condition.proj.weight": (C, C), "global_condition.proj.bias": (C,),
           "boundary_gru.gru.weight_ih_l0": (3 * H, C), "boundary_gru.gru.weight_hh_l0": (3 * H, H),
           "boundary_gru.gru.bias_ih_l0": (3 * H,), "boundary_gru.gru.bias_hh_l0": (3 * H,),
           "boundary_gru.proj.weight": (C, H), "boundary_gru.proj.bias": (C,)}
    for k, s in ext.items():
        sd[k] = torch.randn(*s, generator=g)
    ckpt = os.path.join(tmp, "mosaic.bin")
    torch.save(sd, ckpt)
    out = os.path.join(tmp, "mosaic.mmw")
    r = convert(ckpt, out, "--boundary-prefix", "--global-frame", "patch", *TINY_HEADS)
    check(r.returncode == 0, "convert with extension keys: " + r.stderr.strip())
    if r.returncode != 0:
        return
    meta, got = load_cpp(out, tmp)
    x = meta["config"]["extensions"]
    check(x["global_condition"] and x["boundary_gru"] and x["gru_hidden"] == H and x["boundary_prefix"]
          and x["global_frame"] == "patch", "extensions inferred from keys: %s" % x)
    for k in ext:
        check(np.array_equal(got[k], sd[k].numpy()), "extension tensor %s copied unchanged" % k)
    # A partial GRU is an error listing what is missing.
    del sd["boundary_gru.proj.bias"]
    expect_error(tmp, sd, "partial gru", 2, "missing key(s): boundary_gru.proj.bias")


def test_python_and_cpp_tensor_lists_agree(tmp):
    for preset, ext in (("tiny", "none"), ("tiny", "gru,global,prefix"), ("small", "gru")):
        out = os.path.join(tmp, "r.mmw")
        r = run([TOOL, "random", "--preset", preset, "--extensions", ext, "-q", out])
        check(r.returncode == 0, "random %s: %s" % (preset, r.stderr.strip()))
        meta = json.loads(run([TOOL, "info", "--json", out]).stdout)
        cpp = [(t["name"], tuple(t["shape"]), t["role"]) for t in meta["tensors"]]
        py = mmw.expected_tensors(meta["config"])
        check(cpp == py, "%s/%s: mmw.expected_tensors == C++ expected_tensors (names, shapes, roles, order)" % (preset, ext))
        f = mmw.MmwFile(out)
        _, got = load_cpp(out, tmp)
        check(all(np.array_equal(f.array(n), got[n]) for n in f.names()), "%s: mmw reads C++-written files" % preset)
    # A file written by mmw.write_mmw in every dtype is accepted by the C++ loader with the same values.
    cfg = json.loads(run([TOOL, "info", "--json", out]).stdout)["config"]
    rng = np.random.default_rng(0)
    arrays = [(n, rng.standard_normal(s).astype(np.float32)) for n, s, _ in mmw.expected_tensors(cfg)]
    for dt in ("f32", "f16", "bf16", "q8_0"):
        p = os.path.join(tmp, "py-%s.mmw" % dt)
        mmw.write_mmw(p, cfg, arrays, dtype=dt, provenance={"writer": "convert_test"})
        meta, got = load_cpp(p, tmp)
        ok = all(np.array_equal(got[n], mmw.decode(mmw.encode(a, mmw.storage_dtype(dt, a.shape)), mmw.storage_dtype(dt, a.shape), a.shape))
                 for n, a in arrays)
        check(ok, "mmw.write_mmw %s: C++ values equal Python's decode" % dt)
        bf = [a for n, a in arrays if a.ndim == 2][0]
        if dt == "bf16":
            check(np.array_equal(mmw.bf16_bits_to_f32(mmw.f32_to_bf16_bits(bf)), torch.from_numpy(bf).to(torch.bfloat16).float().numpy()),
                  "mmw bf16 rounding equals torch's")


def main():
    if not os.path.exists(TOOL):
        print("FAIL: %s not built" % TOOL)
        return 1
    with tempfile.TemporaryDirectory(prefix="mmw_convert_") as tmp:
        test_structure_matches_key_file()
        test_convert_bin_and_safetensors(tmp)
        test_key_errors(tmp)
        test_extension_keys(tmp)
        test_python_and_cpp_tensor_lists_agree(tmp)
    print("convert_test: %d checks, %d failed" % (CHECKS[0], len(FAILURES)))
    return 1 if FAILURES else 0


if __name__ == "__main__":
    sys.exit(main())
