"""Blender safety (issue 7): a failing or cancelled job leaves the scene, the source mesh and the undo stack as they
were, and a native exception (raised on purpose inside the native run) never terminates Blender.

The undo stack has no Python API for listing its steps, so it is probed by its behaviour: the test pushes a
"base" step, adds an empty object (the marker) and pushes a "marker" step, runs the operator through
``bpy.ops.object.tmesh_layout('EXEC_DEFAULT', True)`` (the last argument makes Blender push an undo step when the
operator finishes, as a call from the UI does; plain ``bpy.ops`` calls from scripts never push one), then undoes
once. An operator that pushed a step of its own leaves the marker in place after that undo (it undoes the
operator's step); one that pushed nothing removes the marker (it goes back to "base"). The positive control
(a successful run does push) shows the probe works in --background.
"""

import os
import subprocess
import textwrap

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

import helpers  # noqa: E402
from conftest import ADDON_PARENT  # noqa: E402

MARKER = "tmesh_undo_marker"
BOOM = "tmesh test: exception raised on purpose in the progress callback"


# ---- snapshots -------------------------------------------------------------------------------------------------


def _mesh_data(mesh):
    """Everything of a mesh that a job could touch: coordinates, topology, flags, layers (exact copies)."""
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float64)
    mesh.vertices.foreach_get("co", co)
    loops = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    starts = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", starts)
    edges = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", edges)
    seams = np.empty(len(mesh.edges), dtype=bool)
    mesh.edges.foreach_get("use_seam", seams)
    sharp = np.empty(len(mesh.edges), dtype=bool)
    mesh.edges.foreach_get("use_edge_sharp", sharp)
    material = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("material_index", material)
    return {
        "co": co.tobytes(),
        "loops": loops.tobytes(),
        "starts": starts.tobytes(),
        "edges": edges.tobytes(),
        "seams": seams.tobytes(),
        "sharp": sharp.tobytes(),
        "material_index": material.tobytes(),
        "attributes": sorted((a.name, a.domain, a.data_type) for a in mesh.attributes),
        "uv_layers": [uv.name for uv in mesh.uv_layers],
        "materials": [m.name if m else None for m in mesh.materials],
    }


def _snapshot(source_name):
    """bpy.data names and counts, the scene's objects, selection and active object, and the source's data."""
    source = bpy.data.objects[source_name]
    view_layer = bpy.context.view_layer
    return {
        "objects": sorted(o.name for o in bpy.data.objects),
        "meshes": sorted((m.name, len(m.vertices), len(m.polygons), m.users) for m in bpy.data.meshes),
        "materials": sorted((m.name, m.users) for m in bpy.data.materials),
        "collections": sorted((c.name, len(c.objects)) for c in bpy.data.collections),
        "scene_objects": sorted(o.name for o in bpy.context.scene.objects),
        "selected": sorted(o.name for o in view_layer.objects if o.select_get()),
        "active": view_layer.objects.active.name if view_layer.objects.active else None,
        "source_props": sorted(source.keys()),
        "source_face_maps": [fm.name for fm in source.face_maps],
        "source_mesh": _mesh_data(source.data),
        "source_matrix": [tuple(row) for row in source.matrix_world],
        "last_stats": bpy.context.scene.tmesh_layout.last_stats,
    }


def _assert_same(before, after):
    for key in before:
        assert after[key] == before[key], "%s changed:\nbefore %r\nafter  %r" % (key, before[key], after[key])


# ---- scene and undo probe ----------------------------------------------------------------------------------------


def _source():
    """An ico sphere with a material, a marked seam and a sharp edge: all things a write-back could touch."""
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    obj = bpy.context.active_object
    obj.name = obj.data.name = "safety_source"
    material = bpy.data.materials.new("safety_material")
    obj.data.materials.append(material)
    obj.data.edges[0].use_seam = True
    obj.data.edges[1].use_edge_sharp = True
    helpers.make_active(obj)
    return obj


def _push_undo_marker(source_name):
    """Undo steps "base" and "marker" (see the module docstring); the source stays the active object."""
    bpy.ops.ed.undo_push(message="tmesh test: base")
    marker = bpy.data.objects.new(MARKER, None)
    bpy.context.scene.collection.objects.link(marker)
    helpers.make_active(bpy.data.objects[source_name])
    bpy.ops.ed.undo_push(message="tmesh test: marker")


def _operator_pushed_undo_step():
    """Undo once: True if the last operator pushed a step of its own (the marker survives). Invalidates every
    Python reference to Blender data (look objects up by name afterwards)."""
    assert bpy.ops.ed.undo.poll(), "nothing to undo: the probe's own steps are missing"
    bpy.ops.ed.undo()
    return MARKER in bpy.data.objects


def _run_operator():
    """The operator as the UI runs it (execute, with an undo push when it finishes). Returns (status, error)."""
    try:
        return bpy.ops.object.tmesh_layout("EXEC_DEFAULT", True), None
    except RuntimeError as exc:  # an ERROR report, or a Python exception inside the operator
        return {"CANCELLED"}, exc


@pytest.fixture
def source(scene):
    return _source()


# ---- positive control ----------------------------------------------------------------------------------------


def test_undo_probe_sees_the_step_of_a_successful_run(source):
    name = source.name
    _push_undo_marker(name)
    status, error = _run_operator()
    assert status == {"FINISHED"} and error is None
    assert bpy.data.objects.get(name + "_tmesh") is not None
    assert _operator_pushed_undo_step(), "the probe cannot see undo steps in this Blender"
    assert bpy.data.objects.get(name + "_tmesh") is None  # undone
    assert MARKER in bpy.data.objects


# ---- (a) failing jobs ----------------------------------------------------------------------------------------


def _expect_failure_leaves_everything(name, match, expect_error=True):
    before = _snapshot(name)
    _push_undo_marker(name)
    before_marker = _snapshot(name)
    status, error = _run_operator()
    assert status == {"CANCELLED"}
    if expect_error:
        assert error is not None and match in str(error), "expected an error containing %r, got %r" % (match, error)
    else:
        assert error is None, "unexpected error %r" % error
    _assert_same(before_marker, _snapshot(name))
    assert not _operator_pushed_undo_step(), "the failed run pushed an undo step"
    _assert_same(before, _snapshot(name))  # back at "base": the marker is gone, nothing else changed


def test_non_orientable_input_leaves_scene_source_and_undo_stack(scene):
    obj = helpers.moebius_strip("safety_moebius")
    _expect_failure_leaves_everything(obj.name, "non-orientable")


def test_invalid_option_from_native_code_leaves_everything(source):
    """InvalidInput raised in C++: a fine quad size far too small for the resolution limit (limits.h), which no
    range of options_map can see (a sharp angle of 0 is now rejected by options_map.normalized before the run)."""
    bpy.context.scene.tmesh_layout.until = "param"  # the limit is checked for the stages from param on
    bpy.context.scene.tmesh_layout.param_unit = 1e-4
    _expect_failure_leaves_everything(source.name, "resolution is too fine")


def test_invalid_option_from_options_map_leaves_everything(source):
    """A value the property allows but the native range does not (the sharp angle's range is open at 0): rejected
    by options_map.normalized, naming the setting, before any native work."""
    bpy.context.scene.tmesh_layout.sharp_angle_degrees = 0.0
    _expect_failure_leaves_everything(source.name, "sharp_angle_degrees must be in (0, 180), got 0.0")


def test_failure_while_writing_the_result_keeps_the_previous_result(source, monkeypatch):
    from tmesh_layout import job

    name = source.name
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}  # a previous result that must survive
    assert bpy.data.objects.get(name + "_tmesh") is not None

    def broken(*args, **kwargs):
        raise RuntimeError("tmesh test: write-back failed on purpose")

    monkeypatch.setattr(job, "_write_arrays", broken)
    _expect_failure_leaves_everything(name, "write-back failed on purpose")
    assert bpy.data.objects.get(name + "_tmesh") is not None


def test_native_exception_from_progress_callback_leaves_everything(source, monkeypatch):
    """(c) A Python exception raised inside the native run (from the progress callback, called by C++ with the
    GIL re-acquired) unwinds through the native stages and surfaces as the operator's error report."""
    from tmesh_layout import job

    calls = []

    def raising(self, stage, fraction):
        calls.append(stage)
        if stage not in ("info",):  # inside a native stage after validation (features / cross field ...)
            raise RuntimeError(BOOM)
        return True

    monkeypatch.setattr(job.Job, "progress", raising)
    _expect_failure_leaves_everything(source.name, BOOM)
    assert calls and calls[-1] != "info"


def test_unexpected_python_exception_in_callback_does_not_kill_blender(source, monkeypatch):
    """An exception type the operator does not expect (ZeroDivisionError) ends the operator with Blender's own
    traceback report; the scene, the source and the undo stack are unchanged."""
    from tmesh_layout import job

    monkeypatch.setattr(job.Job, "progress", lambda self, stage, fraction: 1 / 0)
    _expect_failure_leaves_everything(source.name, "ZeroDivisionError")


def _loose_parts_source():
    """Two ico spheres joined into one object: its parts are laid out on two native threads."""
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2, location=(-2, 0, 0))
    first = bpy.context.active_object
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2, location=(2, 0, 0))
    second = bpy.context.active_object
    first.select_set(True)
    second.select_set(True)
    bpy.context.view_layer.objects.active = first
    bpy.ops.object.join()
    first.name = first.data.name = "safety_parts"
    helpers.make_active(first)
    return first


def test_exception_from_the_callback_of_a_part_leaves_everything(scene, monkeypatch):
    """The callback raising on a part's thread: the other part stops, the exception reaches the operator."""
    from tmesh_layout import job

    obj = _loose_parts_source()

    def raising(self, stage, fraction):
        if stage != "info":
            raise RuntimeError(BOOM)
        return True

    monkeypatch.setattr(job.Job, "progress", raising)
    _expect_failure_leaves_everything(obj.name, BOOM)


def test_cancelling_a_job_of_several_parts_leaves_everything(scene, monkeypatch):
    from tmesh_layout import job

    obj = _loose_parts_source()
    monkeypatch.setattr(job.Job, "progress", lambda self, stage, fraction: stage == "info")
    _expect_failure_leaves_everything(obj.name, "", expect_error=False)


# ---- (b) cancelled jobs --------------------------------------------------------------------------------------


def test_cancelled_job_leaves_everything(source, monkeypatch):
    from tmesh_layout import job

    stages = []

    def cancel_in_field(self, stage, fraction):
        stages.append(stage)
        return stage == "info"  # cancel at the first native progress call after validation

    monkeypatch.setattr(job.Job, "progress", cancel_in_field)
    # Cancelling is a WARNING report, so bpy.ops returns {'CANCELLED'} without raising.
    _expect_failure_leaves_everything(source.name, "", expect_error=False)
    assert stages and stages[-1] != "info"


def test_cancelled_job_on_the_worker_thread_leaves_everything(source):
    from tmesh_layout import _native, job
    from tmesh_layout.properties import settings_dict

    before = _snapshot(source.name)
    j = job.prepare_job(bpy.context, source, settings_dict(bpy.context.scene.tmesh_layout))
    j.progress = lambda stage, fraction: stage == "info"
    j.run_in_thread()
    assert j.done.wait(timeout=120)
    with pytest.raises(_native.CancelledError):
        j.take_result()
    _assert_same(before, _snapshot(source.name))


# ---- (c) native exceptions on purpose --------------------------------------------------------------------------


def _arrays(obj):
    from tmesh_layout import mesh_io

    return mesh_io.read_mesh(obj.data)


def test_python_exception_crosses_the_native_run(source):
    """Directly through _native.run, on the main thread and on a worker thread: the callback's own exception
    (type and message) comes back out of run(), repeatedly, and the module keeps working afterwards."""
    import threading

    from tmesh_layout import _native

    a = _arrays(source)
    options = _native.Options()
    options.until = "field"
    seen = []

    def raising(stage, fraction):
        seen.append(stage)
        if len(seen) >= 3:
            raise KeyError(BOOM)
        return True

    for _ in range(3):
        seen.clear()
        with pytest.raises(KeyError, match="exception raised on purpose"):
            _native.run(a.vertices, a.triangles, options, progress=raising)
        assert len(seen) == 3

    caught = {}

    def work():
        try:
            _native.run(a.vertices, a.triangles, options, progress=raising)
        except BaseException as exc:  # noqa: BLE001 (the test inspects it)
            caught["exc"] = exc

    seen.clear()
    thread = threading.Thread(target=work)
    thread.start()
    thread.join(timeout=120)
    assert isinstance(caught.get("exc"), KeyError)

    res = _native.run(a.vertices, a.triangles, options, progress=lambda s, f: True)
    assert res.stats["index_sum"] == pytest.approx(res.stats["euler_characteristic"])


def test_invalid_options_raise_invalid_input_error(source):
    from tmesh_layout import _native

    a = _arrays(source)
    options = _native.Options()
    options.features.sharp_angle_degrees = -5.0
    with pytest.raises(_native.InvalidInputError, match="sharpAngleDegrees must be in"):
        _native.run(a.vertices, a.triangles, options)
    assert issubclass(_native.InvalidInputError, ValueError)
    options = _native.Options()
    options.param.unit_in_edge_lengths = -1.0
    with pytest.raises(_native.InvalidInputError, match="unitInEdgeLengths must be > 0"):
        _native.run(a.vertices, a.triangles, options)


def test_worker_thread_exception_is_handed_to_the_main_thread(source):
    """The modal operator's path: the native exception is raised on the worker, kept, re-raised by take_result."""
    from tmesh_layout import job
    from tmesh_layout.properties import settings_dict

    before = _snapshot(source.name)
    j = job.prepare_job(bpy.context, source, settings_dict(bpy.context.scene.tmesh_layout))

    def raising(stage, fraction):
        if stage != "info":
            raise RuntimeError(BOOM)
        return True

    j.progress = raising
    thread = j.run_in_thread()
    assert j.done.wait(timeout=120)
    thread.join(timeout=10)
    assert not thread.is_alive()
    with pytest.raises(RuntimeError, match="exception raised on purpose"):
        j.take_result()
    _assert_same(before, _snapshot(source.name))


# ---- in a separate Blender process: the process survives and exits normally ----------------------------------

_SURVIVOR = textwrap.dedent(
    """
    import sys, bpy
    sys.path.insert(0, sys.argv[sys.argv.index("--") + 1])
    import tmesh_layout
    from tmesh_layout import job, operators
    bpy.ops.wm.read_homefile(use_empty=True)
    tmesh_layout.register()
    bpy.context.scene.tmesh_layout.until = "field"
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    obj = bpy.context.active_object

    def raising(stage, fraction):
        if stage != "info":
            raise RuntimeError("boom in the callback")
        return True

    class Reports(list):
        def __call__(self, kinds, message):
            self.append((set(kinds), message))

    for i in range(5):  # repeated native exceptions on the main thread ...
        reports = Reports()
        assert operators.execute_layout(bpy.context, reports, progress=raising) == {"CANCELLED"}
        assert any("boom in the callback" in m for k, m in reports if "ERROR" in k), reports
    j = job.prepare_job(bpy.context, obj, operators._settings_values(bpy.context))  # ... and on a worker
    j.progress = raising
    j.run_in_thread()
    assert j.done.wait(120) and isinstance(j.error, RuntimeError)
    assert [o.name for o in bpy.data.objects] == [obj.name]
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}  # still working afterwards
    print("TMESH_SAFETY_ALIVE", flush=True)
    """
)


def _blender_script(tmp_path, script, extra_env=None, preexec_fn=None):
    path = tmp_path / "script.py"
    path.write_text(script)
    cmd = [bpy.app.binary_path, "--background", "--factory-startup", "--python-exit-code", "1", "--python",
           str(path), "--", ADDON_PARENT]
    env = dict(os.environ)
    env.update(extra_env or {})
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=str(tmp_path), env=env,
                          preexec_fn=preexec_fn)


def test_blender_survives_native_exceptions_and_exits_cleanly(tmp_path):
    proc = _blender_script(tmp_path, _SURVIVOR)
    assert proc.returncode == 0, "exit %d\n%s\n%s" % (proc.returncode, proc.stdout[-3000:], proc.stderr[-3000:])
    assert "TMESH_SAFETY_ALIVE" in proc.stdout


_ABSURD_UNIT = textwrap.dedent(
    """
    import sys, time, bpy
    sys.path.insert(0, sys.argv[sys.argv.index("--") + 1])
    import tmesh_layout
    from tmesh_layout import operators
    bpy.ops.wm.read_homefile(use_empty=True)
    tmesh_layout.register()
    settings = bpy.context.scene.tmesh_layout
    settings.param_unit = 1e-3  # the property's minimum: 1e6 x the default number of fine quads
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3)  # 1280 triangles: about 5e8 fine quads
    class Reports(list):
        def __call__(self, kinds, message):
            self.append((set(kinds), message))
    reports = Reports()
    start = time.time()
    status = operators.execute_layout(bpy.context, reports)
    print("TMESH_ABSURD_UNIT", status, "%.2f s" % (time.time() - start), reports, flush=True)
    assert status == {"CANCELLED"}, status
    assert any("resolution is too fine" in m for k, m in reports if "ERROR" in k), reports
    assert [o.name for o in bpy.data.objects] == ["Icosphere"]
    """
)


def test_absurd_resolution_is_an_error_not_an_out_of_memory_kill(tmp_path):
    """Needs checkResolution (limits.h) in runPipeline. The subprocess runs with a 6 GB address-space limit, so
    without the check it fails with MemoryError instead of taking the machine's memory."""
    import resource

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (6 << 30, 6 << 30))

    proc = _blender_script(tmp_path, _ABSURD_UNIT, preexec_fn=cap)
    assert proc.returncode == 0, "exit %d\n%s\n%s" % (proc.returncode, proc.stdout[-3000:], proc.stderr[-3000:])
    assert "TMESH_ABSURD_UNIT" in proc.stdout
