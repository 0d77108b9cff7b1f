"""examples/run-dataset.sh's report.html, looked at in headless Chromium from disk (file://).

Runs the script (meshmosaic --oracle, the self-test mode that needs no model) on a temporary folder
of three meshes: two good ones, one with a name that needs escaping in HTML, and one that fails
to convert. Then tests/node/check_report.mjs opens the page: no console or page errors, no
request off the disk, one row per mesh, sorting, and the first mesh's 3D view drawn for its input
and its output. Here: the page's files and pictures are where the page looks for them, no http(s)
reference, names escaped, the failure row shows its error line (the one summary.md shows),
--summary-only shows a mesh with no row as pending, and the checker fails on a page with a
JavaScript error. Skips (exit 0) where node, Chromium or the npm packages are missing.
"""
import hashlib
import html
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

BUILD = os.environ.get("MESHMOSAIC_BUILD_DIR", "build/release")
SOURCE = os.environ.get("MESHMOSAIC_SOURCE_DIR", os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
SCRIPT = os.path.join(SOURCE, "examples", "run-dataset.sh")
DATA = os.path.join(SOURCE, "tests", "data")
NODE_DIR = os.path.join(SOURCE, "tests", "node")
CHECKER = os.path.join(NODE_DIR, "check_report.mjs")
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")
TOOLS = ("meshmosaic", "meshmosaic-eval", "meshmosaic-render", "meshmosaic-convert")

GOOD = "bunny.obj"  # 3674 faces: sorted as text, it would come before the 992 of the teapot
ODD = 'sub/tea <pot> & "q\'s".obj'  # needs escaping in text and in attributes
BROKEN = "zz broken.obj"
NAMES = [GOOD, ODD, BROKEN]  # list order (C locale)

failures = []


def check(condition, message):
    if not condition:
        failures.append(message)
        print("FAIL: " + message)
    return condition


def skip(why):
    print("skip: " + why)
    sys.exit(0)


def mesh_id(name):
    return hashlib.sha1(name.encode()).hexdigest()[:16]


def error_line(log):
    """The failure's line as summary.md takes it from logs/MESH.log."""
    with open(log, errors="replace") as f:
        lines = [l.rstrip("\n") for l in f if not l.startswith("## ") and "error" in l.lower()]
    return lines[-1] if lines else ""


def row_html(page, name):
    match = re.search(r'<tr [^>]*data-name="%s"[^>]*>.*?</tr>' % re.escape(html.escape(name, quote=True)), page, re.S)
    return match.group(0) if match else ""


def run_checker(report, names):
    proc = subprocess.run(["node", CHECKER, report] + names, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, timeout=180)
    return proc.returncode, proc.stdout


def main():
    if shutil.which("node") is None:
        skip("node not found")
    if not os.access(CHROMIUM, os.X_OK):
        skip(CHROMIUM + " not found")
    if not os.path.isdir(os.path.join(NODE_DIR, "node_modules", "playwright-core")):
        skip("tests/node/node_modules/playwright-core missing (npm ci --prefix tests/node)")
    if not os.path.isfile(os.path.join(SOURCE, "examples", "report", "node_modules", "three", "build", "three.min.js")):
        skip("examples/report/node_modules/three missing (npm ci --prefix examples/report)")
    for tool in TOOLS:
        if not os.access(os.path.join(BUILD, tool), os.X_OK):
            print("missing binary %s (build it first)" % os.path.join(BUILD, tool))
            sys.exit(1)

    root = tempfile.mkdtemp(prefix="mm_report_")
    try:
        in_dir = os.path.join(root, "in")
        os.makedirs(os.path.join(in_dir, "sub"))
        shutil.copy(os.path.join(DATA, "bunny.obj"), os.path.join(in_dir, GOOD))
        shutil.copy(os.path.join(DATA, "teapot.obj"), os.path.join(in_dir, ODD))
        with open(os.path.join(in_dir, BROKEN), "w") as f:
            f.write("v 0 0 0\nf 1 2 3\n")  # face index out of range: unreadable
        out = os.path.join(root, "out")

        started = time.time()
        proc = subprocess.run(["bash", SCRIPT, "--bin-dir", BUILD, "--samples", "2000", "--jobs", "2", in_dir, out,
                               "--", "--oracle", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        print("run-dataset.sh: %.1f s" % (time.time() - started))
        check(proc.returncode == 0, "run-dataset.sh exit %d: %s" % (proc.returncode, proc.stderr))
        check("warning" not in proc.stderr, "no warning with every tool present: %s" % proc.stderr)

        report = os.path.join(out, "report.html")
        if not check(os.path.isfile(report), "report.html written"):
            sys.exit(1)
        with open(report, encoding="utf-8") as f:
            page = f.read()

        # Everything the page loads is beside it, nothing from a network.
        check(re.search(r"https?://", page) is None, "report.html holds no http(s) reference")
        check(re.search(r'<script[^>]*type="module"', page) is None, "classic scripts only")
        for src in re.findall(r'<(?:script|link|img)[^>]*(?:src|href)="([^"]+)"', page):
            check(os.path.isfile(os.path.join(out, html.unescape(src))), "%s exists beside the page" % src)
        for name in (GOOD, ODD):
            ident = mesh_id(name)
            check(os.path.isfile(os.path.join(out, "report", "thumbs", ident + ".png")), "thumbnail of %s" % name)
            check(os.path.isfile(os.path.join(out, "report", "data", ident + ".js")), "3D data of %s" % name)
        check(not os.path.exists(os.path.join(out, "report", "data", mesh_id(BROKEN) + ".js")),
              "no 3D data for an unreadable input")
        check(not [n for n in os.listdir(os.path.join(out, "report", "data")) if n.startswith(".")],
              "no temporary left in report/data")

        # Escaping: the odd name only in escaped form.
        check("tea <pot>" not in page and html.escape(ODD, quote=True) in page, "the mesh name is escaped")

        # The failure row shows its error line, the same as summary.md.
        why = error_line(os.path.join(out, "logs", BROKEN + ".log"))
        check(why.startswith("meshmosaic: error:"), "broken mesh's log holds the error line: %r" % why)
        broken_row = row_html(page, BROKEN)
        check('<div class="why">%s</div>' % html.escape(why, quote=True) in broken_row,
              "the failure row shows the error line: %s" % broken_row[:400])
        check("convert_failed" in broken_row and 'class="view"' not in broken_row, "failure row: status, no 3D view")
        with open(os.path.join(out, "summary.md")) as f:
            check(why in f.read(), "summary.md shows the same error line")

        # The page in Chromium.
        started = time.time()
        code, text = run_checker(report, NAMES)
        print(text, end="")
        print("check_report.mjs: %.1f s" % (time.time() - started))
        check(code == 0, "check_report.mjs passes (exit %d)" % code)

        # --summary-only: a mesh with no row is pending.
        os.remove(os.path.join(out, "rows", ODD + ".csv"))
        proc = subprocess.run(["bash", SCRIPT, "--bin-dir", BUILD, "--summary-only", in_dir, out],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        check(proc.returncode == 0, "--summary-only exit %d: %s" % (proc.returncode, proc.stderr))
        with open(report, encoding="utf-8") as f:
            page = f.read()
        check(page.count("<tr class=") == 3, "3 rows after --summary-only")
        check('class="row-pending"' in row_html(page, ODD), "a mesh with no row is pending")

        # The checker sees a JavaScript error (here in a copy of the page's folder).
        broken = os.path.join(root, "broken")
        shutil.copytree(out, broken)
        with open(os.path.join(broken, "report", "report.js"), "a") as f:
            f.write("\nthrow new Error('injected by the test');\n")
        code, text = run_checker(os.path.join(broken, "report.html"), NAMES)
        check(code != 0 and "injected by the test" in text, "check_report.mjs fails on a page error: %s" % text)
    finally:
        shutil.rmtree(root, ignore_errors=True)

    if failures:
        print("%d check(s) failed" % len(failures))
        sys.exit(1)
    print("report page: all checks passed")


if __name__ == "__main__":
    main()
