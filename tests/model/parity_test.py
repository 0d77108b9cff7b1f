#!/usr/bin/python3
"""Parity of the C++ engine (meshmosaic-probe) with the plain PyTorch reference
(weights-format/reference_model.py, written from the spec) on tiny random models:
encoder output, condition, and the incremental logits after every token along a sequence that
crosses several window slides (window 90 / slide 45), each compared with the last logits of a
full uncached forward over [s(p) .. p] (deepmesh-model.md §5.4).

MeshMosaic models (meshmosaic.md §3: global condition, boundary GRU via torch.nn.GRU, boundary
prefix): the whole cross-attention context and the logits along prefix + sequence, with a prefix
that crosses a window slide, a prefix cut to fit the window, and the GRU's EOS placeholder.

Tolerance: for each compared tensor (or logits row) max|engine - reference| / max(1, max|reference|)
must stay below 1e-5 (encoder, condition) and 2e-5 (logits); the script prints the worst
absolute and relative errors it saw.
"""

import os
import subprocess
import sys
import tempfile

import numpy as np
import torch

import reference_model as ref

BUILD = os.environ.get("MESHMOSAIC_BUILD_DIR", ".")
WEIGHTS_TOOL = os.path.join(BUILD, "meshmosaic-weights")
PROBE = os.path.join(BUILD, "meshmosaic-probe")
TOL_ENCODER = 1e-5
TOL_LOGITS = 2e-5

failures = []


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()}")
    return r


def rel_err(got, want):
    abs_err = float(np.max(np.abs(got - want)))
    return abs_err, abs_err / max(1.0, float(np.max(np.abs(want))))


class Worst:
    def __init__(self, what):
        self.what, self.abs, self.rel, self.where = what, 0.0, 0.0, None

    def add(self, got, want, tol, where=None):
        a, r = rel_err(got, want)
        if r > self.rel:
            self.abs, self.rel, self.where = a, r, where
        if r > tol:
            failures.append(f"{self.what} {where}: relative error {r:.3g} > {tol:g} (abs {a:.3g})")

    def report(self):
        at = f" at {self.where}" if self.where is not None else ""
        print(f"  {self.what:28s} max abs {self.abs:.3g}, max rel {self.rel:.3g}{at}")


def write_points(path, pts):
    with open(path, "w") as f:
        for p in pts:
            f.write(" ".join(f"{v:.9g}" for v in p) + "\n")


def write_tokens(path, tokens):
    with open(path, "w") as f:
        f.write(" ".join(str(t) for t in tokens) + "\n")


def random_points(rng, n):
    xyz = rng.uniform(-0.95, 0.95, size=(n, 3))
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return np.concatenate([xyz, nrm], axis=1).astype(np.float32)


def check_model(tmp, name, preset, seed, n_points, n_tokens, threads):
    model = os.path.join(tmp, f"{name}.mmw")
    run([WEIGHTS_TOOL, "random", "--preset", preset, "--seed", str(seed), "--quiet", model])
    sd, cfg, _ = ref.load_mmw(model, WEIGHTS_TOOL)
    rng = np.random.default_rng(seed)
    pts = random_points(rng, n_points)
    tokens = [cfg.vocab_size - 2] + list(rng.integers(0, cfg.vocab_size, size=n_tokens - 1))
    pts_path, tok_path = os.path.join(tmp, f"{name}.pts"), os.path.join(tmp, f"{name}.tok")
    write_points(pts_path, pts)
    write_tokens(tok_path, tokens)
    out = {k: os.path.join(tmp, f"{name}.{k}.f32") for k in ("logits", "cond", "latents")}
    run([PROBE, "--model", model, "--points", pts_path, "--tokens", tok_path, "--logits", out["logits"],
         "--cond", out["cond"], "--latents", out["latents"], "--threads", str(threads)])

    q = cfg.n_latents + 1
    lat = np.fromfile(out["latents"], dtype="<f4").reshape(q, cfg.enc_width)
    cond = np.fromfile(out["cond"], dtype="<f4").reshape(q, cfg.n_embd)
    logits = np.fromfile(out["logits"], dtype="<f4").reshape(len(tokens), cfg.vocab_size)

    lat_ref = ref.encode_points(sd, cfg, torch.from_numpy(pts))
    cond_ref = ref.project_condition(sd, cfg, lat_ref)
    print(f"{name}: preset {preset}, {n_points} points, {len(tokens)} tokens, window {cfg.window} / "
          f"slide {cfg.slide}, {threads} threads")
    w_lat, w_cond = Worst("encoder output"), Worst("condition")
    w_lat.add(lat, lat_ref.numpy(), TOL_ENCODER)
    w_cond.add(cond, cond_ref.numpy(), TOL_ENCODER)

    # Full forward: in the first window every row of one forward over [0 .. W-1] is the
    # incremental logits of that position.
    t = torch.tensor(tokens, dtype=torch.int64)
    w_full, w_inc = Worst("full-forward logits"), Worst("incremental logits")
    first = min(len(tokens), cfg.window)
    full = ref.forward(sd, cfg, t[:first], cond_ref, 0).numpy()
    for p in range(first):
        w_full.add(logits[p], full[p], TOL_LOGITS, where=p)
    # Stateless definition, position by position, across the slides.
    starts = set()
    for p in range(len(tokens)):
        s = ref.window_start(p, cfg.window, cfg.slide)
        starts.add(s)
        last = ref.forward(sd, cfg, t[s:p + 1], cond_ref, s)[-1].numpy()
        w_inc.add(logits[p], last, TOL_LOGITS, where=p)
    for w in (w_lat, w_cond, w_full, w_inc):
        w.report()
    print(f"  window starts visited: {sorted(starts)}")
    if len(starts) < 3:
        failures.append(f"{name}: the sequence crossed only {len(starts) - 1} slides")
    return model, pts_path, tok_path


def mesh_tokens(rng, cfg, n, fan_every=0):
    """n boundary-like ids in [0, BOS); with fan_every, a fan start (P*) every fan_every tokens."""
    t = [int(v) for v in rng.integers(0, cfg.fan_begin, size=n)]
    if fan_every:
        for i in range(0, n, fan_every):
            t[i] = int(rng.integers(cfg.fan_begin, cfg.fan_end))
    return t


def check_patch_model(tmp, name, extensions, seed, n_boundary, n_tokens, threads, zero=False, fan_every=0,
                      expect_cut=False):
    model = os.path.join(tmp, f"{name}.mmw")
    cmd = [WEIGHTS_TOOL, "random", "--preset", "tiny", "--seed", str(seed), "--extensions", extensions, "--quiet"]
    run(cmd + (["--zero-extensions"] if zero else []) + [model])
    sd, cfg, _ = ref.load_mmw(model, WEIGHTS_TOOL)
    rng = np.random.default_rng(seed)
    local, glob = random_points(rng, 200), random_points(rng, 150)
    boundary = mesh_tokens(rng, cfg, n_boundary, fan_every) if n_boundary is not None else []
    tokens = [cfg.bos] + [int(v) for v in rng.integers(0, cfg.vocab_size, size=n_tokens - 1)]
    paths = {k: os.path.join(tmp, f"{name}.{k}") for k in ("pts", "gpts", "btok", "tok")}
    write_points(paths["pts"], local)
    write_tokens(paths["tok"], tokens)
    args = [PROBE, "--model", model, "--points", paths["pts"], "--tokens", paths["tok"], "--threads", str(threads)]
    if cfg.global_condition:
        write_points(paths["gpts"], glob)
        args += ["--global-points", paths["gpts"]]
    if n_boundary is not None:
        write_tokens(paths["btok"], boundary)
        args += ["--boundary-tokens", paths["btok"]]
    out = {k: os.path.join(tmp, f"{name}.{k}.f32") for k in ("logits", "cond")}
    run(args + ["--logits", out["logits"], "--cond", out["cond"]])

    n_ctx = (cfg.n_latents + 1) * (2 if cfg.global_condition else 1) + (1 if cfg.boundary_gru else 0)
    cond = np.fromfile(out["cond"], dtype="<f4").reshape(n_ctx, cfg.n_embd)
    logits = np.fromfile(out["logits"], dtype="<f4").reshape(len(tokens), cfg.vocab_size)
    cond_ref = ref.patch_condition(sd, cfg, torch.from_numpy(local), torch.from_numpy(glob), boundary)
    prompt = ref.patch_prompt(cfg, boundary)
    seq = prompt[:-1] + tokens                  # the probe puts TOK's first id where BOS goes
    first = len(prompt) - 1                     # position of the first logits row
    cut = len(boundary) - first if cfg.boundary_prefix else 0
    print(f"{name}: extensions {extensions}{' (zero)' if zero else ''}, context {n_ctx} tokens, boundary "
          f"{len(boundary) if n_boundary is not None else 'none'} ({cut} cut), prompt {len(prompt)}, "
          f"sequence {len(seq)}, {threads} threads")
    if expect_cut and cut <= 0:
        failures.append(f"{name}: the boundary was expected to be cut")
    w_cond, w_inc = Worst("context"), Worst("incremental logits")
    w_cond.add(cond, cond_ref.numpy(), TOL_ENCODER)
    # Each extension's rows on their own too, so a small block cannot hide behind a large one.
    q, parts = cfg.n_latents + 1, []
    if cfg.global_condition:
        parts.append((Worst("  global rows"), slice(q, 2 * q)))
    if cfg.boundary_gru:
        parts.append((Worst("  GRU row"), slice(n_ctx - 1, n_ctx)))
    for w, rows in parts:
        w.add(cond[rows], cond_ref.numpy()[rows], TOL_ENCODER)
    t = torch.tensor(seq, dtype=torch.int64)
    starts = set()
    for i in range(len(tokens)):
        p = first + i
        s = ref.window_start(p, cfg.window, cfg.slide)
        starts.add(s)
        last = ref.forward(sd, cfg, t[s:p + 1], cond_ref, s)[-1].numpy()
        w_inc.add(logits[i], last, TOL_LOGITS, where=p)
    for w in [w_cond] + [w for w, _ in parts] + [w_inc]:
        w.report()
    print(f"  window starts visited: {sorted(starts)}")
    if len(starts) < 2:
        failures.append(f"{name}: the sequence crossed no slide")
    if cfg.boundary_prefix and first > 0 and 0 < min(s for s in starts if s > 0) < first:
        print(f"  the first slide (to {min(s for s in starts if s > 0)}) cuts through the {first}-token prefix")
    return model, paths


def expect_error(tmp, what, args, code, output):
    r = subprocess.run([PROBE] + args, capture_output=True, text=True)
    msg = r.stderr.strip()
    ok = r.returncode == code and msg.startswith("meshmosaic-probe: error:") and "\n" not in msg
    name = os.path.basename(output)  # the output itself, or its hidden temporary ".NAME.*.tmp"
    leftovers = [f for f in os.listdir(tmp) if f.startswith(name) or f.startswith("." + name + ".")]
    if not ok or leftovers:
        failures.append(f"error case '{what}': exit {r.returncode} (want {code}), stderr {msg!r}, files {leftovers}")
    else:
        print(f"  error case {what:26s} exit {code}: {msg}")


def main():
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        model, pts, tok = check_model(tmp, "tiny", "tiny", seed=3, n_points=300, n_tokens=200, threads=2)
        check_model(tmp, "tiny-b", "tiny", seed=11, n_points=64, n_tokens=140, threads=1)

        print("errors:")
        out = os.path.join(tmp, "err.f32")
        base = ["--model", model, "--points", pts, "--tokens", tok, "--logits", out]
        bad_tok = os.path.join(tmp, "bad.tok")
        write_tokens(bad_tok, [4736, 12, 4738])
        expect_error(tmp, "token outside vocabulary", base[:4] + ["--tokens", bad_tok, "--logits", out], 2, out)
        bad_pts = os.path.join(tmp, "bad.pts")
        with open(bad_pts, "w") as f:
            f.write("0 0 0 0 0 1\n0.5 0.5 0.5 1 0\n")
        expect_error(tmp, "point with 5 values", ["--model", model, "--points", bad_pts] + base[4:], 2, out)
        truncated = os.path.join(tmp, "truncated.mmw")
        with open(model, "rb") as f, open(truncated, "wb") as g:
            g.write(f.read()[:-1000])
        expect_error(tmp, "truncated model", ["--model", truncated] + base[2:], 3, out)
        expect_error(tmp, "missing --logits", base[:6], 1, out)

        # MeshMosaic extensions. Prefix of 60 tokens: the slide at p = 90 (to s = 45) cuts through it.
        ext, paths = check_patch_model(tmp, "ext-all", "gru,global,prefix", seed=5, n_boundary=60, n_tokens=150,
                                       threads=2)
        check_patch_model(tmp, "ext-cut", "gru,prefix", seed=6, n_boundary=200, n_tokens=70, threads=1,
                          fan_every=7, expect_cut=True)
        check_patch_model(tmp, "ext-gru-eos", "gru", seed=7, n_boundary=None, n_tokens=100, threads=2)
        check_patch_model(tmp, "ext-global-zero", "global,prefix", seed=8, n_boundary=0, n_tokens=100, threads=1,
                          zero=True)

        print("extension errors:")
        ext_base = ["--model", ext, "--points", paths["pts"], "--tokens", paths["tok"], "--logits", out]
        btok = os.path.join(tmp, "b.tok")
        expect_error(tmp, "--global-points, no global", base + ["--global-points", pts], 2, out)
        expect_error(tmp, "global model, no cloud", ext_base + ["--boundary-tokens", paths["btok"]], 2, out)
        expect_error(tmp, "--boundary-tokens, no use", base + ["--boundary-tokens", paths["btok"]], 2, out)
        ext_args = ext_base + ["--global-points", paths["gpts"], "--boundary-tokens", btok]
        for what, ids in (("boundary holds BOS", [5, 4736, 7]), ("boundary id negative", [5, -1]),
                          ("boundary > 9 x 512 tokens", [5] * (9 * 512 + 1))):
            write_tokens(btok, ids)
            expect_error(tmp, what, ext_args, 2, out)
        write_tokens(btok, [5] * 120)  # longer than the window, no fan start to cut at
        expect_error(tmp, "prefix cannot fit", ext_args, 2, out)

    if failures:
        print("FAILED:")
        for f in failures:
            print("  " + f)
        return 1
    print("all parity checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
