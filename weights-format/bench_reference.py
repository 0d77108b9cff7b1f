#!/usr/bin/python3
"""Times the PyTorch float32 reference (reference_model.py) on a .mmw model, for comparison with
`meshmosaic-bench`: one full uncached forward over a window-rebuild-sized prompt (4501 tokens for
DeepMesh), and optionally one uncached 1-token forward (what a decoding step from [BOS] costs the
reference, which has no KV cache). Prints one JSON object.

    bench_reference.py --model M.mmw [--tokens 4501] [--threads 2] [--repeats 1] [--decode-repeats 3]

The weights are read from the memory-mapped file with mmw.py and copied into torch tensors in the
checkpoint layouts (reference_model.from_mmw_layout); the load time is reported separately and is
not part of any timed figure. What the reference computes that the engine does not: the logits of
every row (the engine only needs the last) and, in every block, the cross-attention K/V of the
condition (the engine computes them once per generation); both are stated in the output.
"""

import argparse
import json
import os
import platform
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402
import torch  # noqa: E402

import mmw  # noqa: E402
import reference_model as rm  # noqa: E402


def load(path):
    """(state dict in checkpoint layouts, Config) straight from the mapping."""
    f = mmw.MmwFile(path)
    cfg = rm.Config(f.config)
    sd = {}
    for name in f.names():
        t = torch.from_numpy(np.array(f.array(name), dtype=np.float32, copy=True))
        sd[name] = rm.from_mmw_layout(name, t, cfg).contiguous()
    return sd, cfg


def blas_library():
    """The BLAS the process actually mapped (Debian's torch goes through libblas.so.3)."""
    try:
        with open("/proc/self/maps") as m:
            libs = {line.split()[-1] for line in m if "blas" in line.lower() and "/" in line}
        return sorted(libs)
    except OSError:
        return []


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True)
    ap.add_argument("--tokens", type=int, default=0, help="prompt length (default window - slide + 1)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1, help="full forwards timed (best is reported)")
    ap.add_argument("--decode-repeats", type=int, default=3, help="1-token forwards timed; 0 skips them")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    sd, cfg = load(args.model)
    load_s = time.perf_counter() - t0
    n_tokens = args.tokens or cfg.window - cfg.slide + 1

    g = torch.Generator().manual_seed(1)
    tokens = torch.randint(0, cfg.vocab_size - 2, (n_tokens,), generator=g)
    cond = torch.randn(cfg.n_latents + 1, cfg.n_embd, generator=g)

    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        logits = rm.forward(sd, cfg, tokens, cond, offset=0)
        times.append(time.perf_counter() - t0)
    assert logits.shape == (n_tokens, cfg.vocab_size) and bool(torch.isfinite(logits).all())
    best = min(times)

    out = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "blas": blas_library(),
        "python": platform.python_version(),
        "load_seconds": load_s,
        "prefill_tokens": n_tokens,
        "prefill_seconds": best,
        "prefill_seconds_all": times,
        "prefill_tokens_per_s": n_tokens / best,
        "notes": "uncached full forward; logits for every row; condition K/V recomputed per block",
    }
    if args.decode_repeats > 0:
        one = tokens[:1]
        rm.forward(sd, cfg, one, cond, offset=0)  # warm-up
        dt = []
        for _ in range(args.decode_repeats):
            t0 = time.perf_counter()
            rm.forward(sd, cfg, one, cond, offset=0)
            dt.append(time.perf_counter() - t0)
        out["decode_1token_seconds"] = min(dt)
        out["decode_1token_tokens_per_s"] = 1.0 / min(dt)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
