"""The operator end to end on generated and shared meshes: reported statistics against counts computed here
from the Blender mesh, the source left unchanged, the result object, and bad input."""

import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

import helpers  # noqa: E402
from conftest import shared_mesh  # noqa: E402


def _run_and_check(obj):
    """Runs the operator on ``obj`` and checks statistics, source and result; returns (stats, result)."""
    expected = helpers.topology(obj.data)
    before = helpers.vertex_array(obj.data).copy()
    polys_before = len(obj.data.polygons)
    edges_before = len(obj.data.edges)

    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}

    # The source is unchanged.
    assert np.array_equal(helpers.vertex_array(obj.data), before)
    assert len(obj.data.polygons) == polys_before and len(obj.data.edges) == edges_before
    assert "tmesh_stats" not in obj

    result = bpy.data.objects.get(obj.name + "_tmesh")
    assert result is not None, "no result object"
    assert result.type == "MESH" and result.data is not obj.data
    assert result["tmesh_source"] == obj.name
    assert set(result.users_collection) == set(obj.users_collection)
    stats = json.loads(result["tmesh_stats"])

    assert stats["vertices"] == expected["vertices"]
    assert stats["triangles"] == expected["triangles"]
    assert stats["euler_characteristic"] == expected["euler_characteristic"]
    assert stats["boundary_loops"] == expected["boundary_loops"]
    assert stats["components"] == 1
    assert stats["genus"] == (2 - expected["euler_characteristic"] - expected["boundary_loops"]) // 2

    # The result is the triangulated copy (refined if the source is coarse: its vertices first, the rest on its
    # edges): one polygon per triangle, same V - E + F.
    res_topo = helpers.topology(result.data)
    refined = stats.get("refinement_levels", 0) > 0
    assert res_topo["faces"] == (stats["refined_triangles"] if refined else expected["triangles"])
    assert res_topo["faces"] == expected["triangles"] * 4 ** stats.get("refinement_levels", 0)
    assert res_topo["euler_characteristic"] == expected["euler_characteristic"]
    assert np.array_equal(helpers.vertex_array(result.data)[: len(before)], before)
    assert len(helpers.vertex_array(result.data)) == (stats["refined_vertices"] if refined else len(before))
    if "singularities" in stats:
        # Poincare-Hopf: the indices of a cross field sum to the Euler characteristic.
        assert stats["index_sum"] == pytest.approx(expected["euler_characteristic"])
    return stats, result


def test_uv_sphere(scene):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16)
    stats, _ = _run_and_check(bpy.context.active_object)
    assert stats["genus"] == 0 and stats["euler_characteristic"] == 2


def test_torus(scene):
    bpy.ops.mesh.primitive_torus_add(major_segments=48, minor_segments=16)
    stats, _ = _run_and_check(bpy.context.active_object)
    assert stats["genus"] == 1 and stats["euler_characteristic"] == 0


def test_open_cylinder_boundary_loops(scene):
    bpy.ops.mesh.primitive_cylinder_add(vertices=32, end_fill_type="NOTHING")
    stats, _ = _run_and_check(bpy.context.active_object)
    assert stats["boundary_loops"] == 2


def test_modifiers_are_applied_on_the_result_only(scene):
    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.active_object
    mod = obj.modifiers.new("sub", "SUBSURF")
    mod.levels = 2
    stats, result = _run_and_check_evaluated(obj)
    assert stats["vertices"] == 98  # 6 * 4 * 4 faces of a level-2 cube: V = 98
    assert len(obj.data.vertices) == 8 and len(obj.modifiers) == 1


def _run_and_check_evaluated(obj):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    me = evaluated.to_mesh()
    try:
        expected = helpers.topology(me)
    finally:
        evaluated.to_mesh_clear()
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    result = bpy.data.objects[obj.name + "_tmesh"]
    stats = json.loads(result["tmesh_stats"])
    assert stats["vertices"] == expected["vertices"]
    assert stats["euler_characteristic"] == expected["euler_characteristic"]
    return stats, result


def test_shared_cube_obj(scene):
    obj = helpers.import_obj(shared_mesh("cube.obj"))
    stats, _ = _run_and_check(obj)
    # SOURCES.md: V=1016, F=2028, Euler 2, genus 0.
    assert (stats["vertices"], stats["triangles"], stats["genus"]) == (1016, 2028, 0)
    # The cube's 12 edges are sharp (90 degrees > the 35 degree default): 12 * 13 mesh edges.
    if "feature_edges" in stats:
        assert stats["sharp_edges"] == 12 * 13


def test_rerun_replaces_the_previous_result(scene):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3)
    obj = bpy.context.active_object
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    first_mesh = bpy.data.objects[obj.name + "_tmesh"].data.name
    scene.tmesh_layout.until = "info"
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    results = [o for o in bpy.data.objects if o.get("tmesh_source") == obj.name]
    assert [o.name for o in results] == [obj.name + "_tmesh"]
    assert results[0]["tmesh_stages"] == "info"
    assert first_mesh not in bpy.data.meshes or bpy.data.meshes[first_mesh].users > 0


@pytest.mark.parametrize("make", ["non_orientable", "empty", "loose_edges_only"])
def test_bad_input_reports_error_and_leaves_scene_unchanged(scene, make):
    from tmesh_layout import operators

    if make == "non_orientable":
        helpers.moebius_strip("moebius")
    elif make == "empty":
        helpers.object_from_pydata("empty", [], [])
    else:
        helpers.object_from_pydata("wire", [(0, 0, 0), (1, 0, 0)], [])
        bpy.context.active_object.data.edges.add(0)
    state = helpers.scene_state()

    reports = helpers.Reports()
    status = operators.execute_layout(bpy.context, reports)  # the operator's execute body
    assert status == {"CANCELLED"}
    assert reports.of("ERROR"), "no ERROR report: %r" % reports.items
    assert helpers.scene_state() == state

    # Through bpy.ops the ERROR report becomes a RuntimeError carrying the message.
    with pytest.raises(RuntimeError, match="T-mesh layout failed"):
        bpy.ops.object.tmesh_layout()
    assert helpers.scene_state() == state


def test_non_manifold_input_is_repaired_or_named(scene):
    """A fin on a plate (an edge of three triangles) is split into sheets on a copy, with a warning; with repair
    off the error names the edge by Blender's vertex indices."""
    from tmesh_layout import operators

    obj = helpers.non_manifold_fin("fin")
    before = helpers.vertex_array(obj.data).copy()
    reports = helpers.Reports()
    assert operators.execute_layout(bpy.context, reports) == {"FINISHED"}
    assert any("non-manifold edges" in w for w in reports.of("WARNING")), reports.items
    result = bpy.data.objects[obj.name + "_tmesh"]
    assert helpers.topology(result.data)["nonmanifold_edges"] == 0
    assert np.array_equal(helpers.vertex_array(obj.data), before)
    assert helpers.topology(obj.data)["nonmanifold_edges"] == 1  # the source keeps its fin

    bpy.context.scene.tmesh_layout.repair = False
    reports = helpers.Reports()
    assert operators.execute_layout(bpy.context, reports) == {"CANCELLED"}
    assert "non-manifold edge between vertices 0 and 1" in reports.of("ERROR")[0]


def test_non_orientable_message_says_so(scene):
    from tmesh_layout import operators

    helpers.moebius_strip("moebius")
    reports = helpers.Reports()
    assert operators.execute_layout(bpy.context, reports) == {"CANCELLED"}
    assert "non-orientable" in reports.of("ERROR")[0]


def test_bad_settings_report_error(scene):
    from tmesh_layout import operators

    bpy.ops.mesh.primitive_ico_sphere_add()
    state = helpers.scene_state()
    scene.tmesh_layout.repair = False
    reports = helpers.Reports()
    # A mesh needing repair with repair off: a duplicate triangle.
    obj = helpers.object_from_pydata(
        "dup", [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], [(0, 1, 2), (0, 2, 3), (0, 3, 1), (1, 3, 2), (2, 1, 0)]
    )
    state = helpers.scene_state()
    status = operators.execute_layout(bpy.context, reports)
    if status == {"FINISHED"}:
        pytest.fail("a duplicate triangle with repair off was accepted: %r" % reports.items)
    assert reports.of("ERROR") and helpers.scene_state() == state
    scene.tmesh_layout.repair = True
    assert operators.execute_layout(bpy.context, helpers.Reports()) == {"FINISHED"}
    assert bpy.data.objects.get(obj.name + "_tmesh") is not None


def test_missing_native_module_is_reported(scene, monkeypatch):
    """Without the compiled module the add-on still registers; the operator explains how to build it."""
    from tmesh_layout import job, operators

    def missing():
        raise job.NativeModuleMissing("tmesh_layout: the native module _native is not built (test)")

    monkeypatch.setattr(job, "native_module", missing)
    bpy.ops.mesh.primitive_cube_add()
    state = helpers.scene_state()
    reports = helpers.Reports()
    assert operators.execute_layout(bpy.context, reports) == {"CANCELLED"}
    assert "not built" in reports.of("ERROR")[0]
    assert helpers.scene_state() == state


def test_the_result_is_shown_and_a_rerun_from_it_lays_out_the_source(scene):
    """After a run the result is the active object and the only selected one, and the source it covers is hidden;
    running again with the result active (a changed setting) lays out the source again and replaces the result."""
    from tmesh_layout import job

    bpy.ops.mesh.primitive_torus_add()
    source = bpy.context.active_object
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    result = bpy.data.objects[source.name + "_tmesh"]
    assert bpy.context.view_layer.objects.active == result
    assert [o.name for o in bpy.context.selected_objects] == [result.name]
    assert source.hide_get() and not result.hide_get()
    first = json.loads(result["tmesh_stats"])

    bpy.context.scene.tmesh_layout.max_aspect = 2.0
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    results = job.find_result_objects(source.name)
    assert [o.name for o in results] == [source.name + "_tmesh"]
    assert not job.find_result_objects(source.name + "_tmesh"), "the result itself was laid out"
    again = json.loads(results[0]["tmesh_stats"])
    assert again["triangles"] == first["triangles"]
    assert bpy.context.view_layer.objects.active == results[0]


def test_operator_properties_mirror_the_scene_settings(scene):
    """Every setting is an operator property with the Scene's name, default and range, so that the redo panel (F9)
    and scripts can set it; the operator registers for undo and redo."""
    from tmesh_layout import operators, options_map

    op_rna = bpy.ops.object.tmesh_layout.get_rna_type()
    group_rna = scene.tmesh_layout.bl_rna
    assert {"REGISTER", "UNDO"} <= operators.OBJECT_OT_tmesh_layout.bl_options
    for key in options_map.DEFAULTS:
        op_prop, group_prop = op_rna.properties[key], group_rna.properties[key]
        assert (op_prop.type, op_prop.name, op_prop.description) == (group_prop.type, group_prop.name,
                                                                      group_prop.description), key
        assert op_prop.is_skip_save, key
        if op_prop.type in ("FLOAT", "INT"):
            assert (op_prop.default, op_prop.hard_min, op_prop.hard_max) == (group_prop.default, group_prop.hard_min,
                                                                            group_prop.hard_max), key
        elif op_prop.type == "ENUM":
            assert op_prop.default == group_prop.default
            assert [i.identifier for i in op_prop.enum_items] == [i.identifier for i in group_prop.enum_items], key
        else:
            assert op_prop.default == group_prop.default, key


def test_keyword_arguments_override_the_scene_for_one_call(scene):
    """bpy.ops.object.tmesh_layout(max_aspect=2.5, until="tmesh") runs with those values and the Scene's others; the
    Scene keeps its values and the next call without arguments uses them again."""
    bpy.ops.mesh.primitive_torus_add()
    source = bpy.context.active_object
    scene.tmesh_layout.param_unit = 2.0
    scene_until = scene.tmesh_layout.until
    assert scene_until != "tmesh"
    assert bpy.ops.object.tmesh_layout(max_aspect=2.5, until="tmesh") == {"FINISHED"}
    result = bpy.data.objects[source.name + "_tmesh"]
    assert result["tmesh_stages"].split(",")[-1] == "tmesh"
    used = json.loads(result["tmesh_options"])  # the native options passed
    assert used["optimize.max_aspect"] == 2.5 and used["param.unit_in_edge_lengths"] == 2.0
    assert scene.tmesh_layout.max_aspect == 4.0 and scene.tmesh_layout.until == scene_until

    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    result = bpy.data.objects[source.name + "_tmesh"]
    assert result["tmesh_stages"].split(",")[-1] == scene_until, "the last call's until was remembered"

    with pytest.raises(TypeError):
        bpy.ops.object.tmesh_layout(no_such_setting=1)


def test_undo_removes_the_result_and_a_redo_with_a_changed_setting_replaces_it(scene):
    """What the redo panel does: undo the call, then execute it again with its properties and the changed one."""
    bpy.ops.ed.undo_push(message="before the layout")  # undo is off in background mode until the first push
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3)
    bpy.ops.ed.undo_push(message="sphere")
    name = bpy.context.active_object.name
    # undo=True: the call pushes an undo step as a call from the UI does (a script's call does not by default).
    assert bpy.ops.object.tmesh_layout("EXEC_DEFAULT", True, until="tmesh") == {"FINISHED"}
    assert bpy.data.objects.get(name + "_tmesh") is not None
    bpy.ops.ed.undo()
    assert bpy.data.objects.get(name + "_tmesh") is None and bpy.data.objects.get(name + "_tmesh_quads") is None
    source = bpy.data.objects[name]
    assert not source.hide_get() and bpy.context.view_layer.objects.active == source
    assert bpy.ops.object.tmesh_layout(until="field") == {"FINISHED"}
    assert bpy.data.objects[name + "_tmesh"]["tmesh_stages"] == "info,field"


def test_target_patches_and_max_patch_size(scene):
    """Target Patches gives at most that many patches, close to it (torus: its natural layout has 4); Max Patch Area bounds the
    largest patch area (object units squared)."""
    bpy.ops.mesh.primitive_torus_add(major_segments=48, minor_segments=16)
    source = bpy.context.active_object
    counts = {}
    for target in (0, 40, 120):
        assert bpy.ops.object.tmesh_layout(until="optimize", target_patches=target) == {"FINISHED"}
        counts[target] = json.loads(bpy.data.objects[source.name + "_tmesh"]["tmesh_stats"])["patches"]
    assert counts[0] < 20
    for target in (40, 120):
        assert 0.8 * target <= counts[target] <= target, counts
    assert bpy.ops.object.tmesh_layout(until="optimize", max_patch_area=0.25) == {"FINISHED"}
    stats = json.loads(bpy.data.objects[source.name + "_tmesh"]["tmesh_stats"])
    assert stats["optimization"]["largest_patch"] <= 0.25 * 1.1 and stats["patches"] > counts[0]


def test_input_errors_name_blender_polygons_and_select_them(scene):
    """With repair off, an input error names the triangles it found as the object's polygons (a quad is two
    triangles) and Select Problem selects exactly the polygons and vertices it names, in Edit Mode."""
    from tmesh_layout import job, mesh_io, operators

    # A strip of three quads whose middle quad is wound the other way: inconsistent orientation.
    verts = [(x, y, 0) for y in (0, 1) for x in range(4)]
    faces = [(0, 1, 5, 4), (1, 5, 6, 2), (2, 3, 7, 6)]
    obj = helpers.object_from_pydata("strip", verts, faces)
    scene.tmesh_layout.repair = False
    reports = helpers.Reports()
    assert operators.execute_layout(bpy.context, reports) == {"CANCELLED"}
    (message,) = reports.of("ERROR")
    assert "inconsistent orientation" in message and "(polygons " in message and "Select Problem" in message
    problem = job.problem_of(bpy.context)
    assert problem["object"] == obj.name and problem["polygons"] and set(problem["polygons"]) <= {0, 1, 2}
    assert 1 in problem["polygons"], "the middle quad is one of the two named"

    from test_register import _LayoutStub  # noqa: PLC0415 (the panel's draw recorder)
    from types import SimpleNamespace  # noqa: PLC0415

    from tmesh_layout import panel  # noqa: PLC0415

    log = []
    panel.VIEW3D_PT_tmesh_layout.draw(SimpleNamespace(layout=_LayoutStub(log)), bpy.context)
    assert ("operator", "object.tmesh_layout_select_problem", "") in log
    assert any(kind == "label" and "inconsistent" in t for kind, t, *_ in log)

    assert bpy.ops.object.tmesh_layout_select_problem() == {"FINISHED"}
    assert bpy.context.mode == "EDIT_MESH" and bpy.context.active_object == obj
    bpy.ops.object.mode_set(mode="OBJECT")
    selected = [p.index for p in obj.data.polygons if p.select]
    assert selected == problem["polygons"]

    # A non-manifold edge names its two vertices; the selection is that edge.
    fin = helpers.non_manifold_fin("fin")
    assert operators.execute_layout(bpy.context, helpers.Reports()) == {"CANCELLED"}
    assert job.problem_of(bpy.context)["vertices"] == [0, 1]
    assert bpy.ops.object.tmesh_layout_select_problem() == {"FINISHED"}
    bpy.ops.object.mode_set(mode="OBJECT")
    assert [v.index for v in fin.data.vertices if v.select] == [0, 1]
    assert sum(e.select for e in fin.data.edges) == 1 and not any(p.select for p in fin.data.polygons)

    # A success forgets the problem.
    scene.tmesh_layout.repair = True
    assert operators.execute_layout(bpy.context, helpers.Reports()) == {"FINISHED"}
    assert job.problem_of(bpy.context) is None
    assert not bpy.ops.object.tmesh_layout_select_problem.poll()

    # The message translation on its own: indices past the triangles are left alone.
    text, polys, verts_named = mesh_io.name_blender_elements(
        "triangle 3 references vertex 9; triangles 0 and 1 disagree", np.array([0, 0, 1, 1]))
    assert text == "triangle 3 (polygon 1) references vertex 9; triangles 0 and 1 (polygons 0 and 0) disagree"
    assert (polys, verts_named) == ([0, 1], [9])
    assert mesh_io.name_blender_elements("triangle 7 is odd", np.array([0]))[:2] == ("triangle 7 is odd", [])


@pytest.mark.parametrize("packer", ["SHELF", "BLENDER"])
def test_uv_margin_in_pixels_and_texel_density(scene, packer):
    """The patch islands are at least UV Margin pixels of a Texture Size texture apart and from the border, with
    either UV Packer; the texel density is reported, even over a flat grid (an isometric parametrization) and
    consistent with the UV area the islands take."""
    from conftest import assert_disjoint_inside

    from tmesh_layout import mesh_io

    bpy.ops.mesh.primitive_grid_add(x_subdivisions=40, y_subdivisions=20, size=2.0)
    obj = bpy.context.active_object
    obj.scale = (2.0, 1.0, 1.0)
    bpy.ops.object.transform_apply(scale=True)  # a 4 x 2 rectangle
    assert bpy.ops.object.tmesh_layout(until="optimize", texture_size=512, uv_margin=8.0, target_patches=8,
                                       uv_packer=packer) == {"FINISHED"}
    result = bpy.data.objects[obj.name + "_tmesh"]
    stats = json.loads(result["tmesh_stats"])
    me = result.data
    uv = np.empty(2 * len(me.loops), dtype=np.float32)
    me.uv_layers[mesh_io.UV_PATCHES].data.foreach_get("uv", uv)
    uv = uv.reshape(-1, 3, 2).astype(np.float64)
    patch = np.empty(len(me.polygons), dtype=np.int32)
    me.attributes[mesh_io.ATTR_PATCH].data.foreach_get("value", patch)
    assert stats["patches"] > 2 and np.all(patch >= 0)
    margin = 8.0 / 512
    lo = np.array([uv[patch == p].reshape(-1, 2).min(0) for p in range(stats["patches"])])
    hi = np.array([uv[patch == p].reshape(-1, 2).max(0) for p in range(stats["patches"])])
    # Grown by half the margin on every side, the islands still do not overlap and stay inside the square.
    assert_disjoint_inside(lo - margin / 2 + 1e-6, hi + margin / 2 - 1e-6, margin / 2)

    texels = stats["texel_density"]
    assert texels["texture_size"] == 512 and texels["min"] <= texels["median"] <= texels["max"]
    assert texels["max"] / texels["min"] < 1.05, texels  # flat and isometric: one density
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    uv_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    assert texels["median"] ** 2 * 8.0 == pytest.approx(uv_area * 512 ** 2, rel=0.05)
