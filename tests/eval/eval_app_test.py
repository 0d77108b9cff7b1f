"""meshmosaic-eval as a program: output formats, determinism across seeds and threads, and the
one-line errors with the documented exit codes (1 usage, 2 bad input)."""
import json
import os
import subprocess
import sys
import tempfile

BUILD = os.environ.get("MESHMOSAIC_BUILD_DIR", "build/release")
SOURCE = os.environ.get("MESHMOSAIC_SOURCE_DIR", os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
EVAL = os.path.join(BUILD, "meshmosaic-eval")
DATA = os.path.join(SOURCE, "tests", "data")
SPOT = os.path.join(DATA, "spot.obj")
BUNNY = os.path.join(DATA, "bunny.obj")

failures = []


def check(condition, message):
    if not condition:
        failures.append(message)
        print("FAIL: " + message)


def run(args):
    return subprocess.run([EVAL] + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def expect_error(args, code, fragment):
    proc = run(args)
    check(proc.returncode == code, "exit %d (expected %d) for %s" % (proc.returncode, code, args))
    check(proc.stdout == "", "no output on error for %s" % args)
    line = proc.stderr
    check(line.startswith("meshmosaic-eval: error: ") and line.count("\n") == 1,
          "one-line error for %s: %r" % (args, line))
    check(fragment in line, "%r in error for %s: %r" % (fragment, args, line))


def metrics_json(args):
    proc = run(args + ["--json"])
    check(proc.returncode == 0, "json run %s: %s" % (args, proc.stderr))
    return json.loads(proc.stdout) if proc.returncode == 0 else {}


def main():
    if not os.access(EVAL, os.X_OK):
        print("missing %s" % EVAL)
        sys.exit(1)
    small = ["--samples", "20000"]

    proc = run([SPOT, SPOT] + small)
    check(proc.returncode == 0, "identical meshes: %s" % proc.stderr)
    for label in ("HD", "CD-L1", "CD-L2 (x1e3)", "NC", "F1", "ECD", "EF1", "watertight"):
        check(label in proc.stdout, "table shows %s" % label)

    j = metrics_json([SPOT, SPOT] + small)
    m = j.get("metrics", {})
    check(m.get("hd") == 0 and m.get("cd_l1") == 0 and m.get("f1") == 1 and m.get("nc") == 1,
          "identical meshes are perfect: %s" % m)
    check(j.get("reference", {}).get("faces") == 5856 and j.get("generated", {}).get("watertight") is True,
          "mesh statistics: %s" % j.get("generated"))
    check(j.get("protocol", {}).get("samples") == 20000, "protocol recorded")

    a = metrics_json([SPOT, BUNNY] + small + ["--seed", "5", "--threads", "1"])
    b = metrics_json([SPOT, BUNNY] + small + ["--seed", "5", "--threads", "2"])
    c = metrics_json([SPOT, BUNNY] + small + ["--seed", "6", "--threads", "2"])
    check(a.get("metrics") == b.get("metrics") and a.get("details") == b.get("details"),
          "1 thread == 2 threads: %s vs %s" % (a.get("metrics"), b.get("metrics")))
    check(a.get("metrics") != c.get("metrics"), "another seed gives other samples")
    check(a.get("metrics", {}).get("hd", 0) > 0.05, "spot vs bunny differ: %s" % a.get("metrics"))

    d = metrics_json([SPOT, BUNNY] + small + ["--normalize", "diagonal", "--frame", "reference"])
    check(d.get("protocol", {}).get("normalize") == "diagonal" and d.get("protocol", {}).get("frame") == "reference",
          "normalisation options recorded: %s" % d.get("protocol"))

    proc = run([SPOT, BUNNY] + small + ["--csv"])
    lines = proc.stdout.splitlines()
    check(proc.returncode == 0 and len(lines) == 2, "csv output has two lines: %r" % proc.stdout)
    if len(lines) == 2:
        header, values = lines[0].split(","), lines[1].split(",")
        check(header == ["ref_faces", "gen_faces", "hd", "cd_l1", "cd_l2_x1e3", "nc", "f1", "ecd", "ef1", "watertight"],
              "csv header %s" % header)
        check(len(values) == len(header) and values[1] == "3674", "csv values %s" % values)
        e = metrics_json([SPOT, BUNNY] + small)
        check(abs(float(values[4]) - e["metrics"]["cd_l2_x1e3"]) <= 1e-8 * e["metrics"]["cd_l2_x1e3"],
              "csv and json agree")

    with tempfile.TemporaryDirectory() as tmp:
        garbage = os.path.join(tmp, "garbage.obj")
        with open(garbage, "w") as f:
            f.write("this is not an obj file\n")
        flat = os.path.join(tmp, "flat.obj")
        with open(flat, "w") as f:
            f.write("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
        missing = os.path.join(tmp, "missing.obj")
        expect_error([SPOT, missing], 2, missing + ": ")
        expect_error([missing, SPOT], 2, missing + ": ")
        expect_error([SPOT, garbage], 2, garbage + ": ")
        expect_error([SPOT, flat], 2, flat + ": zero surface area")
        expect_error([flat, SPOT], 2, flat + ": zero surface area")
    expect_error([SPOT], 1, "GEN")
    expect_error([SPOT, SPOT, "--samples", "0"], 1, "samples")
    expect_error([SPOT, SPOT, "--normalize", "unit"], 1, "unit")
    expect_error([SPOT, SPOT, "--frame", "ref"], 1, "ref")
    expect_error([SPOT, SPOT, "--json", "--csv"], 1, "")
    expect_error([SPOT, SPOT, "--bogus"], 1, "bogus")
    proc = run(["--version"])
    check(proc.returncode == 0 and proc.stdout.startswith("meshmosaic-eval "), "version: %r" % proc.stdout)

    if failures:
        print("%d check(s) failed" % len(failures))
        sys.exit(1)
    print("meshmosaic-eval: all checks passed")


if __name__ == "__main__":
    main()
