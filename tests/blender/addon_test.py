"""The Blender add-on (integrations/blender/meshmosaic_retopo).

First its parts that do not need Blender, in plain Python: the command line built from the options
(and that the real meshmosaic accepts it), progress and error lines, the PLY reader and OBJ writer,
a run read back, and cancelling a process that keeps running. Then, when blender is installed,
addon_in_blender.py inside `blender -b`: the add-on installed from a zip, run on a cube and on
examples/spot.obj, and on inputs that fail.
"""
import json
import os
import shutil
import signal
import stat
import struct
import subprocess
import sys
import tempfile
import time

BUILD = os.path.abspath(os.environ.get("MESHMOSAIC_BUILD_DIR", "build/release"))
SOURCE = os.path.abspath(os.environ.get("MESHMOSAIC_SOURCE_DIR", os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))))
BINARY = os.path.join(BUILD, "meshmosaic")
SPOT = os.path.join(SOURCE, "examples", "spot.obj")
BOAT = os.path.join(SOURCE, "tests", "data", "boat.obj")
FAKE_ERROR = "meshmosaic: error: x.obj: no faces"

sys.dont_write_bytecode = True  # no __pycache__ in the add-on's source folder
sys.path.insert(0, os.path.join(SOURCE, "integrations", "blender"))
from meshmosaic_retopo import meshio, runner  # noqa: E402  (no bpy needed)

failures = []


def check(condition, message):
    if not condition:
        failures.append(message)
        print("FAIL: " + message)


def write_script(path, body):
    with open(path, "w") as f:
        f.write("#!/bin/sh\n" + body)
    os.chmod(path, os.stat(path).st_mode | stat.S_IXUSR)
    return path


def command_tests(root):
    default = runner.build_command("mm", "in.obj", "out.ply")
    check(default == ["mm", "in.obj", "out.ply", "--seed", "0", "--candidates", "1", "--threads", "0",
                      "--segment", "auto"], "default command %s" % default)
    full = runner.build_command("mm", "in.obj", "out.ply", model="m.mmw", seed=7, temperature=0.30000001192092896,
                                candidates=4, threads=2, segment="components", color_patches=True, report_path="r.json")
    check(full == ["mm", "in.obj", "out.ply", "--model", "m.mmw", "--seed", "7", "--temperature", "0.3",
                   "--candidates", "4", "--threads", "2", "--segment", "components", "--color-patches",
                   "--report", "r.json"], "full command %s" % full)
    oracle = runner.build_command("mm", "a", "b", model="m.mmw", oracle=True, temperature=0.0)
    check("--oracle" in oracle and "--model" not in oracle, "the oracle drops the model: %s" % oracle)
    check(oracle[oracle.index("--temperature") + 1] == "0", "temperature 0 is passed: %s" % oracle)
    try:
        runner.build_command("mm", "a", "b", segment="labels")
        check(False, "an unknown segment mode is refused")
    except runner.ToolError as error:
        check("labels" in str(error), "segment error %s" % error)

    # The real tool takes every flag the add-on passes, each segment mode, at their edges.
    for i, segment in enumerate(runner.SEGMENT_MODES):
        out = os.path.join(root, "boat_%s.ply" % segment)
        command = runner.build_command(BINARY, BOAT, out, oracle=True, seed=3 + i, temperature=0.7 * i,
                                       candidates=(1, 2, 1, 16)[i], threads=1 + i % 2, segment=segment,
                                       color_patches=i % 2 == 0, report_path=out + ".json")
        proc = subprocess.run(command + ["--quiet"], stderr=subprocess.PIPE, text=True)
        check(proc.returncode == 0 and os.path.exists(out), "meshmosaic takes %s: %s" % (command, proc.stderr))
    proc = subprocess.run(runner.build_command(BINARY, BOAT, os.path.join(root, "x.ply"), oracle=True, candidates=17),
                          stderr=subprocess.PIPE, text=True)
    check(proc.returncode == 1 and runner.error_line(proc.stderr.splitlines()) == "meshmosaic: error: --candidates must be in [1, 16]",
          "a bad value is the tool's to report: %s" % proc.stderr)

    # Finding the binary.
    check(runner.resolve_binary(BINARY) == BINARY, "resolve an absolute path")
    check(runner.resolve_binary("sh") == shutil.which("sh"), "resolve a name on PATH")
    for bad in ("", "no-such-meshmosaic-xyz", os.path.join(root, "missing", "meshmosaic"), BOAT):
        try:
            runner.resolve_binary(bad)
            check(False, "resolve_binary(%r) fails" % bad)
        except runner.ToolError as error:
            check(str(error).startswith("MeshMosaic: ") and "preferences" in str(error), "binary error %s" % error)


def line_tests():
    line = "meshmosaic: patch 3/12 (id 4): 1102 input faces, 0 boundary faces, 3825 tokens, 1102 faces, eos, fit 1.00, 0.00s"
    check(runner.parse_progress(line) == (3, 12), "progress of %s" % line)
    check(runner.status_text(line) == "MeshMosaic: patch 3/12 (id 4): 1102 input faces, 0 boundary faces, "
          "3825 tokens, 1102 faces, eos, fit 1.00, 0.00s", "status %s" % runner.status_text(line))
    for other in ("meshmosaic: using the built-in demo model /x/demo.mmw, ...", "meshmosaic: error: a: b",
                  "meshmosaic: patch x/12", "  meshmosaic: patch 1/2", "meshmosaic: patches 1/2", ""):
        check(runner.parse_progress(other) is None, "no progress in %r" % other)
    lines = ["meshmosaic: patch 1/2 (id 0): ...", "meshmosaic: error: first", "meshmosaic: error: in.obj: no faces", ""]
    check(runner.error_line(lines) == "meshmosaic: error: in.obj: no faces", "last error line")
    check(runner.failure_message(lines, 2) == "meshmosaic: error: in.obj: no faces", "failure is the error line")
    check(runner.failure_message(["meshmosaic: patch 1/2 x"], -9) == "meshmosaic was stopped by signal 9: meshmosaic: patch 1/2 x",
          "failure by signal: %s" % runner.failure_message(["meshmosaic: patch 1/2 x"], -9))
    check(runner.failure_message([], 4) == "meshmosaic exited with code 4", "failure without lines")
    check(runner.warning_line(["meshmosaic: warning: poor", "meshmosaic: x"]) == "meshmosaic: warning: poor", "warning line")


def mesh_file_tests(root):
    # OBJ out, with polygons of any size, read by the tool.
    obj = os.path.join(root, "polygons.obj")
    vertices = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2.5, 0.5, 0), (2, 1, 0), (0.123456789, 1e-7, -3)]
    meshio.write_obj(obj, vertices, [(0, 1, 2, 3), (1, 4, 5, 6, 2), (0, 3, 7)])
    with open(obj) as f:
        text = f.read()
    check("f 1 2 3 4\n" in text and "f 2 5 6 7 3\n" in text and "v 0.123456789 1e-07 -3\n" in text,
          "OBJ text %r" % text)
    proc = subprocess.run([BINARY, obj, os.path.join(root, "polygons.ply"), "--oracle", "--quiet", "--threads", "1"],
                          stderr=subprocess.PIPE, text=True)
    check(proc.returncode == 0, "meshmosaic reads the OBJ: %s" % proc.stderr)

    # PLY in: ascii with mixed polygons and float colours, binary big-endian, and broken files.
    ascii_ply = os.path.join(root, "ascii.ply")
    with open(ascii_ply, "w") as f:
        f.write("ply\nformat ascii 1.0\ncomment x\nelement vertex 5\nproperty float x\nproperty float y\n"
                "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
                "element face 2\nproperty list uchar int vertex_indices\nproperty float red\n"
                "property float green\nproperty float blue\nelement edge 1\nproperty int vertex1\n"
                "property int vertex2\nend_header\n0 0 0 1 2 3\n1 0 0 1 2 3\n1 1 0 1 2 3\n0 1 0 1 2 3\n"
                "2 0.5 0 1 2 3\n4 0 1 2 3 0.5 0 1\n3 1 4 2 1 0.25 0\n0 1\n")
    v, faces, colours = meshio.read_ply(ascii_ply)
    check(len(v) == 5 and v[4] == (2.0, 0.5, 0.0), "ascii vertices %s" % v)
    check(faces == [(0, 1, 2, 3), (1, 4, 2)] and colours == [(0.5, 0.0, 1.0), (1.0, 0.25, 0.0)],
          "ascii faces %s %s" % (faces, colours))
    big = os.path.join(root, "big.ply")
    with open(big, "wb") as f:
        f.write(b"ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
                b"property double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n")
        for p in ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)):
            f.write(struct.pack(">3d", *p))
        f.write(struct.pack(">B4I", 4, 3, 2, 1, 0))
    check(meshio.read_ply(big) == ([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [(3, 2, 1, 0)], None),
          "big-endian PLY %s" % (meshio.read_ply(big),))
    with open(big, "rb") as f:
        data = f.read()
    for name, broken in (("truncated", data[:-3]), ("index", data[:-4] + struct.pack(">I", 9)), ("not ply", b"obj\n")):
        path = os.path.join(root, "broken.ply")
        with open(path, "wb") as f:
            f.write(broken)
        try:
            meshio.read_ply(path)
            check(False, "%s PLY refused" % name)
        except ValueError:
            pass


def job_tests(root):
    # A real run read back as the add-on does, progress followed as the modal timer would.
    job = runner.Job(BINARY, dict(oracle=True, threads=2, color_patches=True))
    try:
        shutil.copy(SPOT, job.input_path)
        job.start()
        seen = []
        while not job.finished():
            if job.update():
                seen.append(job.progress)
            time.sleep(0.02)
        job.update()
        (vertices, faces, colours), report = job.result()
        seen.append(job.progress)
        total = report["patches_total"]
        check(seen[-1] == (total, total) and all(t == total for _, t in seen), "progress %s of %d patches" % (seen, total))
        check(job.status.startswith("MeshMosaic: patch %d/%d " % (total, total)), "status %s" % job.status)
        check(len(faces) == report["output"]["faces"] and len(vertices) == report["output"]["vertices"],
              "read back %d faces, report %s" % (len(faces), report["output"]))
        check(colours is not None and len(colours) == len(faces) and 1 < len(set(colours)) <= total,
              "patch colours %d distinct" % len(set(colours or [])))
    finally:
        job.cleanup()
    check(not os.path.exists(job.workdir), "the job's folder is removed")

    # A failing run: the tool's own error line.
    job = runner.Job(BINARY, dict(oracle=True))
    try:
        with open(job.input_path, "w") as f:
            f.write("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
        job.start()
        job.wait()
        job.result()
        check(False, "a mesh without faces fails")
    except runner.ToolError as error:
        check(str(error) == "meshmosaic: error: %s: mesh has no faces" % job.input_path, "error %s" % error)
    finally:
        job.cleanup()


def cancel_tests(root):
    # A stand-in for a long run: cancelled at once.
    start = time.time()
    process = runner.Process(["sleep", "30"])
    time.sleep(0.2)
    check(process.running(), "sleep runs")
    process.cancel()
    check(not process.running() and process.returncode != 0 and time.time() - start < 3,
          "sleep cancelled in %.1f s, code %s" % (time.time() - start, process.returncode))

    # One that ignores the interrupt, in a wrapper script: killed after the grace time, children too.
    script = write_script(os.path.join(root, "stubborn.sh"), "trap '' INT\necho 'meshmosaic: patch 1/9 (id 0): x' >&2\nsleep 30\necho never >&2\n")
    process = runner.Process([script])
    time.sleep(0.3)
    start = time.time()
    process.cancel(grace=0.5)
    elapsed = time.time() - start
    check(not process.running() and elapsed < 2.5, "stubborn process killed in %.1f s" % elapsed)
    check(not process._reader.is_alive(), "its sleep is gone too (stderr closed)")
    check(process.lines == ["meshmosaic: patch 1/9 (id 0): x"], "lines before the cancel %s" % process.lines)

    # Cancelling a job removes its folder; a missing program is one line.
    job = runner.Job(write_script(os.path.join(root, "slow.sh"), "sleep 30\n"), {})
    job.start()
    job.cancel()
    job.cleanup()
    check(not os.path.exists(job.workdir), "a cancelled job's folder is removed")
    try:
        runner.Process([os.path.join(root, "nothing-here")])
        check(False, "a missing program fails")
    except runner.ToolError as error:
        check(str(error).startswith("MeshMosaic: cannot run "), "missing program %s" % error)


def blender_tests(root):
    blender = shutil.which("blender")
    if not blender:
        print("skip: blender not found")
        return
    # The tool outside Blender on the same mesh, for the face count the add-on must give.
    report = os.path.join(root, "spot.json")
    proc = subprocess.run([BINARY, SPOT, os.path.join(root, "spot.ply"), "--oracle", "--threads", "2", "--quiet",
                           "--color-patches", "--report", report], stderr=subprocess.PIPE, text=True)
    check(proc.returncode == 0, "meshmosaic on spot.obj: %s" % proc.stderr)
    with open(report) as f:
        output = json.load(f)["output"]
    fake = write_script(os.path.join(root, "fake-meshmosaic"),
                        "echo 'meshmosaic: patch 1/2 (id 0): 1 input faces' >&2\necho '%s' >&2\nexit 2\n" % FAKE_ERROR)
    work = os.path.join(root, "work")
    temp = os.path.join(root, "tmp")
    os.makedirs(work)
    os.makedirs(temp)
    # Blender's user folders and temporary files in the test's folder: the user's own stay untouched.
    env = dict(os.environ, BLENDER_USER_SCRIPTS=os.path.join(root, "user", "scripts"),
               BLENDER_USER_CONFIG=os.path.join(root, "user", "config"), TMPDIR=temp, OMP_WAIT_POLICY="passive")
    script = os.path.join(SOURCE, "tests", "blender", "addon_in_blender.py")
    command = [blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", script, "--",
               "--source", SOURCE, "--binary", BINARY, "--work", work, "--fake-binary", fake,
               "--fake-error", FAKE_ERROR, "--spot-faces", str(output["faces"]), "--spot-vertices", str(output["vertices"])]
    start = time.time()
    try:
        proc = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, timeout=180)
    except subprocess.TimeoutExpired as error:
        check(False, "blender timed out: %s" % error.output)
        return
    log = proc.stdout
    check(proc.returncode == 0, "blender exit %d" % proc.returncode)
    check("addon_in_blender: all checks passed" in log, "the Blender script ran to the end")
    check("Traceback" not in log, "no traceback in Blender's output")
    check(os.path.exists(os.path.join(root, "user", "scripts", "addons", "meshmosaic_retopo", "__init__.py")),
          "installed into the user's add-ons folder")
    if failures:
        print(log)
    print("blender part: %.1f s" % (time.time() - start))
    modal_tests(root, blender, env, fake, output["faces"])


def modal_tests(root, blender, env, fake, spot_faces):
    """The interactive, modal path, in a real window: only where xvfb-run gives one."""
    xvfb = shutil.which("xvfb-run")
    if not xvfb:
        print("skip: xvfb-run not found (the interactive part)")
        return
    slow = write_script(os.path.join(root, "slow-meshmosaic"),
                        "i=1\nwhile [ $i -le 10 ]; do\n  echo \"meshmosaic: patch $i/10 (id $i): 10 input faces\" >&2\n"
                        "  sleep 0.3\n  i=$((i + 1))\ndone\nsleep 30\n")
    script = os.path.join(SOURCE, "tests", "blender", "modal_in_blender.py")
    command = [xvfb, "-a", "-s", "-screen 0 1280x800x24", blender, "--factory-startup", "--enable-event-simulate",
               "--python", script, "--", "--binary", BINARY, "--slow-binary", slow, "--fake-binary", fake,
               "--fake-error", FAKE_ERROR, "--spot", SPOT, "--spot-faces", str(spot_faces)]
    start = time.time()
    # Its own process group: on a timeout, Xvfb and Blender go with xvfb-run.
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    try:
        log, _ = proc.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        log, _ = proc.communicate()
        check(False, "interactive blender timed out")
    if "modal_in_blender: started" not in log:
        # No window (no OpenGL under Xvfb, say): nothing about the add-on to judge.
        print("skip: blender did not start under xvfb-run (exit %s): %s" % (proc.returncode, log[-500:]))
        return
    check("modal_in_blender: all checks passed" in log, "the interactive script passed")
    check("Traceback" not in log, "no traceback in the interactive Blender's output")
    if "modal_in_blender: all checks passed" not in log or "Traceback" in log:
        print(log)
    print("interactive part: %.1f s" % (time.time() - start))


def main():
    if not os.access(BINARY, os.X_OK):
        print("missing binary %s (build meshmosaic first)" % BINARY)
        sys.exit(1)
    root = tempfile.mkdtemp(prefix="mm_blender_")
    try:
        command_tests(root)
        line_tests()
        mesh_file_tests(root)
        job_tests(root)
        cancel_tests(root)
        blender_tests(root)
    finally:
        shutil.rmtree(root, ignore_errors=True)

    if failures:
        print("%d check(s) failed" % len(failures))
        sys.exit(1)
    print("blender add-on: all checks passed")


if __name__ == "__main__":
    main()
