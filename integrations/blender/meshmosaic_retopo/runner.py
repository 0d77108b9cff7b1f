"""Running the meshmosaic command-line tool: command line, progress lines, the process itself.

Nothing here imports bpy, so it can be tested with plain Python.
"""
import atexit
import json
import os
import queue
import re
import shutil
import signal
import subprocess
import tempfile
import threading

from . import meshio

SEGMENT_MODES = ("auto", "random", "components", "none")

# With stderr not a terminal, meshmosaic prints one line per finished patch:
# "meshmosaic: patch 3/12 (id 4): 1102 input faces, ..."
_PROGRESS = re.compile(r"^meshmosaic: patch (\d+)/(\d+)\b")
_PREFIX = "meshmosaic: "


class ToolError(Exception):
    """A failure worth one line to the user, shown as is."""


def build_command(binary, input_path, output_path, model="", oracle=False, seed=0, temperature=None,
                  candidates=1, threads=0, segment="auto", color_patches=False, report_path=None):
    """The meshmosaic command line for these options.

    temperature None leaves the tool's default (0.5, or 0 with the demo model). The values are
    passed on unchecked: the tool checks them and says what is wrong in its own words. Only the
    segment mode is checked here, as labels:FILE would name faces of a file the add-on writes.
    """
    if segment not in SEGMENT_MODES:
        raise ToolError("MeshMosaic: unknown segment mode %r (one of %s)" % (segment, ", ".join(SEGMENT_MODES)))
    command = [binary, input_path, output_path]
    # The tool refuses --oracle with --model: the self-test needs no model, so a default model is dropped.
    if oracle:
        command.append("--oracle")
    elif model:
        command += ["--model", model]
    command += ["--seed", str(int(seed))]
    if temperature is not None:
        command += ["--temperature", format(float(temperature), ".6g")]
    command += ["--candidates", str(int(candidates)), "--threads", str(int(threads)), "--segment", segment]
    if color_patches:
        command.append("--color-patches")
    if report_path:
        command += ["--report", report_path]
    return command


def resolve_binary(path):
    """The absolute path of the meshmosaic executable, from a path or a name on PATH."""
    path = os.path.expanduser(path.strip()) if path else ""
    if not path:
        raise ToolError("MeshMosaic: no path to the meshmosaic binary; set it in the add-on's preferences")
    if os.sep not in path and "/" not in path:
        found = shutil.which(path)
        if not found:
            raise ToolError("MeshMosaic: %s: not found on PATH; set the path to the meshmosaic binary "
                            "in the add-on's preferences" % path)
        return found
    if not os.path.isfile(path) or not os.access(path, os.X_OK):
        raise ToolError("MeshMosaic: %s: no such executable; set the path to the meshmosaic binary "
                        "in the add-on's preferences" % path)
    return os.path.abspath(path)


def parse_progress(line):
    """(patches done, patches in all) of a per-patch line, else None."""
    match = _PROGRESS.match(line)
    if not match:
        return None
    return int(match.group(1)), int(match.group(2))


def status_text(line):
    """The status-bar text for a line of the tool: "MeshMosaic: patch 3/12 ..."."""
    if line.startswith(_PREFIX):
        line = line[len(_PREFIX):]
    return "MeshMosaic: " + line


def error_line(lines):
    """The tool's last "error:" line, as is, or None."""
    for line in reversed(lines):
        if "error:" in line:
            return line.strip()
    return None


def warning_line(lines):
    for line in reversed(lines):
        if line.startswith(_PREFIX + "warning:"):
            return line.strip()
    return None


def failure_message(lines, returncode):
    """One line for a run that failed: the tool's own error line when it printed one."""
    line = error_line(lines)
    if line:
        return line
    if returncode is not None and returncode < 0:
        message = "meshmosaic was stopped by signal %d" % -returncode
    else:
        message = "meshmosaic exited with code %s" % returncode
    last = next((l.strip() for l in reversed(lines) if l.strip()), None)
    return message + (": " + last if last else "")


# Processes still running when Python exits (Blender quitting mid-run) are stopped then.
_live = set()


@atexit.register
def _stop_live_processes():
    for process in list(_live):
        process.cancel(grace=0.5)


class Process:
    """A child process whose stderr is read line by line on a thread, so the caller never blocks."""

    def __init__(self, command):
        self.command = list(command)
        self.lines = []
        self._queue = queue.Queue()
        try:
            self._proc = subprocess.Popen(
                self.command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                text=True, encoding="utf-8", errors="replace",
                # Its own process group, so cancelling reaches a wrapper script's children too.
                start_new_session=(os.name == "posix"))
        except OSError as error:
            raise ToolError("MeshMosaic: cannot run %s: %s" % (self.command[0], error.strerror or error))
        _live.add(self)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        # Text mode splits on "\r" as well as "\n", in case a progress line is redrawn in place.
        for line in self._proc.stderr:
            line = line.rstrip("\r\n")
            self.lines.append(line)
            self._queue.put(line)
        self._proc.stderr.close()

    def new_lines(self):
        """The stderr lines read since the last call (self.lines holds them all)."""
        lines = []
        while True:
            try:
                lines.append(self._queue.get_nowait())
            except queue.Empty:
                return lines

    @property
    def returncode(self):
        return self._proc.poll()

    def running(self):
        return self._proc.poll() is None

    def wait(self, timeout=None):
        """Wait for the exit (subprocess.TimeoutExpired after timeout seconds); the return code."""
        code = self._proc.wait(timeout)
        self._finished()
        return code

    def _finished(self):
        _live.discard(self)
        # A grandchild that outlives the tool may hold stderr open: do not wait for it forever.
        self._reader.join(timeout=2.0)

    def _signal(self, sig):
        try:
            if os.name == "posix":
                os.killpg(self._proc.pid, sig)
            elif sig == signal.SIGINT:
                self._proc.terminate()
            else:
                self._proc.kill()
        except (ProcessLookupError, PermissionError):
            pass

    def cancel(self, grace=2.0):
        """Stop the process: an interrupt first (meshmosaic then removes its partial output), a kill
        when it has not stopped within grace seconds. Returns once it has exited."""
        if self._proc.poll() is None:
            self._signal(signal.SIGINT)
            try:
                self._proc.wait(grace)
            except subprocess.TimeoutExpired:
                self._signal(signal.SIGKILL if os.name == "posix" else signal.SIGTERM)
                self._proc.wait()
        self._finished()


class Job:
    """One retopology run in a temporary folder: input written by the caller, the tool run on it,
    the result read back. cleanup() removes the folder whatever happened."""

    def __init__(self, binary, options):
        self.binary = resolve_binary(binary)
        self.options = dict(options)
        build_command(self.binary, "", "", **self.options)  # a bad option fails before the folder exists
        self.workdir = tempfile.mkdtemp(prefix="meshmosaic-")
        self.input_path = os.path.join(self.workdir, "input.obj")
        # PLY, because it carries the face colours of --color-patches.
        self.output_path = os.path.join(self.workdir, "output.ply")
        self.report_path = os.path.join(self.workdir, "report.json")
        self.command = build_command(self.binary, self.input_path, self.output_path,
                                     report_path=self.report_path, **self.options)
        self.process = None
        self.progress = None  # (done, total) once the first patch is finished
        self.status = "MeshMosaic: starting"

    def start(self):
        self.process = Process(self.command)

    def update(self):
        """Read the new stderr lines; True when the status or progress changed."""
        changed = False
        for line in self.process.new_lines():
            done = parse_progress(line)
            if done:
                self.progress = done
                self.status = status_text(line)
                changed = True
        return changed

    def finished(self):
        return not self.process.running()

    def wait(self, on_line=None):
        """Run to the end, passing each stderr line to on_line as it comes."""
        while True:
            try:
                self.process.wait(timeout=0.1)
                exited = True
            except subprocess.TimeoutExpired:
                exited = False
            for line in self.process.new_lines():
                if on_line:
                    on_line(line)
            if exited:
                return

    def result(self):
        """The output mesh (vertices, faces, face colours or None) and the report (dict or None).
        ToolError with the tool's own error line when it failed."""
        self.process.wait()
        code = self.process.returncode
        if code != 0:
            raise ToolError(failure_message(self.process.lines, code))
        if not os.path.exists(self.output_path):
            raise ToolError("MeshMosaic: meshmosaic wrote no output")
        mesh = meshio.read_ply(self.output_path)
        report = None
        try:
            with open(self.report_path, encoding="utf-8") as f:
                report = json.load(f)
        except (OSError, ValueError):
            pass  # the figures are only for the summary line
        return mesh, report

    def warning(self):
        return warning_line(self.process.lines) if self.process else None

    def cancel(self):
        if self.process:
            self.process.cancel()

    def cleanup(self):
        if self.process and self.process.running():
            self.process.cancel()
        shutil.rmtree(self.workdir, ignore_errors=True)
