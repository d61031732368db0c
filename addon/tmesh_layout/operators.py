"""The operator ``object.tmesh_layout``: modal with a worker thread when invoked from the UI, synchronous when
executed from scripts (same job code, see job.py)."""

import json
import traceback

import bpy

from . import job as job_mod
from . import mesh_io, options_map, panel, properties
from .properties import settings_dict


def _settings_values(context):
    return settings_dict(context.scene.tmesh_layout)


def operator_values(operator, context):
    """The settings of one operator call: the properties the call set (a script's keyword arguments, the redo panel,
    an earlier invoke) and, for the others, the Scene's values (the panel)."""
    scene = _settings_values(context)
    return {key: getattr(operator, key) if operator.properties.is_property_set(key) else scene[key] for key in scene}


def _error_types():
    try:
        return job_mod.job_errors()
    except job_mod.NativeModuleMissing:
        return (job_mod.NativeModuleMissing, ValueError, KeyError)


def layout_source(context):
    """The object the operator lays out: the active mesh or, when that is a T-mesh result, the source it was made from
    (so that changing a setting and running again redoes the source's layout, as the redo panel would)."""
    obj = context.active_object
    name = obj.get(job_mod.PROP_SOURCE) if obj is not None else None
    source = bpy.data.objects.get(name) if isinstance(name, str) else None
    return source if source is not None and source.type == "MESH" else obj


def show_result(context, result, source):
    """The result becomes the active object and the only selected one; the source it covers is hidden (eye icon)."""
    for obj in context.selected_objects:
        obj.select_set(False)
    result.select_set(True)
    context.view_layer.objects.active = result
    try:
        source.hide_set(True)
    except RuntimeError:  # not in the active view layer
        pass


def execute_layout(context, report, progress=None, outcome=None, values=None):
    """The synchronous operator body, also called by the headless scripts and the tests.

    ``report(type_set, message)`` is the operator's report (a recorder in scripts and tests); ``progress``
    replaces the job's progress callback; ``outcome`` (a dict, optional) receives "result_object" and
    "native_result" on success, "error" (the exception) on failure; ``values`` are the settings (default: the Scene's).
    Returns {'FINISHED'} or {'CANCELLED'}; on failure nothing is created."""
    source = layout_source(context)
    errors = _error_types()
    if values is None:
        values = _settings_values(context)
    try:
        result, res = job_mod.run_sync(context, source, values, progress)
    except errors as exc:
        if outcome is not None:
            outcome["error"] = exc
        return _report_failure(report, exc, context)
    if outcome is not None:
        outcome["result_object"] = result
        outcome["native_result"] = res
    _report_success(report, result, res)
    _record_problem(context, None)
    show_result(context, result, source)
    return {"FINISHED"}


def _is_cancel(exc):
    try:
        return isinstance(exc, job_mod.native_module().CancelledError)
    except job_mod.NativeModuleMissing:
        return False


def _record_problem(context, exc):
    """Keeps the elements an input error names for Select Problem; forgets an older record otherwise."""
    wm = context.window_manager
    if job_mod.PROP_PROBLEM in wm:
        del wm[job_mod.PROP_PROBLEM]
    if isinstance(exc, job_mod.InputProblem) and (exc.polygons or exc.vertices):
        wm[job_mod.PROP_PROBLEM] = json.dumps({"object": exc.object_name, "polygons": exc.polygons,
                                       "vertices": exc.vertices, "message": str(exc)})
        return True
    return False


def _report_failure(report, exc, context=None):
    """Cancelling is a warning, everything else an error; both end the operator with {'CANCELLED'}. An input error
    naming elements of the mesh is kept for Select Problem (with ``context``)."""
    if _is_cancel(exc):
        report({"WARNING"}, "T-mesh layout cancelled")
    else:
        named = context is not None and _record_problem(context, exc)
        report({"ERROR"}, "T-mesh layout failed: %s%s" % (exc, " (TMesh panel: Select Problem)" if named else ""))
    return {"CANCELLED"}


def _report_internal_failure(report, exc):
    """An exception that is not a user-facing failure (a bug, or one raised by a progress callback). Blender treats an
    exception escaping execute/modal as FINISHED and pushes an (empty) undo step; report it and cancel instead."""
    traceback.print_exception(type(exc), exc, exc.__traceback__)
    report({"ERROR"}, "T-mesh layout failed with an internal error: %s: %s (traceback on the console)"
           % (type(exc).__name__, exc))
    return {"CANCELLED"}


def _report_success(report, result, res):
    for warning in result.get(job_mod.PROP_WARNINGS, "").splitlines():
        report({"WARNING"}, warning)
    stats = res.stats
    summary = ", ".join(
        "%s %s" % (key.replace("_", " "), stats[key])
        for key in ("triangles", "singularities", "patches", "t_joints")
        if key in stats
    )
    report({"INFO"}, "T-mesh layout (%s) -> %s: %s" % ("/".join(res.stages), result.name, summary))


# Native progress stage names -> pipeline stage (for the overall progress bar); others map to themselves.
_PROGRESS_STAGE = {"features": "field", "cross field": "field", "parametrization": "param", "t-mesh": "tmesh"}


class OBJECT_OT_tmesh_layout(bpy.types.Operator):
    """Compute a feature-aligned T-mesh patch layout of the active mesh into a new object "<name>_tmesh\""""

    bl_idname = "object.tmesh_layout"
    bl_label = "T-Mesh Layout"
    bl_options = {"REGISTER", "UNDO"}
    # The settings as operator properties: a call's keyword arguments and the redo panel (F9); a property the call
    # does not set takes the Scene's value (operator_values).
    __annotations__ = properties.operator_annotations()

    _timer = None
    _job = None
    _stage_index = 0
    _progress_open = False

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode")
            return False
        if obj is None or obj.type != "MESH":
            cls.poll_message_set("The active object must be a mesh")
            return False
        return True

    def draw(self, context):
        panel.draw_settings(self.layout, self)

    def _take_values(self, context):
        """The call's settings, all set on the operator, so that the redo panel shows them and a redo reuses them."""
        values = operator_values(self, context)
        properties.apply_settings(self, values)
        return values

    def execute(self, context):
        try:
            return execute_layout(context, self.report, values=self._take_values(context))
        except Exception as exc:  # noqa: BLE001 (see _report_internal_failure)
            return _report_internal_failure(self.report, exc)

    def invoke(self, context, event):
        if context.window is None:  # no window (background): run synchronously
            return self.execute(context)
        source = layout_source(context)
        try:
            self._job = job_mod.prepare_job(context, source, self._take_values(context))
        except _error_types() as exc:
            return _report_failure(self.report, exc, context)
        except Exception as exc:  # noqa: BLE001
            return _report_internal_failure(self.report, exc)
        wm = context.window_manager
        self._source_name = source.name
        self._timer = wm.event_timer_add(0.1, window=context.window)
        self._job.run_in_thread()
        wm.modal_handler_add(self)
        # Closed in modal()'s finally (or cancel()) on every way out.
        wm.progress_begin(0, 1000)
        self._progress_open = True
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        ret = {"CANCELLED"}
        try:
            ret = self._step(context, event)
            return ret
        except Exception as exc:  # noqa: BLE001 (e.g. re-raised from the worker by take_result)
            return _report_internal_failure(self.report, exc)
        finally:
            if "RUNNING_MODAL" not in ret:  # finished, failed or raised: always close timer and progress bar
                self._cleanup(context)

    def _step(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel_requested = True  # the native job stops at its next progress call
        if event.type != "TIMER":
            return {"RUNNING_MODAL"} if not job.done.is_set() else self._finish(context)
        if not job.done.is_set():
            stage, fraction = job.progress_state()
            # Progress stage names are finer than the pipeline stages ("features", "cross field", ...).
            pipeline_stage = _PROGRESS_STAGE.get(stage, stage)
            if pipeline_stage in options_map.STAGES:
                self._stage_index = options_map.STAGES.index(pipeline_stage)
            overall = (self._stage_index + max(0.0, min(1.0, fraction))) / len(options_map.STAGES)
            context.window_manager.progress_update(int(overall * 1000))
            if context.area is not None:
                context.area.header_text_set("T-mesh layout: %s %d%% (Esc to cancel)" % (stage, int(fraction * 100)))
            return {"RUNNING_MODAL"}
        return self._finish(context)

    def _finish(self, context):
        self._cleanup(context)
        source = bpy.data.objects.get(self._source_name)
        try:
            res = self._job.take_result()
            if source is None:
                raise ValueError("the source object '%s' was removed during the run" % self._source_name)
            result = self._job.write_result(context, source)
        except _error_types() as exc:
            return _report_failure(self.report, exc, context)
        _report_success(self.report, result, res)
        _record_problem(context, None)
        show_result(context, result, source)
        return {"FINISHED"}

    def _cleanup(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        if self._progress_open:
            wm.progress_end()
            self._progress_open = False
        if context.area is not None:
            context.area.header_text_set(None)

    def cancel(self, context):
        # Blender ends the modal operator (e.g. file reload): stop the worker and close the progress bar.
        if self._job is not None:
            self._job.cancel_requested = True
            self._job.done.wait(timeout=5.0)
        self._cleanup(context)


class OBJECT_OT_tmesh_layout_select_problem(bpy.types.Operator):
    """Select the polygons and vertices the last failed T-mesh layout named, in Edit Mode of its object"""

    bl_idname = "object.tmesh_layout_select_problem"
    bl_label = "Select Problem"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        problem = job_mod.problem_of(context)
        if problem is None or bpy.data.objects.get(problem["object"]) is None:
            cls.poll_message_set("No failed layout named elements of a mesh")
            return False
        return True

    def execute(self, context):
        problem = job_mod.problem_of(context)
        obj = bpy.data.objects[problem["object"]]
        if context.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        obj.hide_set(False)
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        polygons, vertices = mesh_io.select_elements(obj.data, problem["polygons"], problem["vertices"])
        context.tool_settings.mesh_select_mode = (not polygons, False, bool(polygons))
        bpy.ops.object.mode_set(mode="EDIT")
        self.report({"INFO"}, "Selected %d polygons and %d vertices of %s" % (polygons, vertices, obj.name))
        return {"FINISHED"}


classes = (OBJECT_OT_tmesh_layout, OBJECT_OT_tmesh_layout_select_problem)
