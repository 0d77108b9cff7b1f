"""train_demo.py end to end on a tiny model: the written .mmw is accepted by the C++ loader and
computes what the trainer computes (engine parity with every extension exercised), the same
command writes the same bytes, and a run paused and resumed (--state, --pause-after, --resume)
writes exactly the file of the run without a break, --init starts from a written model's
weights, and --auto-draws adds automatic-segmentation samples. Also: resuming with other
options fails.

Run by ctest with MESHMOSAIC_BUILD_DIR and MESHMOSAIC_SOURCE_DIR set, or by hand:
    MESHMOSAIC_BUILD_DIR=build/release /usr/bin/python3 tests/weights/train_demo_test.py
"""

import os
import re
import subprocess
import sys
import tempfile

SRC = os.environ.get("MESHMOSAIC_SOURCE_DIR", os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..")))
BUILD = os.environ.get("MESHMOSAIC_BUILD_DIR", os.path.join(SRC, "build", "release"))
TRAINER = os.path.join(SRC, "weights-format", "train_demo.py")
# Small enough for seconds per run; two shapes, every extension on, random extension projections
# so that the parity check sees the global condition and the GRU token.
TINY = ["--build-dir", BUILD, "--shapes", "tests/data/boat.obj", "tests/data/teapot.obj", "--width", "64",
        "--encoder-width", "64", "--latents", "16", "--points", "256", "--window", "378", "--draws", "1",
        "--batch", "2", "--eval-samples", "2", "--max-boundary-faces", "24", "--random-extensions",
        "--threads", "1", "--log-every", "1"]

sys.path.insert(0, os.path.join(SRC, "weights-format"))
import mmw  # noqa: E402

FAILURES = []


def check(cond, what):
    if not cond:
        FAILURES.append(what)
        print("FAIL: " + what, flush=True)


def train(*extra):
    r = subprocess.run([sys.executable, TRAINER, *TINY, *extra], capture_output=True, text=True, cwd=SRC)
    return r.returncode, r.stdout + r.stderr


def read(path):
    with open(path, "rb") as f:
        return f.read()


def main():
    with tempfile.TemporaryDirectory() as tmp:
        a, b, c = (os.path.join(tmp, n + ".mmw") for n in "abc")
        code, log = train("--out", a, "--steps", "6")
        check(code == 0, "straight run exits 0:\n" + log)
        m = re.search(r"engine parity: max \|logit difference\| (\S+) \(logits up to (\S+)\)", log)
        check(m is not None, "the run reports the engine parity:\n" + log)
        if m:
            diff, scale = float(m.group(1)), float(m.group(2))
            check(scale > 0.1, "logits are not all near zero (%g)" % scale)
            check(diff <= 1e-5 * max(1.0, scale), "engine and trainer agree within 1e-5 relative (%g of %g)" % (diff, scale))
        check("extensions gru,global,prefix" in log, "all extensions on")

        code, log = train("--out", b, "--steps", "6")
        check(code == 0 and read(a) == read(b), "the same command writes the same bytes")

        # Paused after the first step (--pause-after 1e-9 minutes), again after the third
        # (--stop-step 3), then resumed to the end.
        state = os.path.join(tmp, "c.state.pt")
        code, log = train("--out", c, "--steps", "6", "--state", state, "--pause-after", "1e-9")
        check(code == 0 and "paused at step 1" in log, "the run pauses:\n" + log)
        code, log = train("--out", c, "--steps", "6", "--state", state, "--resume", "--stop-step", "3")
        check(code == 0 and "paused at step 3" in log, "the run stops at --stop-step:\n" + log)
        code, log = train("--out", c, "--steps", "6", "--state", state, "--resume")
        check(code == 0 and "resumed from" in log, "the run resumes:\n" + log)
        check(code == 0 and read(a) == read(c), "paused and resumed = the same bytes as without a break")

        # --init with no steps writes the same tensors back (through the re-layout and its inverse).
        e = os.path.join(tmp, "e.mmw")
        code, log = train("--out", e, "--steps", "0", "--init", a)
        check(code == 0, "--init run exits 0:\n" + log)
        if code == 0:
            fa, fe = mmw.MmwFile(a), mmw.MmwFile(e)
            check(fa.names() == fe.names(), "--init: same tensors")
            check(all((fa.array(n) == fe.array(n)).all() for n in fa.names()), "--init: the same values")
        # Automatic-segmentation copies join the pool and get their own eval group; oracle boundaries.
        code, log = train("--out", e, "--steps", "2", "--auto-draws", "1", "--oracle-boundary")
        check(code == 0 and re.search(r"final step 2 .* train-auto \d", log) is not None,
              "--auto-draws runs and reports its eval group:\n" + log)
        code, log = train("--out", e, "--steps", "0", "--init", a, "--width", "96")
        check(code != 0 and "another config" in log, "--init with another config is refused:\n" + log)

        code, log = train("--out", c, "--steps", "6", "--state", state, "--resume", "--lr", "0.5")
        check(code != 0 and "saved with other options" in log, "resuming with another --lr is refused:\n" + log)
        code, log = train("--out", c, "--steps", "6", "--resume")
        check(code != 0 and "--state" in log, "--resume without --state is a usage error")
        code, log = train("--out", c, "--steps", "6", "--stop-step", "3")
        check(code != 0 and "--state" in log, "--stop-step without --state is a usage error")
    if FAILURES:
        print("%d failure(s)" % len(FAILURES))
        sys.exit(1)
    print("train_demo_test: all checks passed")


if __name__ == "__main__":
    main()
