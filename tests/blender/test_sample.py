"""The embedded default input (blender_scripts/make_sample.py): closed, manifold, genus 1, sized for the
field, with sharp features; and the layout runs on it."""

import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

import helpers  # noqa: E402
from conftest import SCRIPTS_DIR  # noqa: E402

if SCRIPTS_DIR not in sys.path:
    sys.path.insert(0, SCRIPTS_DIR)


def test_sample_is_a_closed_manifold_part(scene):
    import make_sample

    obj = make_sample.make_sample()
    me = obj.data
    topo = helpers.topology(me)
    assert topo["nonmanifold_edges"] == 0
    assert topo["boundary_loops"] == 0
    assert topo["euler_characteristic"] == 0, "block with one through hole: genus 1"
    assert 2000 <= topo["triangles"] <= 20000
    totals = np.empty(len(me.polygons), dtype=np.int32)
    me.polygons.foreach_get("loop_total", totals)
    assert np.all(totals == 3)
    assert [o.name for o in bpy.data.objects] == [obj.name], "cutters left behind"
    assert len(obj.modifiers) == 0
    # Every edge used by exactly two faces in opposite directions: consistently oriented.
    loops_v = np.empty(len(me.loops), dtype=np.int32)
    me.loops.foreach_get("vertex_index", loops_v)
    tri = loops_v.reshape(-1, 3)
    directed = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)
    assert make_sample.min_angle_degrees(me) >= make_sample.MIN_ANGLE_DEGREES
    # Size: 2 x 1.2 x 0.6 block.
    co = helpers.vertex_array(me)
    assert np.allclose(co.max(0) - co.min(0), (2.0, 1.2, 0.6), atol=1e-5)


def test_layout_on_sample(scene):
    import make_sample

    obj = make_sample.make_sample(cell=0.08)
    helpers.make_active(obj)
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    import json

    stats = json.loads(bpy.data.objects[obj.name + "_tmesh"]["tmesh_stats"])
    assert stats["genus"] == 1
    if "sharp_edges" in stats:
        assert stats["sharp_edges"] > 100  # box edges, chamfer, hole rims, slot


def test_invoke_without_window_runs_synchronously(scene):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    obj = bpy.context.active_object
    assert bpy.ops.object.tmesh_layout("INVOKE_DEFAULT") == {"FINISHED"}
    assert bpy.data.objects.get(obj.name + "_tmesh") is not None
