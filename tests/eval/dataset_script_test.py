"""examples/run-dataset.sh on a temporary folder: rows and summary, failure rows, sharding,
restartability, --retry-failed, argument pass-through, both runners and usage errors, and that
report.html is written without the report's tools.

The converter is a wrapper around the real `meshmosaic` (run with --oracle, the self-test mode that
needs no model) that logs each call (so the test can count
conversions) and, for inputs named *evalfail*, writes an unreadable output to exercise eval_failed.
"""
import csv
import os
import shutil
import stat
import subprocess
import sys
import tempfile

BUILD = os.environ.get("MESHMOSAIC_BUILD_DIR", "build/release")
SOURCE = os.environ.get("MESHMOSAIC_SOURCE_DIR", os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
SCRIPT = os.path.join(SOURCE, "examples", "run-dataset.sh")
DATA = os.path.join(SOURCE, "tests", "data")
COLUMNS = ["mesh", "status", "seconds", "ref_faces", "gen_faces", "hd", "cd_l1", "cd_l2_x1e3", "nc", "f1",
           "ecd", "ef1", "watertight", "fit", "poor_patches", "fallback_patches"]
METRICS = ["hd", "cd_l1", "cd_l2_x1e3", "nc", "f1", "ecd", "ef1"]

failures = []


def check(condition, message):
    if not condition:
        failures.append(message)
        print("FAIL: " + message)


def make_bin_dir(root):
    real = os.path.join(BUILD, "meshmosaic")
    evaluator = os.path.join(BUILD, "meshmosaic-eval")
    for path in (real, evaluator):
        if not os.access(path, os.X_OK):
            print("missing binary %s (build meshmosaic and meshmosaic-eval first)" % path)
            sys.exit(1)
    bin_dir = os.path.join(root, "bin")
    os.makedirs(bin_dir)
    os.symlink(os.path.abspath(evaluator), os.path.join(bin_dir, "meshmosaic-eval"))
    calls = os.path.join(root, "calls.log")
    wrapper = os.path.join(bin_dir, "meshmosaic")
    with open(wrapper, "w") as f:
        f.write("""#!/bin/sh
[ "$1" = --formats ] && exec '%s' "$@"
printf '%%s|%%s\\n' "$1" "$*" >> '%s'
case "$1" in
  *evalfail*) echo "not a mesh" > "$2"; exit 0 ;;
esac
exec '%s' "$@"
""" % (os.path.abspath(real), calls, os.path.abspath(real)))
    os.chmod(wrapper, os.stat(wrapper).st_mode | stat.S_IXUSR)
    return bin_dir, calls


def conversions(calls):
    if not os.path.exists(calls):
        return []
    with open(calls) as f:
        return [line.split("|")[0] for line in f.read().splitlines()]


def run(args, expect=0):
    proc = subprocess.run(["bash", SCRIPT] + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    check(proc.returncode == expect, "exit %d (expected %d) for %s: %s" % (proc.returncode, expect, args, proc.stderr))
    return proc


def read_results(out):
    with open(os.path.join(out, "results.csv"), newline="") as f:
        rows = list(csv.reader(f))
    check(rows and rows[0] == COLUMNS, "results.csv header %s" % (rows[0] if rows else None))
    return {r[0]: dict(zip(COLUMNS, r)) for r in rows[1:]}


def main():
    root = tempfile.mkdtemp(prefix="mm_dataset_")
    try:
        bin_dir, calls = make_bin_dir(root)
        in_dir = os.path.join(root, "in")
        os.makedirs(os.path.join(in_dir, "sub dir"))
        shutil.copy(os.path.join(DATA, "boat.obj"), os.path.join(in_dir, "boat.obj"))
        shutil.copy(os.path.join(DATA, "teapot.obj"), os.path.join(in_dir, "teapot.obj"))
        shutil.copy(os.path.join(DATA, "boat.obj"), os.path.join(in_dir, "sub dir", "boat, copy.obj"))
        shutil.copy(os.path.join(DATA, "boat.obj"), os.path.join(in_dir, "evalfail.obj"))
        with open(os.path.join(in_dir, "broken.obj"), "w") as f:
            f.write("v 0 0 0\nf 1 2 3\n")  # face index out of range
        with open(os.path.join(in_dir, "notes.txt"), "w") as f:
            f.write("not a mesh file, ignored\n")
        # Sorted (C locale): boat.obj broken.obj evalfail.obj "sub dir/boat, copy.obj" teapot.obj
        names = sorted(["boat.obj", "broken.obj", "evalfail.obj", "sub dir/boat, copy.obj", "teapot.obj"])
        out = os.path.join(root, "out")
        common = ["--bin-dir", bin_dir, "--samples", "4000", "--jobs", "2"]

        # Shard 0/2 takes list positions 0, 2, 4.
        proc = run(common + ["--shard", "0/2", "--runner", "xargs", in_dir, out, "--", "--oracle", "--quiet"])
        rows = read_results(out)
        # The bin dir has no meshmosaic-render or meshmosaic-convert: report.html is still written,
        # without pictures, after one warning line (tests/eval/report_page_test.py tests the page).
        warnings = [l for l in proc.stderr.splitlines() if "warning" in l]
        check(len(warnings) == 1 and "meshmosaic-render" in warnings[0] and "meshmosaic-convert" in warnings[0],
              "one warning for the missing report tools: %s" % warnings)
        with open(os.path.join(out, "report.html"), encoding="utf-8") as f:
            page = f.read()
        check(page.count("<tr class=") == 5 and page.count('class="row-pending"') == 2 and "<img" not in page,
              "report.html: 5 rows, 2 pending, no thumbnails")
        check(sorted(rows) == [names[0], names[2], names[4]], "shard 0/2 rows: %s" % sorted(rows))
        with open(os.path.join(out, "summary.csv")) as f:
            summary = dict(zip(*[line.rstrip("\n").split(",") for line in f]))
        check(summary["pending"] == "2", "shard 0/2 leaves 2 pending: %s" % summary)
        check(all(c.endswith("--oracle --quiet") for c in open(calls).read().splitlines()), "options after -- reach meshmosaic")

        # Shard 1/2 with the other runner when it exists.
        runner = "parallel" if shutil.which("parallel") else "xargs"
        run(common + ["--shard", "1/2", "--runner", runner, in_dir, out, "--", "--oracle", "--quiet"])
        rows = read_results(out)
        check(sorted(rows) == names, "all rows after both shards: %s" % sorted(rows))
        check(sorted(conversions(calls)) == sorted(os.path.join(in_dir, n) for n in names),
              "each mesh converted exactly once: %s" % conversions(calls))

        for name in ("boat.obj", "teapot.obj", "sub dir/boat, copy.obj"):
            r = rows[name]
            check(r["status"] == "ok", "%s ok: %s" % (name, r))
            for key in METRICS + ["seconds"]:
                check(r[key] != "" and float(r[key]) >= 0, "%s %s numeric: %r" % (name, key, r[key]))
        check(rows["teapot.obj"]["ref_faces"] == "992", "teapot faces: %s" % rows["teapot.obj"])
        # The oracle round trip quantises the mesh: the numbers come from the generated file.
        check(float(rows["teapot.obj"]["hd"]) > 0 and float(rows["teapot.obj"]["f1"]) < 1, "teapot metrics %s" % rows["teapot.obj"])
        check(rows["teapot.obj"]["watertight"] == "0", "teapot is open")
        # Fit and fallback come from meshmosaic's report, kept in reports/.
        for name in ("boat.obj", "teapot.obj"):
            check(0.8 < float(rows[name]["fit"]) <= 1, "%s fit %r" % (name, rows[name]["fit"]))
            check(rows[name]["poor_patches"] == "0" and rows[name]["fallback_patches"] == "0", "%s fallback %s" % (name, rows[name]))
            check(os.path.exists(os.path.join(out, "reports", name + ".json")), "%s report kept" % name)
        check(rows["broken.obj"]["fit"] == "", "no fit for a failed conversion: %s" % rows["broken.obj"])
        check(rows["boat.obj"]["watertight"] == "1", "boat is closed")
        check(rows["broken.obj"]["status"] == "convert_failed", "broken: %s" % rows["broken.obj"])
        check(all(rows["broken.obj"][k] == "" for k in METRICS), "failure row has empty metrics")
        check(rows["evalfail.obj"]["status"] == "eval_failed", "evalfail: %s" % rows["evalfail.obj"])
        with open(os.path.join(out, "logs", "broken.obj.log")) as f:
            check("meshmosaic: error:" in f.read(), "broken.obj log holds the error line")

        # The summary means are the means of the ok rows.
        with open(os.path.join(out, "summary.csv")) as f:
            summary = dict(zip(*[line.rstrip("\n").split(",") for line in f]))
        ok_rows = [r for r in rows.values() if r["status"] == "ok"]
        if not ok_rows:
            check(False, "no ok rows")
            ok_rows = [dict((k, "0") for k in METRICS)]
        check(summary["meshes"] == "5" and summary["ok"] == "3" and summary["failed"] == "2" and summary["pending"] == "0",
              "summary counts: %s" % summary)
        for key in METRICS:
            mean = sum(float(r[key]) for r in ok_rows) / len(ok_rows)
            check(abs(float(summary[key]) - mean) <= 1e-6 + 1e-6 * abs(mean), "summary %s %s vs %s" % (key, summary[key], mean))
        mean_fit = sum(float(r["fit"]) for r in ok_rows) / len(ok_rows)
        check(abs(float(summary["mean_fit"]) - mean_fit) <= 1e-4, "summary fit %s vs %s" % (summary["mean_fit"], mean_fit))
        check(summary["fallback_patches"] == "0", "summary fallback %s" % summary)
        check(abs(float(summary["watertight_fraction"]) - 2.0 / 3.0) < 1e-3, "watertight fraction %s" % summary)
        with open(os.path.join(out, "summary.md")) as f:
            md = f.read()
        check("| HD | CD-L1 | CD-L2 (x1e3) | NC | F1 | ECD | EF1 |" in md, "summary.md has the Table 1 columns")
        check("`broken.obj`: convert_failed" in md, "summary.md lists the failure")

        # Restart: nothing left to do, no conversion runs.
        before = len(conversions(calls))
        proc = run(common + [in_dir, out, "--", "--oracle", "--quiet"])
        check(len(conversions(calls)) == before, "a complete run converts nothing again")
        check("0 to run, 5 already done" in proc.stderr, "restart message: %s" % proc.stderr)

        # An interrupted mesh (no row) is run again, and only it.
        os.remove(os.path.join(out, "rows", "teapot.obj.csv"))
        run(common + [in_dir, out, "--", "--oracle", "--quiet"])
        new = conversions(calls)[before:]
        check(new == [os.path.join(in_dir, "teapot.obj")], "only the missing mesh reruns: %s" % new)
        check(read_results(out)["teapot.obj"]["status"] == "ok", "teapot row back")

        # --retry-failed reruns the two failures.
        before = len(conversions(calls))
        run(common + ["--retry-failed", in_dir, out, "--", "--oracle", "--quiet"])
        new = sorted(conversions(calls)[before:])
        check(new == sorted([os.path.join(in_dir, "broken.obj"), os.path.join(in_dir, "evalfail.obj")]),
              "retry-failed reruns failures only: %s" % new)

        # --require-fit's poor result (the oracle at --min-fit 1) is a poor_fit row, still evaluated.
        strict = os.path.join(root, "strict")
        run(common + [in_dir, strict, "--", "--oracle", "--quiet", "--min-fit", "1", "--require-fit"])
        rows = read_results(strict)
        check(rows["teapot.obj"]["status"] == "poor_fit", "poor_fit row: %s" % rows["teapot.obj"])
        check(rows["teapot.obj"]["f1"] != "" and int(rows["teapot.obj"]["poor_patches"]) > 0, "poor row evaluated: %s" % rows["teapot.obj"])
        with open(os.path.join(strict, "summary.csv")) as f:
            summary = dict(zip(*[line.rstrip("\n").split(",") for line in f]))
        check(summary["ok"] == "0", "poor rows are not ok: %s" % summary)

        # Other protocol settings in the same OUT_DIR are refused; --summary-only needs no protocol.
        proc = run(["--bin-dir", bin_dir, "--samples", "999", in_dir, out, "--", "--oracle", "--quiet"], expect=1)
        check("started with other settings" in proc.stderr, "protocol mismatch message: %s" % proc.stderr)
        run(["--bin-dir", bin_dir, "--summary-only", in_dir, out])

        # Usage and input errors: one line, documented exit codes.
        for bad, code in ((["--shard", "2/2"], 1), (["--shard", "x"], 1), (["--jobs", "0"], 1),
                          (["--normalize", "unit"], 1), (["--bogus"], 1)):
            proc = run(common + bad + [in_dir, out], expect=code)
            check(proc.stderr.startswith("run-dataset.sh: error: ") and proc.stderr.count("\n") == 1,
                  "one-line error for %s: %r" % (bad, proc.stderr))
        run(common + [os.path.join(root, "missing"), out], expect=2)
        empty = os.path.join(root, "empty")
        os.makedirs(empty)
        run(common + [empty, os.path.join(root, "out2")], expect=2)
        run(["--bin-dir", os.path.join(root, "nobin"), in_dir, os.path.join(root, "out3")], expect=2)
    finally:
        shutil.rmtree(root, ignore_errors=True)

    if failures:
        print("%d check(s) failed" % len(failures))
        sys.exit(1)
    print("run-dataset.sh: all checks passed")


if __name__ == "__main__":
    main()
