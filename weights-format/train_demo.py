#!/usr/bin/python3
"""Trains the small MeshMosaic demo model on CPU (docs/demo-model.md has the recipe and figures).

The network is weights-format/reference_model.py (decoder blocks, hourglass levels, Michelangelo
encoder, DeepMesh's condition projections), trained with autograd, plus the three MeshMosaic
extensions, implemented here with the tensor names the C++ engine loads:

  * global condition  `global_condition.proj`: Linear C->C on the encoder + projection output of
    the global cloud (zero-initialised);
  * boundary GRU      `boundary_gru.gru` (torch.nn.GRU, 1 layer, gate order r, z, n) over the wte
    embeddings of the boundary tokens (one EOS when there is no boundary), final hidden state
    through `boundary_gru.proj` Linear H->C (zero-initialised) -> 1 context token;
  * boundary prefix   prompt = boundary tokens (cut from the front at a fan start so that they fit
    window - 1) then BOS; without it the prompt is [BOS].

Context = concat(local condition, global condition, GRU token). The loss is the next-token
cross-entropy on the patch's tokens and the closing EOS only (never on the prompt). Sequences
longer than the window are trained on one window-long chunk starting at a multiple of `slide`,
with the RoPE offset of that start, as the engine's sliding window sees them.

Training samples come from `meshmosaic-trainset` (the C++ pipeline's own per-patch preparation),
regenerated every chunk with a new seed, so segmentations and point clouds are fresh;
--auto-draws adds copies of the automatic segmentation inference uses by default, and
--oracle-boundary takes boundaries from the oracle's assembly, as inference builds them.

    /usr/bin/python3 weights-format/train_demo.py --out out/demo-stage1.mmw --window 756 \\
        --max-boundary-faces 43 --batch 8 --draws 4 --steps 2400 --warmup 100 --seed 1

(the shipped model's stage 1; docs/demo-model.md has the whole recipe). --state/--pause-after/
--resume spread one run over several sittings with the same result; --init starts a new stage.

The result is written through mmw.write_mmw with convert_deepmesh.relayout_rule, the path
the DeepMesh converter uses, so the engine loads it unchanged.
"""

import argparse
import math
import os
import random
import struct
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import convert_deepmesh  # noqa: E402  (relayout_rule: the converter's q|k|v re-layout)
import mmw  # noqa: E402
import reference_model as rm  # noqa: E402

TOOL = "train_demo.py"
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Training shapes (licences: tests/data/README.md, examples/README.md) and the held-out ones.
TRAIN_SHAPES = ["tests/data/spot.obj", "tests/data/spot_quads.obj", "tests/data/teapot.obj", "tests/data/boat.obj"]
HELDOUT_SHAPES = ["tests/data/bunny.obj", "tests/data/suzanne.obj"]
FAN_BEGIN, FAN_END, BOS, EOS = 4672, 4736, 4736, 4737


# ---- configuration ---------------------------------------------------------------------------------

def demo_config(args):
    """The .mmw config dict of the demo model (validated by the C++ loader at start)."""
    cfg = mmw.default_config()
    C = args.width
    d = cfg["decoder"]
    d.update({"n_embd": C, "n_head": C // args.head_size, "head_size": args.head_size, "intermediate_size": 4 * C,
              "levels": [{"n_pre": args.blocks, "n_post": args.blocks, "shorten": 3},
                         {"n_pre": args.blocks, "n_post": args.blocks, "shorten": 3},
                         {"n_pre": args.blocks, "n_post": 0, "shorten": 0}],
              "window": args.window, "slide": args.window // 2})
    e = cfg["encoder"]
    e.update({"width": args.encoder_width, "n_head": args.encoder_width // 32, "n_latents": args.latents,
              "n_layers": args.encoder_layers, "cond_dim": C, "n_points": args.points})
    ext = set(x for x in args.extensions.split(",") if x and x != "none")
    unknown = ext - {"gru", "global", "prefix"}
    if unknown:
        raise SystemExit("%s: error: unknown extension(s) %s (known: gru, global, prefix)" % (TOOL, ",".join(sorted(unknown))))
    cfg["extensions"] = {"global_condition": "global" in ext, "boundary_gru": "gru" in ext,
                         "gru_hidden": C // 2 if "gru" in ext else 0, "boundary_prefix": "prefix" in ext,
                         "max_boundary_faces": args.max_boundary_faces, "global_frame": "shape"}
    cfg["vocab"]["decode_swap_xz"] = False  # trained on our tokenizer's own frame
    return cfg


# ---- the model -------------------------------------------------------------------------------------

class DemoModel(nn.Module):
    """All tensors of mmw.expected_tensors(cfg) in checkpoint layouts (what reference_model.py
    computes with); the extensions as torch modules under their file names."""

    def __init__(self, cfg, seed, zero_extensions=True):
        super().__init__()
        self.cfg_dict = cfg
        self.cfg = rm.Config(cfg)
        x = cfg["extensions"]
        C = self.cfg.n_embd
        g = torch.Generator().manual_seed(seed)
        n_blocks = sum(l["n_pre"] + l["n_post"] for l in cfg["decoder"]["levels"])
        self.names, params = [], []
        for name, shape, role in mmw.expected_tensors(cfg):
            if name.startswith("global_condition.") or name.startswith("boundary_gru."):
                continue
            t = torch.empty(shape)
            if role in ("norm_weight",):
                t.fill_(1.0)
            elif role in ("bias", "norm_bias"):
                t.zero_()
            elif role == "residual_out":
                t.normal_(0.0, 0.02 / math.sqrt(2 * n_blocks), generator=g)
            else:  # embedding, linear, lm_head, latent_query
                t.normal_(0.0, 0.02, generator=g)
            self.names.append(name)
            params.append(nn.Parameter(t))
        self.params = nn.ParameterList(params)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.global_condition = None
        if x["global_condition"]:
            self.global_condition = nn.Module()
            self.global_condition.proj = nn.Linear(C, C)
            if zero_extensions:
                nn.init.zeros_(self.global_condition.proj.weight)
                nn.init.zeros_(self.global_condition.proj.bias)
        self.boundary_gru = None
        if x["boundary_gru"]:
            H = x["gru_hidden"]
            torch.manual_seed(seed + 1)  # nn.GRU draws its own init from the global generator
            self.boundary_gru = nn.Module()
            self.boundary_gru.gru = nn.GRU(C, H, num_layers=1)
            self.boundary_gru.proj = nn.Linear(H, C)
            if zero_extensions:
                nn.init.zeros_(self.boundary_gru.proj.weight)
                nn.init.zeros_(self.boundary_gru.proj.bias)

    def load_mmw(self, path):
        """Every tensor from a .mmw this trainer wrote for the same config (the converter's
        re-layout undone): a warm start from an earlier run. Returns the file's provenance."""
        f = mmw.MmwFile(path)
        if f.config != self.cfg_dict:
            raise SystemExit("%s: error: %s: --init model has another config than these options" % (TOOL, path))
        modules = {"global_condition.proj": self.global_condition.proj if self.global_condition is not None else None,
                   "boundary_gru.proj": self.boundary_gru.proj if self.boundary_gru is not None else None}
        with torch.no_grad():
            for name, _, _ in mmw.expected_tensors(self.cfg_dict):
                a = f.array(name)
                rule = convert_deepmesh.relayout_rule(name, self.cfg_dict)
                t = torch.from_numpy(np.array(mmw.blocks_to_interleaved(a, *rule) if rule else a, dtype=np.float32))
                if name in self.index:
                    self.params[self.index[name]].copy_(t)
                elif name.startswith("boundary_gru.gru."):
                    getattr(self.boundary_gru.gru, name[len("boundary_gru.gru."):]).copy_(t)
                else:
                    module, field = name.rsplit(".", 1)
                    getattr(modules[module], field).copy_(t)
        return f.provenance

    def sd(self):
        return {n: self.params[i] for n, i in self.index.items()}

    def condition(self, sd, points):
        """(n_points, 6) packed cloud -> (n_latents + 1, C), the DeepMesh condition path."""
        latents = rm.encode_points.__wrapped__(sd, self.cfg, points)
        return rm.project_condition.__wrapped__(sd, self.cfg, latents)

    def context(self, sd, local_points, global_points, boundary_tokens):
        parts = [self.condition(sd, local_points)]
        if self.global_condition is not None:
            parts.append(self.global_condition.proj(self.condition(sd, global_points)))
        if self.boundary_gru is not None:
            ids = boundary_tokens if boundary_tokens.numel() else torch.tensor([EOS])
            emb = sd["transformer.wte.weight"][ids]                      # (T, C)
            _, h = self.boundary_gru.gru(emb[:, None, :])                # h (1, 1, H), h0 = 0
            parts.append(self.boundary_gru.proj(h[0]))                   # (1, C)
        return torch.cat(parts, dim=0)

    def logits(self, sd, tokens, cond, offset):
        x = sd["transformer.wte.weight"][tokens]
        x = rm.level_forward(sd, self.cfg, 0, x, cond, offset)
        x = rm.rms_norm(x, sd["transformer.ln_f.weight"], self.cfg.norm_eps)
        return x @ sd["lm_head.weight"].T

    def checkpoint_tensors(self):
        """{name: float32 ndarray} in checkpoint layouts, extensions included."""
        out = {n: self.params[i].detach().numpy().copy() for n, i in self.index.items()}
        if self.global_condition is not None:
            out["global_condition.proj.weight"] = self.global_condition.proj.weight.detach().numpy().copy()
            out["global_condition.proj.bias"] = self.global_condition.proj.bias.detach().numpy().copy()
        if self.boundary_gru is not None:
            for k, v in self.boundary_gru.gru.state_dict().items():
                out["boundary_gru.gru." + k] = v.numpy().copy()
            out["boundary_gru.proj.weight"] = self.boundary_gru.proj.weight.detach().numpy().copy()
            out["boundary_gru.proj.bias"] = self.boundary_gru.proj.bias.detach().numpy().copy()
        return out


def write_model(model, path, provenance, dtype="f32"):
    """Checkpoint layouts -> .mmw exactly as convert_deepmesh.py does it (same re-layout rule)."""
    cfg = model.cfg_dict
    tensors = model.checkpoint_tensors()
    out = []
    for name, shape, _ in mmw.expected_tensors(cfg):
        a = tensors[name].astype(np.float32)
        assert a.shape == shape, (name, a.shape, shape)
        rule = convert_deepmesh.relayout_rule(name, cfg)
        out.append((name, mmw.interleaved_to_blocks(a, *rule) if rule else a))
    mmw.write_mmw(path, cfg, out, dtype=dtype, provenance=provenance)


# ---- data ------------------------------------------------------------------------------------------

def read_trainset(path):
    """Samples of a meshmosaic-trainset file (format: docs/demo-model.md)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"MMTRAIN\0":
        raise SystemExit("%s: error: %s: not a training file" % (TOOL, path))
    version, n_points, feats, n_inputs, n_samples = struct.unpack_from("<IIIIQ", data, 8)
    if version != 1 or feats != 6:
        raise SystemExit("%s: error: %s: unsupported version %d / %d features" % (TOOL, path, version, feats))
    at, names = 32, []
    for _ in range(n_inputs):
        (n,) = struct.unpack_from("<I", data, at)
        names.append(data[at + 4:at + 4 + n].decode("utf-8"))
        at += 4 + n
    samples = []
    for _ in range(n_samples):
        (inp, draw, pid, order, n_patches, n_faces, n_bfaces, n_btok, n_ttok, _r) = struct.unpack_from("<10I", data, at)
        at += 40 + 32  # fixed fields, then the local frame (centre xyz, scale) as f64
        btok = np.frombuffer(data, "<i4", n_btok, at); at += 4 * n_btok
        ttok = np.frombuffer(data, "<i4", n_ttok, at); at += 4 * n_ttok
        lp = np.frombuffer(data, "<f4", n_points * 6, at).reshape(n_points, 6); at += 24 * n_points
        gp = np.frombuffer(data, "<f4", n_points * 6, at).reshape(n_points, 6); at += 24 * n_points
        samples.append({"shape": names[inp], "draw": draw, "order": order, "n_patches": n_patches, "faces": n_faces,
                        "boundary": torch.from_numpy(btok.astype(np.int64)),
                        "target": torch.from_numpy(ttok.astype(np.int64)),
                        "local": torch.from_numpy(lp.copy()), "global": torch.from_numpy(gp.copy())})
    if at != len(data):
        raise SystemExit("%s: error: %s: %d trailing bytes" % (TOOL, path, len(data) - at))
    return samples


def make_samples(tool, shapes, draws, seed, args, segment="random"):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "chunk.bin")
        cmd = [tool, *shapes, "--segment", segment, "--draws", str(draws), "--seed", str(seed), "--points", str(args.points),
               "--patch-faces", str(args.patch_faces), "--max-boundary-faces", str(args.max_boundary_faces), "--out", out, "-q"]
        if args.oracle_boundary:
            cmd.append("--oracle-boundary")
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit("%s: error: %s" % (TOOL, r.stderr.strip() or "meshmosaic-trainset failed"))
        return read_trainset(out)


def prefix_cut(tokens, window):
    """First boundary token kept so that prefix + BOS fits one window: 0 when all fit, else the
    first fan start at or after n - (window - 1), else a plain cut (the engine's rule)."""
    n, room = len(tokens), max(window - 1, 0)
    if n <= room:
        return 0
    for i in range(n - room, n):
        if FAN_BEGIN <= int(tokens[i]) < FAN_END:
            return i
    return n - room


def sequence(sample, cfg_dict, rng):
    """(tokens, first loss position, RoPE offset) of one training chunk."""
    window, slide = cfg_dict["decoder"]["window"], cfg_dict["decoder"]["slide"]
    prompt = [BOS]
    if cfg_dict["extensions"]["boundary_prefix"] and sample["boundary"].numel():
        b = sample["boundary"]
        prompt = b[prefix_cut(b, window):].tolist() + [BOS]
    seq = torch.tensor(prompt + sample["target"].tolist() + [EOS], dtype=torch.int64)
    first = len(prompt) - 1  # logits at position first predict the first patch token
    start = 0
    if len(seq) > window + 1:
        # A chunk of window + 1 tokens (inputs = window tokens) at a multiple of `slide` that still
        # holds some patch tokens to learn.
        starts = [s for s in range(0, len(seq) - 1, slide) if s + window > first]
        start = rng.choice(starts)
    chunk = seq[start:start + window + 1]
    return chunk, max(first - start, 0), start


def sample_loss(model, sd, sample, rng):
    cfg_dict = model.cfg_dict
    chunk, first, offset = sequence(sample, cfg_dict, rng)
    cond = model.context(sd, sample["local"], sample["global"], sample["boundary"])
    logits = model.logits(sd, chunk[:-1], cond, offset)
    targets = chunk[1:].clone()
    targets[:first] = -100
    loss = F.cross_entropy(logits, targets, ignore_index=-100, reduction="sum")
    return loss, int((targets != -100).sum())


# ---- training --------------------------------------------------------------------------------------

def check_with_engine(weights_tool, path):
    r = subprocess.run([weights_tool, "info", path], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit("%s: error: the C++ loader rejects the config: %s" % (TOOL, r.stderr.strip()))
    return r.stdout


def engine_parity(model, sample, probe_tool, model_path, n_tokens=64):
    """Max |logit difference| between this trainer's forward and the C++ engine's incremental
    decoding (meshmosaic-probe) on one sample: its whole context (local, and global and the GRU
    token when on) and prompt (the boundary prefix when on, then BOS), then the first patch
    tokens, as many as fit one window (no slide: the trainer's forward is a single window)."""
    window = model.cfg_dict["decoder"]["window"]
    prefix = []
    if model.cfg_dict["extensions"]["boundary_prefix"] and sample["boundary"].numel():
        b = sample["boundary"]
        prefix = b[prefix_cut(b, window):].tolist()
    n = max(1, min(n_tokens, window - len(prefix)))
    tokens = [BOS] + sample["target"][: n - 1].tolist()
    with tempfile.TemporaryDirectory() as tmp:
        path = lambda name: os.path.join(tmp, name)
        np.savetxt(path("points.txt"), sample["local"].numpy(), fmt="%.9g")
        np.savetxt(path("global.txt"), sample["global"].numpy(), fmt="%.9g")
        with open(path("tokens.txt"), "w") as f:
            f.write(" ".join(str(int(t)) for t in tokens) + "\n")
        with open(path("boundary.txt"), "w") as f:
            f.write(" ".join(str(int(t)) for t in sample["boundary"].tolist()) + "\n")
        cmd = [probe_tool, "--model", model_path, "--points", path("points.txt"), "--tokens", path("tokens.txt"),
               "--logits", path("logits.f32")]
        if model.global_condition is not None:
            cmd += ["--global-points", path("global.txt")]
        if model.boundary_gru is not None or prefix:
            cmd += ["--boundary-tokens", path("boundary.txt")]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit("%s: error: meshmosaic-probe: %s" % (TOOL, r.stderr.strip()))
        engine = np.fromfile(path("logits.f32"), dtype="<f4").reshape(len(tokens), -1)
    with torch.no_grad():
        sd = model.sd()
        cond = model.context(sd, sample["local"], sample["global"], sample["boundary"])
        seq = torch.tensor(prefix + tokens, dtype=torch.int64)
        ours = model.logits(sd, seq, cond, 0)[len(prefix):].numpy()
    return float(np.abs(engine - ours).max()), float(np.abs(ours).max()), len(tokens)


def evaluate(model, samples, rng):
    sd = model.sd()
    total, count = 0.0, 0
    with torch.no_grad():
        for s in samples:
            loss, n = sample_loss(model, sd, s, rng)
            total += float(loss)
            count += n
    return total / max(count, 1)


def train(args):
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = random.Random(args.seed)
    build = os.path.abspath(args.build_dir)
    trainset_tool = os.path.join(build, "meshmosaic-trainset")
    weights_tool = os.path.join(build, "meshmosaic-weights")
    out_dir = os.path.dirname(os.path.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    log = open(args.log, "a") if args.log else None

    def say(msg):
        print(msg, flush=True)
        if log:
            log.write(msg + "\n")
            log.flush()

    cfg = demo_config(args)
    model = DemoModel(cfg, args.seed, zero_extensions=not args.random_extensions)
    init_provenance = model.load_mmw(args.init) if args.init else None
    n_params = sum(int(np.prod(s)) for _, s, _ in mmw.expected_tensors(cfg))
    provenance = {"trainer": TOOL, "seed": args.seed, "shapes": [os.path.basename(s) for s in args.shapes],
                  "extensions": args.extensions}
    if args.init:
        provenance["init"] = {"file": os.path.basename(args.init), "steps": init_provenance.get("steps")}
    write_model(model, args.out, dict(provenance, steps=0))
    check_with_engine(weights_tool, args.out)
    say("%s: %d parameters, extensions %s, window %d, C++ loader accepts the config" %
        (TOOL, n_params, args.extensions, args.window))

    shapes = [os.path.join(ROOT, s) if not os.path.isabs(s) else s for s in args.shapes]
    heldout = [os.path.join(ROOT, s) for s in HELDOUT_SHAPES]
    eval_train = make_samples(trainset_tool, shapes, 1, 10**6 + args.seed, args)
    eval_held = make_samples(trainset_tool, heldout, 1, 10**6 + args.seed, args)
    eval_rng = random.Random(0)
    eval_train = eval_rng.sample(eval_train, min(args.eval_samples, len(eval_train)))
    eval_held = eval_rng.sample(eval_held, min(args.eval_samples, len(eval_held)))
    eval_auto = []
    if args.auto_draws > 0:  # the patches inference cuts by default, with clouds never trained on
        eval_auto = make_samples(trainset_tool, shapes, 1, 10**6 + args.seed, args, "auto")
        eval_auto = eval_rng.sample(eval_auto, min(args.eval_samples, len(eval_auto)))

    def eval_losses():
        groups = [("train-shapes", eval_train), ("held-out", eval_held), ("train-auto", eval_auto)]
        return {name: evaluate(model, group, random.Random(1)) for name, group in groups if group}

    def eval_line(losses):
        return "  ".join("%s %.4f" % item for item in losses.items())

    params = [p for p in model.parameters()]
    opt = torch.optim.AdamW(params, lr=args.lr, betas=(0.9, 0.95), weight_decay=0.01)
    t0, cpu0 = time.time(), time.process_time()  # wall and CPU time: the machine may be shared
    step, chunk_id, pool = 0, 0, []
    running = None
    if args.resume:
        state = torch.load(args.state, weights_only=False)
        if state["args"] != resumable_args(args):
            raise SystemExit("%s: error: %s: saved with other options (%s)" % (TOOL, args.state, state["args"]))
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        step, chunk_id, pool, running = state["step"], state["chunk_id"], state["pool"], state["running"]
        rng.setstate(state["rng"])
        torch.set_rng_state(state["torch_rng"])
        t0, cpu0 = t0 - state["wall"], cpu0 - state["cpu"]
        write_model(model, args.out, dict(provenance, steps=step))
        say("resumed from %s at step %d" % (args.state, step))

    def save_state():
        if not args.state:
            return
        state = {"args": resumable_args(args), "model": model.state_dict(), "optimizer": opt.state_dict(), "step": step,
                 "chunk_id": chunk_id, "pool": pool, "running": running, "rng": rng.getstate(),
                 "torch_rng": torch.get_rng_state(), "wall": time.time() - t0, "cpu": time.process_time() - cpu0}
        torch.save(state, args.state + ".tmp")
        os.replace(args.state + ".tmp", args.state)

    deadline = t0 + 60 * args.minutes if args.minutes > 0 else None
    pause_at = time.time() + 60 * args.pause_after if args.pause_after > 0 else None
    while step < args.steps and (deadline is None or time.time() < deadline):
        if not pool:
            pool = make_samples(trainset_tool, shapes, args.draws, args.seed * 1000 + chunk_id, args)
            if args.auto_draws > 0:
                pool += make_samples(trainset_tool, shapes, args.auto_draws, 2**32 + args.seed * 1000 + chunk_id, args,
                                     "auto")
            rng.shuffle(pool)
            chunk_id += 1
        # Linear warm-up, then cosine to a tenth over the step or time budget, whichever ends first.
        progress = step / args.steps
        if deadline is not None:
            progress = max(progress, (time.time() - t0) / (deadline - t0))
        lr = args.lr * min(1.0, (step + 1) / args.warmup) * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0))))
        for group in opt.param_groups:
            group["lr"] = lr
        sd = model.sd()
        opt.zero_grad()
        total, count = 0.0, 0
        for _ in range(args.batch):
            if not pool:
                break
            loss, n = sample_loss(model, sd, pool.pop(), rng)
            (loss / max(n, 1) / args.batch).backward()
            total += float(loss)
            count += n
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        step += 1
        per_token = total / max(count, 1)
        running = per_token if running is None else 0.95 * running + 0.05 * per_token
        if step % args.log_every == 0 or step == 1:
            say("step %d  t %.0fs  cpu %.0fs  loss %.4f  ema %.4f  tokens %d  lr %.2e" %
                (step, time.time() - t0, time.process_time() - cpu0, per_token, running, count, lr))
        if step % args.eval_every == 0:
            say("eval step %d  t %.0fs  %s" % (step, time.time() - t0, eval_line(eval_losses())))
        if step % args.save_every == 0:
            write_model(model, args.out, dict(provenance, steps=step))
            save_state()
        if ((pause_at is not None and time.time() >= pause_at) or step == args.stop_step) and step < args.steps:
            write_model(model, args.out, dict(provenance, steps=step))
            save_state()
            say("paused at step %d; continue with the same command and --resume" % step)
            return
    final = eval_losses()
    say("final step %d  t %.0fs  ema %.4f  eval %s" %
        (step, time.time() - t0, running if running is not None else float("nan"), eval_line(final)))
    write_model(model, args.out, dict(provenance, steps=step, eval_loss_train=round(final["train-shapes"], 4),
                                      eval_loss_heldout=round(final["held-out"], 4)), dtype=args.dtype)
    save_state()
    check_with_engine(weights_tool, args.out)
    say("%s: wrote %s (%s)" % (TOOL, args.out, args.dtype))
    # A sample with a boundary, so that the global, GRU and prefix paths are all compared.
    sample = next((x for x in eval_train if x["boundary"].numel()), eval_train[0])
    diff, scale, n = engine_parity(model, sample, os.path.join(build, "meshmosaic-probe"), args.out)
    say("engine parity: max |logit difference| %.3g (logits up to %.3g) over %d tokens, %d boundary tokens" %
        (diff, scale, n, sample["boundary"].numel()))


def resumable_args(args):
    """The options a resumed run must share with the run that saved the state: everything that
    shapes the model, the data or the schedule (the step budget too); not logs, paths or pauses."""
    skip = {"out", "build_dir", "threads", "dtype", "log", "log_every", "eval_every", "save_every", "state", "resume",
            "pause_after", "stop_step"}
    return {k: v for k, v in sorted(vars(args).items()) if k not in skip}


def parse_args(argv):
    p = argparse.ArgumentParser(prog=TOOL, description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="model file to write (.mmw)")
    p.add_argument("--build-dir", default=os.path.join(ROOT, "build", "release"),
                   help="where meshmosaic-trainset and meshmosaic-weights are")
    p.add_argument("--shapes", nargs="+", default=TRAIN_SHAPES, help="training meshes")
    p.add_argument("--extensions", default="gru,global,prefix", help="comma list of gru, global, prefix, or none")
    p.add_argument("--width", type=int, default=192)
    p.add_argument("--head-size", type=int, default=32)
    p.add_argument("--blocks", type=int, default=1, help="blocks per stack (pre, post, innermost)")
    p.add_argument("--encoder-width", type=int, default=128)
    p.add_argument("--encoder-layers", type=int, default=1)
    p.add_argument("--latents", type=int, default=64)
    p.add_argument("--points", type=int, default=1024)
    p.add_argument("--window", type=int, default=1512, help="multiple of 18 (slide = window / 2)")
    p.add_argument("--patch-faces", type=int, default=0, help="0: 2000 * window / 9000")
    p.add_argument("--max-boundary-faces", type=int, default=512)
    p.add_argument("--draws", type=int, default=4, help="random segmentations per shape and data chunk")
    p.add_argument("--auto-draws", type=int, default=0,
                   help="also this many copies per shape and chunk of the automatic segmentation (the one "
                        "inference uses by default; each copy with fresh point clouds)")
    p.add_argument("--oracle-boundary", action="store_true",
                   help="boundary tokens from the oracle's assembly of the earlier patches (what inference sees "
                        "after a perfect generation) instead of their input faces")
    p.add_argument("--batch", type=int, default=4, help="samples per optimizer step")
    p.add_argument("--steps", type=int, default=10**9)
    p.add_argument("--minutes", type=float, default=0, help="stop after this much wall time (0: no limit)")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--warmup", type=int, default=50)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--dtype", default="f32", choices=["f32", "f16", "bf16"])
    p.add_argument("--random-extensions", action="store_true",
                   help="keep PyTorch's random init of the extension output projections (not zero), so "
                        "that the engine parity check at the end exercises them")
    p.add_argument("--log", default="", help="append the log here too")
    p.add_argument("--log-every", type=int, default=10)
    p.add_argument("--eval-every", type=int, default=100)
    p.add_argument("--eval-samples", type=int, default=16)
    p.add_argument("--save-every", type=int, default=200)
    p.add_argument("--init", default="", help="start from the weights of a .mmw this trainer wrote (same options)")
    p.add_argument("--state", default="", help="training state (model, optimizer, data, RNGs) saved here with the model")
    p.add_argument("--resume", action="store_true", help="continue from --state: the same run as without a break")
    p.add_argument("--pause-after", type=float, default=0,
                   help="save the state and stop after this many minutes of this process (schedule unchanged)")
    p.add_argument("--stop-step", type=int, default=0,
                   help="save the state and stop after this step (schedule unchanged): the model at that step")
    args = p.parse_args(argv)
    if (args.resume or args.pause_after > 0 or args.stop_step > 0) and not args.state:
        p.error("--resume, --pause-after and --stop-step need --state FILE")
    if args.patch_faces <= 0:
        args.patch_faces = max(1, round(2000 * args.window / 9000))
    if args.width % args.head_size or args.encoder_width % 32 or args.window % 18:
        p.error("--width must be a multiple of --head-size, --encoder-width of 32, --window of 18")
    return args


if __name__ == "__main__":
    train(parse_args(sys.argv[1:]))
