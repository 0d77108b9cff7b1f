"""The operator, its sidebar panel and menu entry, and the add-on preferences."""
import os

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from . import blender_mesh
from .runner import Job, ToolError, parse_progress, status_text

ADDON = __package__
CANCEL_HINT = "  (Esc or right-click cancels)"

# What the last run did, for scripts and tests: command, error (the reported line), object, report.
last_run = {}

# Runs in progress in the background; one at a time.
_running = set()

SEGMENT_ITEMS = [
    ('auto', "Auto", "Split at creases and concave edges into patches of bounded size"),
    ('random', "Random", "Patches of random shape around a mean size"),
    ('components', "Components", "One patch per connected component"),
    ('none', "None", "The whole mesh as one patch, as plain DeepMesh"),
]


def _option_properties(flags):
    """The options, shared by the scene settings (the panel) and the operator."""
    return {
        "model": StringProperty(
            name="Model File", subtype='FILE_PATH', options=flags,
            description="Model file (.mmw). Empty: the default model of the add-on's preferences, "
                        "else the tool's own default ($MESHMOSAIC_MODEL, else the demo model)"),
        "oracle": BoolProperty(
            name="Oracle", default=False, options=flags,
            description="Self-test without a network: each patch comes back as its own input "
                        "faces, requantised (--oracle)"),
        "seed": IntProperty(
            name="Seed", min=0, default=0, options=flags,
            description="Random seed; the same seed gives the same mesh at any thread count (--seed)"),
        "use_temperature": BoolProperty(
            name="Set Temperature", default=False, options=flags,
            description="Pass a sampling temperature; off: the tool's default (0.5, greedy 0 with the demo model)"),
        "temperature": FloatProperty(
            name="Temperature", min=0.0, soft_max=2.0, default=0.5, step=5, precision=2, options=flags,
            description="Sampling temperature, 0 = greedy (--temperature)"),
        "candidates": IntProperty(
            name="Candidates", min=1, max=16, default=1, options=flags,
            description="Sample this many candidates per patch and keep the best fit (--candidates)"),
        "threads": IntProperty(
            name="Threads", min=0, soft_max=64, default=0, options=flags,
            description="Worker threads, 0 = all cores (--threads)"),
        "segment": EnumProperty(
            name="Segments", items=SEGMENT_ITEMS, default='auto', options=flags,
            description="How the mesh is split into patches (--segment)"),
        "color_patches": BoolProperty(
            name="Patch Colours", default=False, options=flags,
            description="Give each face its patch's colour, as the colour attribute "
                        "\"%s\" (--color-patches)" % blender_mesh.COLOUR_ATTRIBUTE),
    }


OPTION_NAMES = tuple(_option_properties(set()))


class MeshMosaicPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON

    binary_path: StringProperty(
        name="meshmosaic Binary", subtype='FILE_PATH', default="meshmosaic",
        description="Path to the meshmosaic executable, or a name looked up on PATH")
    default_model: StringProperty(
        name="Default Model", subtype='FILE_PATH', default="",
        description="Model file used when the operator names none; empty: the tool's own default")

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "binary_path")
        layout.prop(self, "default_model")


class MeshMosaicSettings(bpy.types.PropertyGroup):
    __annotations__ = _option_properties(set())


def _preferences(context):
    addon = context.preferences.addons.get(ADDON)
    return addon.preferences if addon else None


def _path(path):
    return os.path.expanduser(bpy.path.abspath(path)) if path else ""


class OBJECT_OT_meshmosaic_retopologize(bpy.types.Operator):
    """Retopologise the active mesh object with meshmosaic into a new object beside it"""
    bl_idname = "object.meshmosaic_retopologize"
    bl_label = "Retopologize (MeshMosaic)"
    # No redo panel: redoing would rerun the tool and block Blender for the whole run.
    bl_options = {'UNDO'}

    # SKIP_SAVE: an option not given comes from the panel's settings (_fill_from_panel), not from the last run.
    __annotations__ = _option_properties({'SKIP_SAVE'})

    @classmethod
    def poll(cls, context):
        if _running:
            cls.poll_message_set("MeshMosaic is already running")
            return False
        obj = context.active_object
        if obj is None or obj.type != 'MESH':
            cls.poll_message_set("The active object must be a mesh")
            return False
        return True

    # Both paths, interactive and scripted, go through _start and _finish.

    def _start(self, context):
        prefs = _preferences(context)
        obj = context.active_object
        options = {
            "model": _path(self.model or (prefs.default_model if prefs else "")),
            "oracle": self.oracle,
            "seed": self.seed,
            "temperature": self.temperature if self.use_temperature else None,
            "candidates": self.candidates,
            "threads": self.threads,
            "segment": self.segment,
            "color_patches": self.color_patches,
        }
        last_run.clear()
        job = Job(_path(prefs.binary_path) if prefs else "meshmosaic", options)
        last_run["command"] = job.command
        try:
            self._source = obj.name
            self._x_range = blender_mesh.export_object(context, obj, job.input_path)
            job.start()
        except BaseException:
            job.cleanup()
            raise
        return job

    def _finish(self, context, job):
        result, report = job.result()
        original = bpy.data.objects.get(self._source)
        if original is None:
            raise ToolError("MeshMosaic: %s was removed during the run" % self._source)
        obj = blender_mesh.add_result(context, original, result, self._x_range)
        last_run.update(object=obj.name, report=report, error=None)
        summary = "MeshMosaic: %s: %d faces" % (obj.name, len(obj.data.polygons))
        if report:
            patches = report.get("patches_total", 0)
            summary += " in %d patch%s, fit %.2f (%s)" % (
                patches, "" if patches == 1 else "es", report.get("fit", {}).get("fit", 0.0), report.get("fit_words"))
        self.report({'INFO'}, summary)
        warning = job.warning()
        if warning:
            self.report({'WARNING'}, warning)
        return {'FINISHED'}

    def _fail(self, error):
        # Expected failures are one line already; anything else is still one line, never a traceback.
        if isinstance(error, ToolError):
            message = str(error)
        else:
            message = "MeshMosaic: %s: %s" % (type(error).__name__, error)
        last_run["error"] = message
        self.report({'ERROR'}, message)
        return {'CANCELLED'}

    def _fill_from_panel(self, context):
        """Options a caller did not give come from the scene's settings (the sidebar panel)."""
        settings = context.scene.meshmosaic
        for name in OPTION_NAMES:
            if not self.properties.is_property_set(name):
                setattr(self, name, getattr(settings, name))

    def execute(self, context):
        self._fill_from_panel(context)
        job = None
        try:
            job = self._start(context)
            job.wait(on_line=_print_progress)
            return self._finish(context, job)
        except Exception as error:
            return self._fail(error)
        finally:
            if job:
                job.cleanup()

    def invoke(self, context, event):
        self._fill_from_panel(context)
        # Without a window (blender -b) there is no event loop to drive a modal operator.
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._job = self._start(context)
        except Exception as error:
            return self._fail(error)
        _running.add(self._job)
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        self._workspace = context.workspace
        self._workspace.status_text_set(self._job.status + CANCEL_HINT)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def _end_ui(self, context):
        """Timer, progress and status text gone; safe to call twice."""
        _running.discard(self._job)
        if self._timer is None:
            return
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        self._timer = None
        wm.progress_end()
        try:
            self._workspace.status_text_set(None)
        except ReferenceError:
            pass  # the workspace was deleted meanwhile

    def modal(self, context, event):
        job = self._job
        if event.type in {'ESC', 'RIGHTMOUSE'} and event.value == 'PRESS':
            self.cancel(context)
            last_run["error"] = "Cancelled"
            self.report({'INFO'}, "Cancelled")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        try:
            if job.update():
                done, total = job.progress
                context.window_manager.progress_update(100.0 * done / max(total, 1))
                self._workspace.status_text_set(job.status + CANCEL_HINT)
            if not job.finished():
                return {'PASS_THROUGH'}
            self._end_ui(context)
            result = self._finish(context, job)
        except Exception as error:
            result = self._fail(error)
        self._end_ui(context)
        job.cleanup()
        return result

    def cancel(self, context):
        # Also called by Blender when it ends the operator itself (a file is loaded, the window closes).
        self._job.cleanup()
        self._end_ui(context)


def _print_progress(line):
    # Scripts and blender -b get the per-patch lines on the console instead of a progress bar.
    if parse_progress(line):
        print(status_text(line))


class VIEW3D_PT_meshmosaic(bpy.types.Panel):
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "MeshMosaic"
    bl_label = "MeshMosaic"

    def draw(self, context):
        settings = context.scene.meshmosaic
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        column = layout.column()
        row = column.row()
        row.active = not settings.oracle  # the self-test uses no model
        row.prop(settings, "model")
        column.prop(settings, "oracle")
        column.prop(settings, "segment")
        column.prop(settings, "seed")
        row = column.row(heading="Temperature")
        row.prop(settings, "use_temperature", text="")
        sub = row.row()
        sub.active = settings.use_temperature
        sub.prop(settings, "temperature", text="")
        column.prop(settings, "candidates")
        column.prop(settings, "threads")
        column.prop(settings, "color_patches")
        layout.operator(OBJECT_OT_meshmosaic_retopologize.bl_idname, icon='MOD_REMESH')
        if _running:
            layout.label(text="Running: Esc or right-click cancels", icon='INFO')


def _menu_entry(self, context):
    self.layout.separator()
    self.layout.operator(OBJECT_OT_meshmosaic_retopologize.bl_idname, icon='MOD_REMESH')


_classes = (MeshMosaicPreferences, MeshMosaicSettings, OBJECT_OT_meshmosaic_retopologize, VIEW3D_PT_meshmosaic)


def register():
    for cls in _classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.meshmosaic = PointerProperty(type=MeshMosaicSettings)
    bpy.types.VIEW3D_MT_object.append(_menu_entry)


def unregister():
    bpy.types.VIEW3D_MT_object.remove(_menu_entry)
    del bpy.types.Scene.meshmosaic
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
