"""The job's paths that the modal operator uses (worker thread, cancel through the progress callback) and
the write-back of every array the native stages produce."""

import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

import helpers  # noqa: E402


@pytest.fixture
def torus(scene):
    bpy.ops.mesh.primitive_torus_add(major_segments=40, minor_segments=16)
    return bpy.context.active_object


def _values(scene):
    from tmesh_layout.properties import settings_dict

    return settings_dict(scene.tmesh_layout)


def test_cancel_raises_cancelled_error_and_creates_nothing(scene, torus):
    from tmesh_layout import _native, job, operators

    state = helpers.scene_state()
    calls = []

    def stop(stage, fraction):
        calls.append(stage)
        return False

    with pytest.raises(_native.CancelledError):
        job.run_sync(bpy.context, torus, _values(scene), progress=stop)
    assert calls, "the progress callback was never called"
    assert helpers.scene_state() == state

    reports = helpers.Reports()
    assert operators.execute_layout(bpy.context, reports, progress=stop) == {"CANCELLED"}
    assert reports.of("WARNING") and not reports.of("ERROR")
    assert helpers.scene_state() == state


def test_worker_thread_path(scene, torus):
    """What the modal operator does: run on a worker thread, poll, then write on the main thread."""
    from tmesh_layout import job

    j = job.prepare_job(bpy.context, torus, _values(scene))
    j.run_in_thread()
    assert j.done.wait(timeout=120), "worker did not finish"
    res = j.take_result()
    stage, fraction = j.progress_state()
    assert stage and fraction == pytest.approx(1.0)
    result = j.write_result(bpy.context, torus)
    assert result.name == torus.name + "_tmesh"
    assert json.loads(result["tmesh_stats"]) == res.stats


def test_worker_thread_cancel(scene, torus):
    from tmesh_layout import _native, job

    state = helpers.scene_state()
    j = job.prepare_job(bpy.context, torus, _values(scene))
    j.cancel_requested = True  # what Esc does in the modal operator
    j.run_in_thread()
    assert j.done.wait(timeout=120)
    with pytest.raises(_native.CancelledError):
        j.take_result()
    assert helpers.scene_state() == state


def test_marked_edges_are_passed_as_features(scene):
    """A sphere has no sharp edges; marking a ring sharp must turn it into feature edges."""
    from tmesh_layout import job

    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12)
    obj = bpy.context.active_object
    me = obj.data
    co = helpers.vertex_array(me)
    ev = np.empty(2 * len(me.edges), dtype=np.int32)
    me.edges.foreach_get("vertices", ev)
    ev = ev.reshape(-1, 2)
    equator = (np.abs(co[ev[:, 0], 2]) < 1e-4) & (np.abs(co[ev[:, 1], 2]) < 1e-4)
    assert equator.sum() == 24
    flags = np.zeros(len(me.edges), dtype=bool)
    flags[equator] = True
    me.edges.foreach_set("use_edge_sharp", flags)
    me.update()  # tags the depsgraph, as an edit in the UI does (the job reads the evaluated mesh)

    values = _values(scene)
    values["min_triangles"] = 0  # the sphere's own edges (a refined sphere splits each marked edge in two)
    j = job.prepare_job(bpy.context, obj, values)
    assert j.features is not None and len(j.features) == 24
    res = j.run()
    if res.feature_edges is None:
        pytest.skip("the native build has no field stage")
    got = {tuple(sorted(p)) for p in res.feature_edges.tolist()}
    assert {tuple(sorted(p)) for p in ev[equator].tolist()} <= got

    values["use_marked_sharp"] = False
    assert job.prepare_job(bpy.context, obj, values).features is None


def test_result_polygons_map_to_source_polygons(scene):
    from tmesh_layout import job, mesh_io

    bpy.ops.mesh.primitive_cylinder_add(vertices=12)  # two 12-gons and 12 quads
    obj = bpy.context.active_object
    for min_triangles in (0, 1000):
        values = _values(scene)
        values["min_triangles"] = min_triangles
        result, res = job.run_sync(bpy.context, obj, values)
        me = result.data
        src_poly = np.empty(len(me.polygons), dtype=np.int32)
        me.attributes[mesh_io.ATTR_SOURCE_POLYGON].data.foreach_get("value", src_poly)
        counts = np.bincount(src_poly, minlength=len(obj.data.polygons))
        sizes = np.array([p.loop_total for p in obj.data.polygons])
        # An n-gon becomes n - 2 triangles, each refined into 4^levels (48 triangles are refined 3 times).
        levels = res.stats["refinement_levels"]
        assert levels == (0 if min_triangles == 0 else 3)
        assert np.array_equal(counts, (sizes - 2) * 4**levels)
        # The refined result lies on the source: its first vertices are the source's, the rest on its edges.
        src = helpers.vertex_array(obj.data)
        assert np.array_equal(helpers.vertex_array(me)[: len(src)], src)


def test_polygon_result_keeps_source_polygons(scene):
    from tmesh_layout import job, mesh_io

    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.active_object
    sub = obj.modifiers.new("sub", "SUBSURF")
    sub.subdivision_type = "SIMPLE"
    sub.levels = 2
    values = _values(scene)
    values["result_topology"] = "POLYGONS"
    values["min_triangles"] = 0  # a refined result cannot keep the source polygons
    result, res = job.run_sync(bpy.context, obj, values)
    me = result.data
    assert len(me.polygons) == 96 and all(p.loop_total == 4 for p in me.polygons)
    assert helpers.topology(me)["euler_characteristic"] == 2
    if res.feature_edges is not None:
        # Every feature edge of a cube lies on a polygon edge: all 12 * 4 are marked.
        sharp = np.empty(len(me.edges), dtype=bool)
        me.edges.foreach_get("use_edge_sharp", sharp)
        assert sharp.sum() == 48
    if res.singular_vertices is not None:
        assert me.attributes.get(mesh_io.ATTR_SINGULARITY) is not None
    assert result["tmesh_source"] == obj.name

    # Switching back replaces the polygon result with a triangle one.
    values = _values(scene)
    values["min_triangles"] = 0
    result, _ = job.run_sync(bpy.context, obj, values)
    assert [o.name for o in job.find_result_objects(obj.name)] == [obj.name + "_tmesh"]
    assert len(result.data.polygons) == 192
