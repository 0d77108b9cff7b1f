"""Run inside an interactive Blender (under xvfb-run, with --enable-event-simulate) by addon_test.py:

    blender --factory-startup --enable-event-simulate --python modal_in_blender.py -- \
        --binary BUILD_DIR/meshmosaic --slow-binary SCRIPT --fake-binary SCRIPT --fake-error LINE \
        --spot OBJ --spot-faces N

The operator invoked as from the menu runs modally: progress from the per-patch lines, Esc and
right-click cancel, a run that finishes adds its object, a failing one reports the tool's error
line. The add-on is the one addon_in_blender.py installed. Blender's own event loop drives the
steps below from a timer; the last line printed says whether every check passed.
"""
import argparse
import os
import sys
import time

import bpy

ADDON = "meshmosaic_retopo"
DEADLINE = 90.0  # seconds for the whole script

failures = []


def check(condition, message):
    if not condition:
        failures.append(message)
        print("FAIL: " + message, flush=True)


args = argparse.ArgumentParser()
for name in ("--binary", "--slow-binary", "--fake-binary", "--fake-error", "--spot"):
    args.add_argument(name, required=True)
args.add_argument("--spot-faces", type=int, required=True)
args = args.parse_args(sys.argv[sys.argv.index("--") + 1:])

print("modal_in_blender: started", flush=True)
bpy.ops.preferences.addon_enable(module=ADDON)
ui = sys.modules[ADDON + ".blender_ui"]
prefs = bpy.context.preferences.addons[ADDON].preferences
window = bpy.context.window_manager.windows[0]
start = time.time()


def invoke(**options):
    area = next(a for a in window.screen.areas if a.type == 'VIEW_3D')
    region = next(r for r in area.regions if r.type == 'WINDOW')
    with bpy.context.temp_override(window=window, area=area, region=region):
        return bpy.ops.object.meshmosaic_retopologize('INVOKE_DEFAULT', **options)


def running_job():
    return next(iter(ui._running), None)


def info_log():
    """The reports as Blender's Info editor lists them."""
    area = next(a for a in window.screen.areas if a.type in ('INFO', 'DOPESHEET_EDITOR'))
    area.type = 'INFO'
    region = next(r for r in area.regions if r.type == 'WINDOW')
    with bpy.context.temp_override(window=window, area=area, region=region):
        bpy.ops.info.select_all(action='SELECT')
        bpy.ops.info.report_copy()
    return bpy.context.window_manager.clipboard.splitlines()


def cancel_steps(event_type):
    """Start a slow run, wait for its second patch, cancel it with event_type."""
    def begin():
        prefs.binary_path = args.slow_binary
        check(invoke(oracle=True) == {'RUNNING_MODAL'}, "%s: the run goes on in the background" % event_type)
        check(not bpy.ops.object.meshmosaic_retopologize.poll(), "%s: one run at a time" % event_type)
        state["job"] = running_job()

    def wait_and_cancel():
        job = state["job"]
        if job is None or not job.progress or job.progress[0] < 2:
            return False
        check(job.progress[1] == 10 and job.status.startswith("MeshMosaic: patch "), "progress %s %s" % (job.progress, job.status))
        state["objects"] = len(bpy.data.objects)
        window.event_simulate(type=event_type, value='PRESS')
        state["cancelled_at"] = time.time()
        return True

    def after():
        job = state["job"]
        if running_job() and time.time() - state["cancelled_at"] < 5:
            return False
        check(running_job() is None and not job.process.running(), "%s: the process is stopped" % event_type)
        check(time.time() - state["cancelled_at"] < 5, "%s: stopped quickly" % event_type)
        check(not os.path.exists(job.workdir), "%s: the temporary folder is removed" % event_type)
        check(ui.last_run.get("error") == "Cancelled", "%s: last_run %s" % (event_type, ui.last_run.get("error")))
        check(len(bpy.data.objects) == state["objects"], "%s: no new object" % event_type)
        check(bpy.ops.object.meshmosaic_retopologize.poll(), "%s: the operator is available again" % event_type)
    return [begin, wait_and_cancel, after]


def spot_begin():
    prefs.binary_path = args.binary
    bpy.ops.wm.obj_import(filepath=args.spot)
    spot = bpy.data.objects["spot"]
    bpy.context.view_layer.objects.active = spot
    check(invoke(oracle=True, threads=2, color_patches=True) == {'RUNNING_MODAL'}, "spot: modal run")


def spot_done():
    if running_job():
        return False
    new = bpy.data.objects.get("spot_mosaic")
    check(new is not None and len(new.data.polygons) == args.spot_faces,
          "spot: %s faces, expected %d" % (new and len(new.data.polygons), args.spot_faces))
    check(ui.last_run.get("error") is None, "spot: no error: %s" % ui.last_run.get("error"))
    check(new is not None and new.data.color_attributes.get("patch_color") is not None, "spot: patch colours")
    return True


def fail_begin():
    prefs.binary_path = args.fake_binary
    bpy.context.view_layer.objects.active = bpy.data.objects["spot"]
    state["objects"] = len(bpy.data.objects)
    check(invoke(oracle=True) == {'RUNNING_MODAL'}, "failing binary: modal run")


def fail_done():
    if running_job():
        return False
    check(ui.last_run.get("error") == args.fake_error, "failing binary: %s" % ui.last_run.get("error"))
    check(len(bpy.data.objects) == state["objects"], "failing binary: no new object")
    return True


def log_check():
    log = info_log()
    check(log.count("Cancelled") == 2, "the Info log has both cancels: %s" % log)
    check(args.fake_error in log, "the Info log has the tool's error line: %s" % log)
    check(any(line.startswith("MeshMosaic: spot_mosaic: %d faces" % args.spot_faces) for line in log),
          "the Info log has the summary: %s" % log)


def undo_check():
    # The finished run is one undo step.
    area = next(a for a in window.screen.areas if a.type == 'VIEW_3D')
    with bpy.context.temp_override(window=window, area=area):
        bpy.ops.ed.undo()
    check("spot_mosaic" not in bpy.data.objects, "undo removes the new object: %s" % list(bpy.data.objects.keys()))


state = {}
steps = cancel_steps('ESC') + cancel_steps('RIGHTMOUSE') + [spot_begin, spot_done, fail_begin, fail_done, log_check,
                                                           undo_check]


def tick():
    if steps and time.time() - start > DEADLINE:
        check(False, "timed out at step %s" % steps[0].__name__)
        steps.clear()
    if steps:
        try:
            if steps[0]() is not False:  # False: still waiting
                steps.pop(0)
        except Exception as error:  # a broken step ends the script instead of stopping the timer
            check(False, "step %s: %s: %s" % (steps[0].__name__, type(error).__name__, error))
            steps.clear()
        return 0.1
    print("modal_in_blender: %s" % ("%d check(s) failed" % len(failures) if failures else "all checks passed"), flush=True)
    bpy.ops.wm.quit_blender()
    return None


bpy.app.timers.register(tick, first_interval=0.5)
