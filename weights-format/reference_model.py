#!/usr/bin/python3
"""Plain PyTorch float32 reference of the DeepMesh model, written from the specification only
(shared/spec/deepmesh-model.md §2-§5, deepmesh-tokenizer-encoder.md part B).

It takes a dict of tensors under DeepMesh's checkpoint key names and in the checkpoint's own
layouts (head-interleaved q/k/v of lit-gpt and Michelangelo), and computes, with no cache:

  * encode_points(sd, cfg, points)       -> encoder output (n_latents + 1, width) (ln_post)
  * project_condition(sd, cfg, latents)  -> condition (n_latents + 1, n_embd)
  * forward(sd, cfg, tokens, cond, offset) -> logits (T, vocab) of a full forward (§2.4) with
    RoPE position offsets offset, offset / 3, offset / 9 ... at the levels
  * window_start(p, window, slide)       -> the window start s(p) of the sliding schedule (§5.4)

and the MeshMosaic extensions (shared/spec/meshmosaic.md §3), as the config switches them on:

  * global_condition(sd, cfg, points)    -> (n_latents + 1, n_embd): encoder + projections, then
    the Linear C->C global_condition.proj
  * boundary_gru_token(sd, cfg, tokens)  -> (1, n_embd): wte embeddings through torch.nn.GRU
    loaded with the file's weights (PyTorch's own equations), final hidden state through
    boundary_gru.proj; no boundary = one EOS
  * patch_condition(sd, cfg, local, global, boundary) -> the context (local, global, GRU)
  * patch_prompt(cfg, boundary)          -> boundary prefix (cut to fit the window) + BOS

so that the logits after token p of an incremental decoder equal
forward(sd, cfg, tokens[s(p):p + 1], cond, s(p))[-1].

load_mmw(path) reads a .mmw file and undoes the three q/k/v re-layouts of
weights-format/SPEC.md §6.4, giving back checkpoint layouts.

Command line:
  reference_model.py bench --model M.mmw [--tokens 4501] [--threads 2] [--repeats 1]
      times one full forward over a window of random tokens (the engine's prefill counterpart).
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch
import torch.nn.functional as F

ENCODER_PREFIX = "conditioner.point_encoder.model.shape_model.encoder"


# ---- configuration -----------------------------------------------------------------------------

class Config:
    """The fields of the .mmw "config" object this reference needs."""

    def __init__(self, cfg):
        d, e = cfg["decoder"], cfg["encoder"]
        self.n_embd = int(d["n_embd"])
        self.n_head = int(d["n_head"])
        self.head_size = int(d["head_size"])
        self.intermediate_size = int(d["intermediate_size"])
        self.vocab_size = int(d["vocab_size"])
        # (n_pre, n_post, shorten) per level, outer to inner
        self.levels = [(int(l["n_pre"]), int(l["n_post"]), int(l["shorten"])) for l in d["levels"]]
        self.rope_base = float(d["rope_base"])
        self.rope_bf16 = bool(d["rope_bf16"])
        self.norm_eps = float(d["norm_eps"])
        self.window = int(d["window"])
        self.slide = int(d["slide"])
        self.enc_width = int(e["width"])
        self.enc_heads = int(e["n_head"])
        self.n_latents = int(e["n_latents"])
        self.enc_layers = int(e["n_layers"])
        self.n_freqs = int(e["n_freqs"])
        self.include_pi = bool(e["include_pi"])
        self.point_feats = int(e["point_feats"])
        self.enc_eps = float(e["norm_eps"])
        x = cfg.get("extensions", {})
        self.global_condition = bool(x.get("global_condition", False))
        self.boundary_gru = bool(x.get("boundary_gru", False))
        self.gru_hidden = int(x.get("gru_hidden", 0))
        self.boundary_prefix = bool(x.get("boundary_prefix", False))
        v = cfg["vocab"]
        self.bos, self.eos = int(v["bos"]), int(v["eos"])
        # P* (a patch token that starts a fan): after P, B and O
        self.fan_begin = int(v["n_patch"]) + int(v["n_block"]) + int(v["n_offset"])
        self.fan_end = self.fan_begin + int(v["n_patch"])


def window_start(p, window, slide):
    """Level-0 window start for the token at position p: 0 in the first window, then the window
    slides by `slide` each time p reaches window + k * slide (deepmesh-model.md §5.4; for
    9000 / 4500 this is 4500 * (p // 4500 - 1))."""
    if p < window:
        return 0
    return slide * ((p - window) // slide + 1)


def hourglass_prefix(level):
    return "transformer.h" + ".hourglass" * level


# ---- decoder (deepmesh-model.md §2, §3) -----------------------------------------------------------

def rms_norm(x, w, eps):
    return x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + eps) * w


def rope_cos_sin(positions, head_size, base, bf16):
    """cos/sin (T, head_size / 2) for integer positions. theta_i = 1 / base^(2i / head_size)
    evaluated in float64 and rounded to float32; the angle position * theta in float32 as
    DeepMesh builds its table; cos/sin evaluated in float64 and rounded to float32, then to
    bfloat16 when the model does (§3.2)."""
    i = torch.arange(head_size // 2, dtype=torch.float64)
    theta = (1.0 / (base ** (2.0 * i / head_size))).float()
    angle = positions.float()[:, None] * theta[None, :]
    cos = torch.cos(angle.double()).float()
    sin = torch.sin(angle.double()).float()
    if bf16:
        cos = cos.bfloat16().float()
        sin = sin.bfloat16().float()
    return cos, sin


def apply_rope(x, cos, sin):
    """GPT-NeoX rotate-halves RoPE. x (T, H, D); cos/sin (T, D/2)."""
    half = x.shape[-1] // 2
    x1, x2 = x[..., :half], x[..., half:]
    c, s = cos[:, None, :], sin[:, None, :]
    return torch.cat([x1 * c - x2 * s, x1 * s + x2 * c], dim=-1)


def attention(q, k, v, causal):
    """q (Tq, H, D), k/v (Tk, H, D) -> (Tq, H * D). Softmax(q k^T / sqrt(D)) v; the causal mask
    is aligned bottom-right (the last query sees every key)."""
    tq, h, d = q.shape
    tk = k.shape[0]
    scores = torch.einsum("qhd,khd->hqk", q, k) / math.sqrt(d)
    if causal:
        mask = torch.ones(tq, tk, dtype=torch.bool).triu(1 + tk - tq)
        scores = scores.masked_fill(mask[None], float("-inf"))
    p = torch.softmax(scores, dim=-1)
    return torch.einsum("hqk,khd->qhd", p, v).reshape(tq, h * d)


def block(sd, cfg, prefix, x, cond, positions):
    """One decoder block (§3): self-attention, cross-attention, SwiGLU, each pre-norm residual."""
    C, H, D = cfg.n_embd, cfg.n_head, cfg.head_size
    T = x.shape[0]
    a = rms_norm(x, sd[prefix + ".norm_1.weight"], cfg.norm_eps)
    qkv = a @ sd[prefix + ".attn.attn.weight"].T                    # (T, 3C), lit-gpt layout
    qkv = qkv.view(T, H, 3, D)                                       # per head [q, k, v]
    q, k, v = qkv[:, :, 0], qkv[:, :, 1], qkv[:, :, 2]
    cos, sin = rope_cos_sin(positions, D, cfg.rope_base, cfg.rope_bf16)
    q, k = apply_rope(q, cos, sin), apply_rope(k, cos, sin)
    x = x + attention(q, k, v, causal=True) @ sd[prefix + ".attn.proj.weight"].T

    a = rms_norm(x, sd[prefix + ".norm_cross.weight"], cfg.norm_eps)
    cq = (a @ sd[prefix + ".cross_attn.q_proj.weight"].T).view(T, H, D)
    kv = cond @ sd[prefix + ".cross_attn.kv_proj.weight"].T         # (n_ctx, 2C): K then V
    ck = kv[:, :C].reshape(-1, H, D)
    cv = kv[:, C:].reshape(-1, H, D)
    x = x + attention(cq, ck, cv, causal=False) @ sd[prefix + ".cross_attn.out_proj.weight"].T

    a = rms_norm(x, sd[prefix + ".norm_2.weight"], cfg.norm_eps)
    g = a @ sd[prefix + ".mlp.swiglu.w1.weight"].T
    u = a @ sd[prefix + ".mlp.swiglu.w2.weight"].T
    return x + (F.silu(g) * u) @ sd[prefix + ".mlp.swiglu.w3.weight"].T


def level_forward(sd, cfg, level, h, cond, pos0):
    """One hourglass level on h (T, C) with RoPE positions pos0 + t, exactly §2.4."""
    n_pre, n_post, k = cfg.levels[level]
    prefix = hourglass_prefix(level)
    T = h.shape[0]
    positions = torch.arange(T, dtype=torch.int64) + pos0
    for i in range(n_pre):
        h = block(sd, cfg, f"{prefix}.pre_layer.{i}", h, cond, positions)
    if k == 0:
        return h
    # 1. pad at the end to a multiple of k (the pad value never reaches the down-sampler)
    tp = -(-T // k) * k
    padded = torch.cat([h, torch.full((tp - T, h.shape[1]), 2.0)], dim=0)
    # 2. residual; 3. shift right by k - 1
    residual = padded
    shifted = torch.cat([torch.zeros(k - 1, h.shape[1]), padded[: tp - (k - 1)]], dim=0)
    # 4. group k consecutive vectors (element s -> features s*C ...) and down-sample
    groups = shifted.reshape(tp // k, k * h.shape[1])
    inner = groups @ sd[prefix + ".downsample.proj.weight"].T + sd[prefix + ".downsample.proj.bias"]
    # 5. inner level, level-local positions
    inner = level_forward(sd, cfg, level + 1, inner, cond, pos0 // k)
    # 6. up-sample: chunk s of inner token j -> position k*j + s
    up = inner @ sd[prefix + ".upsample.proj.weight"].T + sd[prefix + ".upsample.proj.bias"]
    up = up.reshape(tp, h.shape[1])
    # 7. residual, truncate, post-blocks
    h = (up + residual)[:T]
    for i in range(n_post):
        h = block(sd, cfg, f"{prefix}.post_layer.{i}", h, cond, positions)
    return h


@torch.no_grad()
def forward(sd, cfg, tokens, cond, offset=0):
    """Full uncached forward: logits (T, vocab) for `tokens` (1-D int64), level-0 RoPE offset."""
    assert offset % math.prod(k for _, _, k in cfg.levels if k > 0) == 0
    x = sd["transformer.wte.weight"][tokens]
    x = level_forward(sd, cfg, 0, x, cond, offset)
    x = rms_norm(x, sd["transformer.ln_f.weight"], cfg.norm_eps)
    return x @ sd["lm_head.weight"].T


# ---- encoder (deepmesh-tokenizer-encoder.md part B) -------------------------------------------------

def layer_norm(x, sd, name, eps):
    return F.layer_norm(x, (x.shape[-1],), sd[name + ".weight"], sd[name + ".bias"], eps)


def linear(x, sd, name, bias=True):
    y = x @ sd[name + ".weight"].T
    return y + sd[name + ".bias"] if bias else y


def michelangelo_attention(q, k, v, heads):
    """q (Tq, H*d), k/v (Tk, H*d) head-major; q and k each scaled by 1/sqrt(sqrt(d)) (B.4)."""
    tq, tk = q.shape[0], k.shape[0]
    d = q.shape[1] // heads
    s = 1.0 / math.sqrt(math.sqrt(d))
    q = q.view(tq, heads, d) * s
    k = k.view(tk, heads, d) * s
    w = torch.softmax(torch.einsum("qhd,khd->hqk", q, k).float(), dim=-1)
    return torch.einsum("hqk,khd->qhd", w, v.view(tk, heads, d)).reshape(tq, heads * d)


def mlp(x, sd, name):
    return linear(F.gelu(linear(x, sd, name + ".c_fc")), sd, name + ".c_proj")


@torch.no_grad()
def encode_points(sd, cfg, points):
    """points (N, 3 + point_feats) float32 -> encoder output (n_latents + 1, width)."""
    E, W, H, eps = ENCODER_PREFIX, cfg.enc_width, cfg.enc_heads, cfg.enc_eps
    d = W // H
    xyz, feats = points[:, :3], points[:, 3:]
    freqs = 2.0 ** torch.arange(cfg.n_freqs, dtype=torch.float32)
    if cfg.include_pi:
        freqs = freqs * math.pi
    ang = (xyz[..., None] * freqs).reshape(points.shape[0], -1)     # index c * n_freqs + k
    feat = torch.cat([xyz, torch.sin(ang), torch.cos(ang), feats], dim=-1)
    data = linear(feat, sd, E + ".input_proj")
    x = sd[E + ".query"]

    X = E + ".cross_attn"
    q = linear(layer_norm(x, sd, X + ".ln_1", eps), sd, X + ".attn.c_q", bias=False)
    kv = linear(layer_norm(data, sd, X + ".ln_2", eps), sd, X + ".attn.c_kv", bias=False)
    kv = kv.view(-1, H, 2 * d)                                       # per head [k, v]
    k, v = kv[..., :d].reshape(-1, W), kv[..., d:].reshape(-1, W)
    x = x + linear(michelangelo_attention(q, k, v, H), sd, X + ".attn.c_proj")
    x = x + mlp(layer_norm(x, sd, X + ".ln_3", eps), sd, X + ".mlp")

    for i in range(cfg.enc_layers):
        B = f"{E}.self_attn.resblocks.{i}"
        qkv = linear(layer_norm(x, sd, B + ".ln_1", eps), sd, B + ".attn.c_qkv", bias=False)
        qkv = qkv.view(-1, H, 3 * d)                                 # per head [q, k, v]
        q, k, v = (qkv[..., j * d:(j + 1) * d].reshape(-1, W) for j in range(3))
        x = x + linear(michelangelo_attention(q, k, v, H), sd, B + ".attn.c_proj")
        x = x + mlp(layer_norm(x, sd, B + ".ln_2", eps), sd, B + ".mlp")
    return layer_norm(x, sd, E + ".ln_post", eps)


@torch.no_grad()
def project_condition(sd, cfg, latents):
    """Encoder output (n_latents + 1, W) -> cross-attention condition (n_latents + 1, C) (B.5)."""
    head = linear(latents[:1], sd, "conditioner.cond_head_proj")
    rest = linear(latents[1:], sd, "conditioner.cond_proj")
    c = linear(torch.cat([head, rest], dim=0), sd, "linear")
    return layer_norm(c, sd, "norm", 1e-5)


# ---- MeshMosaic extensions (meshmosaic.md §3) ----------------------------------------------------

@torch.no_grad()
def global_condition(sd, cfg, points):
    """Global cloud -> (n_latents + 1, C): the same encoder and projections, then Linear C->C."""
    c = project_condition(sd, cfg, encode_points(sd, cfg, points))
    return linear(c, sd, "global_condition.proj")


@torch.no_grad()
def boundary_gru_token(sd, cfg, tokens):
    """Boundary tokens -> (1, C). torch.nn.GRU with the file's weights, h0 = 0."""
    ids = list(tokens) if len(tokens) > 0 else [cfg.eos]
    gru = torch.nn.GRU(cfg.n_embd, cfg.gru_hidden, num_layers=1)
    gru.load_state_dict({k: sd["boundary_gru.gru." + k] for k in
                         ("weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0")})
    x = sd["transformer.wte.weight"][torch.tensor(ids, dtype=torch.int64)]     # (T, C)
    _, h_n = gru(x[:, None, :])                                                 # (1, 1, H)
    return linear(h_n[0], sd, "boundary_gru.proj")


@torch.no_grad()
def patch_condition(sd, cfg, local_points, global_points=None, boundary=()):
    """Cross-attention context: local 257, then global 257, then the GRU token, as switched on."""
    parts = [project_condition(sd, cfg, encode_points(sd, cfg, local_points))]
    if cfg.global_condition:
        parts.append(global_condition(sd, cfg, global_points))
    if cfg.boundary_gru:
        parts.append(boundary_gru_token(sd, cfg, boundary))
    return torch.cat(parts, dim=0)


def patch_prompt(cfg, boundary):
    """[boundary..., BOS] with the prefix on, else [BOS]. A boundary longer than window - 1 is cut
    from the front at the first fan start (P*) that leaves at most window - 1 tokens; None when
    there is no such fan start."""
    boundary = list(boundary) if cfg.boundary_prefix else []
    room = cfg.window - 1
    if len(boundary) > room:
        starts = [i for i in range(len(boundary) - room, len(boundary))
                  if cfg.fan_begin <= boundary[i] < cfg.fan_end]
        if not starts:
            return None
        boundary = boundary[starts[0]:]
    return boundary + [cfg.bos]


# ---- .mmw input -------------------------------------------------------------------------------------

def from_mmw_layout(name, w, cfg):
    """Undo weights-format/SPEC.md §6.4: n blocks of (G heads x d) rows back to per-head
    interleaving (row h*(n*d) + j*d + i)."""
    def interleave(t, g, n, d):
        return t.reshape(n, g, d, t.shape[-1]).permute(1, 0, 2, 3).reshape(g * n * d, t.shape[-1])

    if name.endswith(".attn.attn.weight"):
        return interleave(w, cfg.n_head, 3, cfg.head_size)
    if name.startswith(ENCODER_PREFIX) and name.endswith(".attn.c_qkv.weight"):
        return interleave(w, cfg.enc_heads, 3, cfg.enc_width // cfg.enc_heads)
    if name == ENCODER_PREFIX + ".cross_attn.attn.c_kv.weight":
        return interleave(w, cfg.enc_heads, 2, cfg.enc_width // cfg.enc_heads)
    return w


def read_mmw_tensors(path, weights_tool=None):
    """(config dict, {name: float32 ndarray}) of a .mmw file, read through the weights module's
    own tool (`meshmosaic-weights info --json` for the index, `dump` for the values as f32)."""
    tool = weights_tool or os.path.join(os.environ.get("MESHMOSAIC_BUILD_DIR", "."), "meshmosaic-weights")
    info = json.loads(subprocess.run([tool, "info", "--json", path], check=True, capture_output=True).stdout)
    with tempfile.TemporaryDirectory() as tmp:
        raw = os.path.join(tmp, "values.f32")
        subprocess.run([tool, "dump", path, "-o", raw], check=True, capture_output=True)
        values = np.fromfile(raw, dtype="<f4")
    tensors, at = {}, 0
    for t in info["tensors"]:
        n = int(np.prod(t["shape"], dtype=np.int64))
        tensors[t["name"]] = values[at:at + n].reshape(t["shape"])
        at += n
    assert at == values.size, "dump size does not match the tensor index"
    return info["config"], tensors


def load_mmw(path, weights_tool=None):
    """(state dict in checkpoint layouts, Config, raw config dict) from a .mmw file."""
    config, tensors = read_mmw_tensors(path, weights_tool)
    cfg = Config(config)
    sd = {}
    for name, array in tensors.items():
        t = torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32))
        sd[name] = from_mmw_layout(name, t, cfg).contiguous()
    return sd, cfg, config


# ---- command line ---------------------------------------------------------------------------------

def bench(args):
    torch.set_num_threads(args.threads)
    sd, cfg, _ = load_mmw(args.model, args.weights_tool)
    g = torch.Generator().manual_seed(1)
    tokens = torch.randint(0, cfg.vocab_size, (args.tokens,), generator=g)
    cond = torch.randn(cfg.n_latents + 1, cfg.n_embd, generator=g)
    best = float("inf")
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        logits = forward(sd, cfg, tokens, cond, offset=0)
        best = min(best, time.perf_counter() - t0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {args.tokens} tokens: "
          f"full forward {best:.3f} s = {args.tokens / best:.1f} tokens/s (logits {tuple(logits.shape)})")


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("bench", help="time one full forward over a window")
    b.add_argument("--model", required=True)
    b.add_argument("--tokens", type=int, default=4501)
    b.add_argument("--threads", type=int, default=2)
    b.add_argument("--repeats", type=int, default=1)
    b.add_argument("--weights-tool", default=None, help="path of meshmosaic-weights (default $MESHMOSAIC_BUILD_DIR/...)")
    args = ap.parse_args(argv)
    if args.cmd == "bench":
        bench(args)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
