"""Run inside Blender by addon_test.py:

    blender -b --factory-startup --python-exit-code 1 --python addon_in_blender.py -- \
        --source SOURCE_DIR --binary BUILD_DIR/meshmosaic --work DIR \
        --fake-binary SCRIPT --fake-error LINE --spot-faces N --spot-vertices N

Installs the add-on as a user does (a zip of the folder through Preferences > Add-ons > Install),
enables it, and runs the operator on a cube, on examples/spot.obj and on inputs that fail.
Any failed check makes Blender exit with code 1.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import zipfile

import bpy

ADDON = "meshmosaic_retopo"

failures = []


def check(condition, message):
    if not condition:
        failures.append(message)
        print("FAIL: " + message)


def parse_args():
    parser = argparse.ArgumentParser()
    for name in ("--source", "--binary", "--work", "--fake-binary", "--fake-error"):
        parser.add_argument(name, required=True)
    parser.add_argument("--spot-faces", type=int, required=True)
    parser.add_argument("--spot-vertices", type=int, required=True)
    return parser.parse_args(sys.argv[sys.argv.index("--") + 1:])


def install(source, work):
    """The zip README.md tells users to make, installed and enabled through the preferences."""
    folder = os.path.join(source, "integrations", "blender")
    zip_path = os.path.join(work, ADDON + ".zip")
    with zipfile.ZipFile(zip_path, "w") as z:
        for root, dirs, files in os.walk(os.path.join(folder, ADDON)):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            for name in files:
                if not name.endswith(".pyc"):
                    path = os.path.join(root, name)
                    z.write(path, os.path.relpath(path, folder))
    check(bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True) == {'FINISHED'}, "addon_install")
    check(bpy.ops.preferences.addon_enable(module=ADDON) == {'FINISHED'}, "addon_enable")
    module = sys.modules.get(ADDON)
    check(module is not None and not os.path.abspath(module.__file__).startswith(os.path.abspath(folder)),
          "the add-on runs from its installed copy: %s" % (module and module.__file__))
    check(module is not None and module.bl_info["name"] == "MeshMosaic" and module.bl_info["category"] == "Mesh"
          and module.bl_info["blender"] == (3, 4, 0), "bl_info")
    check(hasattr(bpy.types, "OBJECT_OT_meshmosaic_retopologize"), "operator registered")
    check(hasattr(bpy.types, "VIEW3D_PT_meshmosaic"), "sidebar panel registered")
    check(bpy.ops.object.meshmosaic_retopologize.get_rna_type().name == "Retopologize (MeshMosaic)", "operator label")
    return sys.modules[ADDON + ".blender_ui"]


def preferences():
    return bpy.context.preferences.addons[ADDON].preferences


def clear_scene():
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)


def make_active(obj):
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


def snapshot(obj):
    mesh = obj.data
    return ([tuple(v.co) for v in mesh.vertices], [tuple(p.vertices) for p in mesh.polygons],
            [tuple(row) for row in obj.matrix_world], obj.name, mesh.name)


def world_bounds(obj):
    points = [obj.matrix_world @ v.co for v in obj.data.vertices]
    return [(min(p[i] for p in points), max(p[i] for p in points)) for i in range(3)]


def retopologize(*args, **options):
    """(return value or None, error message or None) of the operator."""
    try:
        return bpy.ops.object.meshmosaic_retopologize(*args, **options), None
    except RuntimeError as error:  # what a script sees of an ERROR report
        return None, str(error)


def signed_volume(mesh):
    """Positive when the faces point outwards."""
    total = 0.0
    for polygon in mesh.polygons:
        corners = [mesh.vertices[i].co for i in polygon.vertices]
        for b, c in zip(corners[1:], corners[2:]):
            total += corners[0].dot(b.cross(c)) / 6.0
    return total


def leftover_workdirs():
    return [n for n in os.listdir(tempfile.gettempdir()) if n.startswith("meshmosaic-")]


def cube_test(ui, work):
    """(a) A transformed cube: a new object beside it, the cube itself untouched."""
    clear_scene()
    bpy.ops.mesh.primitive_cube_add(size=2, location=(1, 2, 3), rotation=(0, 0, 0.4))
    cube = bpy.context.active_object
    cube.scale = (1, 1.5, 2)
    bpy.context.view_layer.update()  # matrix_world follows the new scale
    before = snapshot(cube)
    ret, error = retopologize(oracle=True, threads=2)
    check(ret == {'FINISHED'} and error is None, "cube: %s %s" % (ret, error))
    new = bpy.data.objects.get("Cube_mosaic")
    check(new is not None and new.type == 'MESH', "cube: Cube_mosaic exists")
    if new is None:
        return
    check(len(new.data.polygons) > 0, "cube: the new object has faces")
    check(ui.last_run.get("object") == new.name and ui.last_run.get("error") is None, "cube: last_run %s" % ui.last_run)
    check(bpy.context.active_object == new, "cube: the new object is active")
    check(snapshot(cube) == before, "cube: the original is unchanged")
    check(len(bpy.data.objects) == 2, "cube: one object added: %s" % list(bpy.data.objects))
    # The same shape, in world space, moved along x past the original.
    old_box, new_box = world_bounds(cube), world_bounds(new)
    size = max(hi - lo for lo, hi in old_box)
    check(new_box[0][0] > old_box[0][1], "cube: the new object lies beside the original: %s %s" % (old_box, new_box))
    width = old_box[0][1] - old_box[0][0]
    shift = new_box[0][0] - old_box[0][0]
    check(abs(shift - 1.2 * width) < 0.02 * size, "cube: offset %.3f, width %.3f" % (shift, width))
    for axis in range(3):
        for end in range(2):
            moved = new_box[axis][end] - (shift if axis == 0 else 0.0)
            check(abs(moved - old_box[axis][end]) < 0.02 * size,
                  "cube: bounds axis %d: %s vs %s" % (axis, new_box[axis], old_box[axis]))
    command = ui.last_run.get("command", [])
    check("--oracle" in command and "--model" not in command and command[command.index("--threads") + 1] == "2",
          "cube: command %s" % command)
    volume = 2 * 2 * 2 * 1.5 * 2
    check(abs(signed_volume(new.data) - volume) < 0.05 * volume, "cube: volume %.3f, expected %.3f" % (signed_volume(new.data), volume))

    # A mirrored object is written with its faces still pointing outwards.
    clear_scene()
    bpy.ops.mesh.primitive_cube_add(size=2)
    bpy.context.active_object.scale.x = -1  # the operator's own scale would be baked into the mesh
    path = os.path.join(tempfile.mkdtemp(dir=work), "mirrored.obj")
    sys.modules[ADDON + ".blender_mesh"].export_object(bpy.context, bpy.context.active_object, path)
    written = bpy.data.meshes.new("written")
    with open(path) as f:
        rows = [line.split() for line in f]
    written.from_pydata([tuple(map(float, r[1:])) for r in rows if r[0] == "v"], [],
                        [[int(i) - 1 for i in r[1:]] for r in rows if r[0] == "f"])
    check(abs(signed_volume(written) - 8.0) < 1e-4, "mirrored cube written inside out: volume %.3f" % signed_volume(written))


def spot_test(args, ui):
    """(b) examples/spot.obj through the sidebar settings: the face count the tool gives outside Blender."""
    clear_scene()
    bpy.ops.wm.obj_import(filepath=os.path.join(args.source, "examples", "spot.obj"))
    spot = bpy.data.objects["spot"]
    make_active(spot)
    settings = bpy.context.scene.meshmosaic
    settings.oracle = True
    settings.threads = 2
    settings.color_patches = True
    # Invoked, as from the menu; blender -b has no event loop, so it runs synchronously.
    ret, error = retopologize('INVOKE_DEFAULT')
    check(ret == {'FINISHED'} and error is None, "spot: %s %s" % (ret, error))
    for name in ("oracle", "threads", "color_patches"):
        settings.property_unset(name)
    new = bpy.data.objects.get("spot_mosaic")
    check(new is not None, "spot: spot_mosaic exists")
    if new is None:
        return
    command = ui.last_run.get("command", [])
    check("--color-patches" in command and "--oracle" in command, "spot: the panel's settings reach the tool: %s" % command)
    faces, vertices = len(new.data.polygons), len(new.data.vertices)
    # The same run outside Blender, on examples/spot.obj itself (addon_test.py ran it).
    check(faces == args.spot_faces and vertices == args.spot_vertices,
          "spot: %d faces %d vertices, outside Blender %d %d" % (faces, vertices, args.spot_faces, args.spot_vertices))
    report = ui.last_run.get("report") or {}
    check(report.get("output", {}).get("faces") == faces, "spot: report's output faces %s vs %d" % (report.get("output"), faces))

    # And on the very file the add-on writes, with the command line typed out here.
    blender_mesh = sys.modules[ADDON + ".blender_mesh"]
    exported = os.path.join(args.work, "spot_exported.obj")
    out_report = os.path.join(args.work, "spot_exported.json")
    blender_mesh.export_object(bpy.context, spot, exported)
    proc = subprocess.run([args.binary, exported, os.path.join(args.work, "spot_exported.ply"), "--oracle",
                           "--threads", "2", "--color-patches", "--quiet", "--report", out_report],
                          stderr=subprocess.PIPE, text=True)
    check(proc.returncode == 0, "spot: meshmosaic on the exported file: %s" % proc.stderr)
    if proc.returncode == 0:
        with open(out_report) as f:
            outside = json.load(f)["output"]["faces"]
        check(outside == faces, "spot: %d faces in Blender, %d from the exported file" % (faces, outside))

    # Per-face patch colours, on the corners.
    attribute = new.data.color_attributes.get("patch_color")
    check(attribute is not None and attribute.domain == 'CORNER', "spot: patch_color corner attribute")
    if attribute is not None:
        colours = [tuple(round(c, 3) for c in d.color_srgb) for d in attribute.data]
        check(all(len({colours[i] for i in p.loop_indices}) == 1 for p in new.data.polygons), "spot: one colour per face")
        distinct = len(set(colours))
        check(1 < distinct <= report.get("patches_total", 0), "spot: %d colours for %s patches" % (distinct, report.get("patches_total")))
    check(len(new.data.materials) == 1, "spot: a material showing the colours")
    # In world space the result matches the input (the Y-up round trip undone).
    old_box, new_box = world_bounds(spot), world_bounds(new)
    shift = new.location.x
    check(all(abs(new_box[a][e] - (shift if a == 0 else 0) - old_box[a][e]) < 0.01
              for a in range(3) for e in range(2)), "spot: bounds %s vs %s" % (new_box, old_box))


def error_tests(args, ui):
    """(c) Failures: one ERROR report with the tool's error line, no new object, nothing left behind."""
    clear_scene()
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    prefs = preferences()

    def expect_error(label, expected=None, ends=None, **options):
        count = len(bpy.data.objects)
        ret, error = retopologize(**options)
        message = ui.last_run.get("error")
        check(ret is None and error is not None, "%s: an ERROR report, got %s" % (label, ret))
        check(error is not None and message is not None and message in error and "Traceback" not in error,
              "%s: the report %r carries %r" % (label, error, message))
        if expected is not None:
            check(message == expected, "%s: %r, expected %r" % (label, message, expected))
        if ends is not None:
            check(message is not None and message.startswith("meshmosaic: error: ") and message.endswith(ends),
                  "%s: %r should end with %r" % (label, message, ends))
        check(len(bpy.data.objects) == count, "%s: no new object" % label)

    # A binary that fails as meshmosaic does.
    prefs.binary_path = args.fake_binary
    expect_error("fake failing binary", expected=args.fake_error, oracle=True)
    prefs.binary_path = args.binary

    # A mesh object with no faces.
    mesh = bpy.data.meshes.new("points")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [])
    points = bpy.data.objects.new("points", mesh)
    bpy.context.scene.collection.objects.link(points)
    make_active(points)
    expect_error("no faces", ends=": mesh has no faces", oracle=True)
    make_active(cube)

    # A bad option: a model file that does not exist.
    missing = os.path.join(args.work, "missing.mmw")
    expect_error("missing model", ends="missing.mmw: cannot open: No such file or directory", model=missing, oracle=False)

    # The default model of the preferences, when the operator names none.
    prefs.default_model = os.path.join(args.work, "default.mmw")
    expect_error("missing default model", ends="default.mmw: cannot open: No such file or directory", oracle=False)
    prefs.default_model = ""

    # No binary where the preferences say.
    prefs.binary_path = os.path.join(args.work, "no-such-meshmosaic")
    expect_error("missing binary", oracle=True)
    check("no-such-meshmosaic" in (ui.last_run.get("error") or ""), "missing binary named: %s" % ui.last_run.get("error"))
    prefs.binary_path = "no-such-meshmosaic-on-path"
    expect_error("binary not on PATH", oracle=True)
    prefs.binary_path = args.binary

    # No active mesh object: the operator is not available.
    make_active(cube)
    check(bpy.ops.object.meshmosaic_retopologize.poll(), "poll with a mesh active")
    bpy.context.view_layer.objects.active = None
    check(not bpy.ops.object.meshmosaic_retopologize.poll(), "poll without an active object")
    bpy.ops.object.camera_add()
    check(not bpy.ops.object.meshmosaic_retopologize.poll(), "poll with a camera active")
    check(not leftover_workdirs(), "temporary folders removed: %s" % leftover_workdirs())


def main():
    args = parse_args()
    ui = install(args.source, args.work)
    preferences().binary_path = args.binary
    # The oracle needs no model: the preferences' default model is not passed (the tool would refuse it).
    preferences().default_model = os.path.join(args.work, "default.mmw")
    cube_test(ui, args.work)
    preferences().default_model = ""
    spot_test(args, ui)
    error_tests(args, ui)
    check(bpy.ops.preferences.addon_disable(module=ADDON) == {'FINISHED'}, "addon_disable")
    check(not hasattr(bpy.types, "OBJECT_OT_meshmosaic_retopologize"), "operator unregistered")
    if failures:
        print("addon_in_blender: %d check(s) failed" % len(failures))
        raise SystemExit(1)
    print("addon_in_blender: all checks passed")


main()
