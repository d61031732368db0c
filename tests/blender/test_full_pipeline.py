"""Every stage the native build has, on a few meshes, and the write-back of every array it produces.

These tests run the whole pipeline (until = ALL): a failure here may be a failure of a native stage; the
message says which stage and why."""

import json
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

import helpers  # noqa: E402
from conftest import SCRIPTS_DIR, assert_disjoint_inside, shared_mesh, signed_areas  # noqa: E402


def expected_scale(vertices):
    return float(np.abs(vertices).max())


def _make(kind):
    if kind == "cube.obj":
        return helpers.import_obj(shared_mesh("cube.obj"))
    if kind == "torus":
        bpy.ops.mesh.primitive_torus_add(major_segments=48, minor_segments=20)
        return bpy.context.active_object
    if kind == "sample":
        if SCRIPTS_DIR not in sys.path:
            sys.path.insert(0, SCRIPTS_DIR)
        import make_sample

        obj = make_sample.make_sample()  # the default sample, as setup.sh runs it
        helpers.make_active(obj)
        return obj
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["cube.obj", "torus", "sample"])
def test_all_stages_and_write_back(scene, kind):
    from tmesh_layout import job, mesh_io, options_map, packing
    from tmesh_layout.properties import settings_dict

    obj = _make(kind)
    scene.tmesh_layout.until = "ALL"
    expected = helpers.topology(obj.data)
    before = helpers.vertex_array(obj.data).copy()

    result, res = job.run_sync(bpy.context, obj, settings_dict(scene.tmesh_layout))

    assert np.array_equal(helpers.vertex_array(obj.data), before), "source changed"
    assert res.stages[:2] == ["info", "field"] and set(res.stages) <= set(options_map.STAGES)
    stats = json.loads(result["tmesh_stats"])
    assert stats["euler_characteristic"] == expected["euler_characteristic"]
    assert stats["index_sum"] == pytest.approx(expected["euler_characteristic"])
    me = result.data
    n_tri = expected["triangles"]
    assert len(me.polygons) == n_tri
    written = []

    # field: feature edges marked sharp, exactly; singularities as attribute and vertex group.
    sharp = np.empty(len(me.edges), dtype=bool)
    me.edges.foreach_get("use_edge_sharp", sharp)
    ev = mesh_io.edge_vertices(me)
    marked = {tuple(sorted(p)) for p in ev[sharp].tolist()}
    assert marked == {tuple(sorted(p)) for p in res.feature_edges.tolist()}
    if kind == "cube.obj":
        assert len(marked) == 12 * 13  # 12 cube edges of 13 segments
    values = np.empty(len(me.vertices), dtype=np.float32)
    me.attributes[mesh_io.ATTR_SINGULARITY].data.foreach_get("value", values)
    expected_values = np.zeros(len(me.vertices))
    expected_values[res.singular_vertices] = res.singular_indices
    assert np.allclose(values, expected_values)
    assert values.sum() == pytest.approx(expected["euler_characteristic"])
    group = result.vertex_groups[mesh_io.GROUP_SINGULARITIES]
    members = {v.index for v in me.vertices if any(g.group == group.index for g in v.groups)}
    assert members == set(res.singular_vertices.tolist())
    written += ["feature_edges", "singularities"]

    corner_uv = getattr(res, "corner_uv", None)
    if corner_uv is not None:
        assert corner_uv.shape == (3 * n_tri, 2)
        uv = np.empty(2 * len(me.loops), dtype=np.float32)
        me.uv_layers[mesh_io.UV_PARAM].data.foreach_get("uv", uv)
        scale = max(1.0, float(np.abs(corner_uv).max()))
        assert np.allclose(uv.reshape(-1, 2), corner_uv, atol=1e-5 * scale)
        written.append("corner_uv")

    tri_patch = getattr(res, "triangle_patch", None)
    if tri_patch is not None:
        ids = np.empty(n_tri, dtype=np.int32)
        me.attributes[mesh_io.ATTR_PATCH].data.foreach_get("value", ids)
        assert np.array_equal(ids, tri_patch)
        n_patches = res.patch_sizes.shape[0]
        assert [fm.name for fm in result.face_maps] == ["patch_%d" % p for p in range(n_patches)]
        fmv = np.empty(n_tri, dtype=np.int32)
        me.face_maps[0].data.foreach_get("value", fmv)
        assert np.array_equal(fmv, tri_patch)
        # Seams: exactly the edges between triangles of different patches.
        loop_edge = np.empty(len(me.loops), dtype=np.int32)
        me.loops.foreach_get("edge_index", loop_edge)
        lf = mesh_io.loop_faces(me)
        per_edge = {}
        for e, f in zip(loop_edge.tolist(), lf.tolist()):
            per_edge.setdefault(e, set()).add(int(tri_patch[f]))
        seam = np.empty(len(me.edges), dtype=bool)
        me.edges.foreach_get("use_seam", seam)
        assert {e for e, s in per_edge.items() if len(s) > 1} == set(np.flatnonzero(seam).tolist())
        uv = np.empty(2 * len(me.loops), dtype=np.float32)
        me.uv_layers[mesh_io.UV_PATCHES].data.foreach_get("uv", uv)
        uv = uv.reshape(-1, 2)
        assert uv.min() >= -1e-6 and uv.max() <= 1 + 1e-6
        # The packed layout of the native patch-local corners, every UV triangle positive, disjoint islands.
        settings = bpy.context.scene.tmesh_layout
        expected_uv = packing.patch_uvs(res.corner_patch_uv, tri_patch, res.patch_sizes,
                                        padding=settings.uv_margin / settings.texture_size)
        assert np.allclose(uv, expected_uv, atol=1e-5)
        signed = signed_areas(expected_uv)
        assert np.all(signed[tri_patch >= 0] > 0), "flipped or collapsed TMesh Patches UV triangles"
        corner_patch = np.repeat(tri_patch, 3)
        ok = corner_patch >= 0
        lo = np.full((n_patches, 2), np.inf)
        hi = np.full((n_patches, 2), -np.inf)
        np.minimum.at(lo, corner_patch[ok], expected_uv[ok])
        np.maximum.at(hi, corner_patch[ok], expected_uv[ok])
        used = np.isfinite(lo[:, 0])
        assert_disjoint_inside(lo[used], hi[used], 0.0)  # the UV islands
        assert stats["patches"] == n_patches
        written.append("triangle_patch")
    quads = getattr(res, "quads", None)
    quad_objects = job.find_quad_objects(obj.name)
    if quads is not None and len(quads):
        assert [o.name for o in quad_objects] == [obj.name + "_tmesh_quads"]
        qme = quad_objects[0].data
        assert len(qme.polygons) == len(quads) and all(p.loop_total == 4 for p in qme.polygons)
        assert np.allclose(helpers.vertex_array(qme), res.quad_vertices, atol=1e-5 * max(1.0, expected_scale(before)))
        quad_patch = getattr(res, "quad_patch", None)
        if quad_patch is not None:
            ids = np.empty(len(qme.polygons), dtype=np.int32)
            qme.attributes[mesh_io.ATTR_PATCH].data.foreach_get("value", ids)
            assert np.array_equal(ids, quad_patch)
            assert set(np.unique(quad_patch[quad_patch >= 0]).tolist()) <= set(range(res.patch_sizes.shape[0]))
        written.append("quads")
    else:
        assert quad_objects == []
    fit_points = getattr(res, "fit_control_points", None)
    fit_objects = job.find_fit_objects(obj.name)
    if fit_points is not None:
        # The fitted control mesh: one polygon per patch, creased feature edges, under a Catmull-Clark modifier.
        assert [o.name for o in fit_objects] == [obj.name + "_tmesh_fit"]
        fob = fit_objects[0]
        fme = fob.data
        assert len(fme.polygons) == len(res.fit_faces) == len(res.fit_face_patch)
        assert [p.loop_total for p in fme.polygons] == [len(f) for f in res.fit_faces]
        fit_patch = np.empty(len(fme.polygons), dtype=np.int32)
        fme.attributes[mesh_io.ATTR_PATCH].data.foreach_get("value", fit_patch)
        assert np.array_equal(fit_patch, res.fit_face_patch)
        assert set(fit_patch.tolist()) == set(range(res.patch_sizes.shape[0]))
        assert np.allclose(helpers.vertex_array(fme), fit_points, atol=1e-5 * max(1.0, expected_scale(before)))
        creases = mesh_io.read_edge_creases(fme)
        assert int((creases > 0.99).sum()) == len(res.fit_creases)
        assert fob.hide_render, "the fitted surface must not cover the result in renders"
        mods = [m for m in fob.modifiers if m.type == "SUBSURF"]
        assert len(mods) == 1 and mods[0].subdivision_type == "CATMULL_CLARK"
        assert 0.0 <= stats["fit_l2"] <= stats["fit_linf"] < 0.5
        # The evaluated preview is a closed or bounded smooth surface with the source's Euler characteristic.
        ev = fob.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
        assert len(ev.vertices) - len(ev.edges) + len(ev.polygons) == stats["euler_characteristic"]
        fob.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh_clear()
        written.append("fit")
    else:
        assert fit_objects == []

    # The binding contract: a stage that ran hands its arrays over.
    missing = [a for stage, arrays in (("param", ("corner_uv",)), ("tmesh", ("triangle_patch", "corner_patch_uv",
               "patch_sizes"))) if stage in res.stages for a in arrays if getattr(res, a, None) is None]
    print("%s: stages %s, written %s" % (kind, res.stages, written))
    assert not missing, "stages %s ran but the result has no %s" % (res.stages, ", ".join(missing))


def test_rerun_replaces_result_and_quads(scene):
    from tmesh_layout import job
    from tmesh_layout.properties import settings_dict

    bpy.ops.mesh.primitive_torus_add(major_segments=48, minor_segments=20)
    obj = bpy.context.active_object
    scene.tmesh_layout.until = "ALL"
    job.run_sync(bpy.context, obj, settings_dict(scene.tmesh_layout))
    job.run_sync(bpy.context, obj, settings_dict(scene.tmesh_layout))
    assert [o.name for o in job.find_result_objects(obj.name)] == [obj.name + "_tmesh"]
    assert len(job.find_quad_objects(obj.name)) <= 1
    scene.tmesh_layout.until = "field"
    job.run_sync(bpy.context, obj, settings_dict(scene.tmesh_layout))
    assert job.find_quad_objects(obj.name) == [], "a stale quad mesh of an earlier run was left"
    assert job.find_fit_objects(obj.name) == [], "a stale fitted surface of an earlier run was left"
    assert sorted(o.name for o in bpy.data.objects) == sorted([obj.name, obj.name + "_tmesh"])


def run_job(obj, settings):
    """The add-on's job on obj with the scene's settings, prepared and run as the operator does; returns it."""
    from tmesh_layout import job
    from tmesh_layout.properties import settings_dict

    prepared = job.prepare_job(bpy.context, obj, settings_dict(settings))
    prepared.run()
    return prepared


def fresh_run_matching(obj, settings, reused, keys):
    """Runs the job again from an empty cache with the same settings; its stats under `keys` must equal those of the
    `reused` result (a rerun from a later stage). Returns the fresh result."""
    from tmesh_layout import job

    job.clear_cache()
    fresh = run_job(obj, settings)
    assert not fresh.reused
    for key in keys:
        assert reused.stats[key] == fresh.result.stats[key], key
    return fresh.result


def test_later_settings_reuse_the_parametrization(scene):
    from tmesh_layout import job

    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.active_object
    obj.modifiers.new("sub", "SUBSURF").levels = 3
    job.clear_cache()
    settings = scene.tmesh_layout
    settings.until = "ALL"
    first_job = run_job(obj, settings)
    assert not first_job.reused
    # Only an optimization setting changes: the field and parametrization are reused.
    settings.max_aspect = 2.0
    again = run_job(obj, settings)
    assert again.reused and again.result.stats["rerun_from"] == "tmesh"
    assert again.result.stats["seconds"]["param"] == first_job.result.stats["seconds"]["param"]
    # ... and gives what a full run with those settings gives.
    fresh = fresh_run_matching(obj, settings, again.result, ("patches", "t_joints", "initial_patches", "fit_l2"))
    assert np.array_equal(again.result.triangle_patch, fresh.triangle_patch)
    # An early setting changes: everything runs again.
    settings.sharp_angle_degrees = 50.0
    other = run_job(obj, settings)
    assert not other.reused and "rerun_from" not in other.result.stats


def test_feature_curves_setting_reaches_the_native_run(scene):
    """Feature Curves off: the cube's sharp edges constrain nothing (the field follows its curvature alone)."""
    from tmesh_layout import job

    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.active_object
    job.clear_cache()
    settings = scene.tmesh_layout
    settings.until = "field"
    assert settings.feature_curves  # on by default, like the native option
    with_curves = run_job(obj, settings)
    assert with_curves.result.stats["feature_edges"] > 0
    settings.feature_curves = False
    without = run_job(obj, settings)
    assert not without.reused
    assert without.result.stats["feature_edges"] == 0
    assert without.result.stats["triangles"] == with_curves.result.stats["triangles"]


def test_sharp_contrast_setting_reaches_the_native_run(scene):
    """Under Subdivision Surface 2, Suzanne's creases at the Sharp Angle bend little more than her surface around them:
    by default some are curvature, with Sharp Contrast 0 every one is a feature curve; the cube's edges are features
    either way."""
    from tmesh_layout import job

    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    obj.modifiers.new("Subdivision", "SUBSURF").levels = 2
    job.clear_cache()
    settings = scene.tmesh_layout
    settings.until = "field"
    assert settings.sharp_contrast > 0
    default = run_job(obj, settings)
    settings.sharp_contrast = 0.0
    every = run_job(obj, settings)
    assert not every.reused
    assert every.result.stats["low_contrast_sharp_edges"] == 0
    assert default.result.stats["low_contrast_sharp_edges"] > 0
    assert default.result.stats["feature_edges"] < every.result.stats["feature_edges"]
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    settings.sharp_contrast = 5.0
    kept = run_job(cube, settings)
    assert kept.result.stats["low_contrast_sharp_edges"] == 0 and kept.result.stats["feature_edges"] > 0


def test_align_singularities_setting_reaches_the_native_run(scene):
    from tmesh_layout import job

    # An icosphere from arrays: the same input in every Blender session (a UV sphere primitive is numbered differently
    # per session, and its alignment need not apply).
    obj = helpers.icosphere("AlignSettingSphere", 3)
    job.clear_cache()
    settings = scene.tmesh_layout
    settings.until = "tmesh"
    assert settings.align_singularities  # on by default, like the native option
    aligned = run_job(obj, settings)
    stats = aligned.result.stats
    assert "align_pairs" in stats and stats["align_pairs"] > 0
    assert stats["align_applied"] and stats["align_constraints"] >= stats["aligned_pairs"] > 0
    assert stats["align_graph_aligned_after"] > stats["align_graph_aligned_before"]
    # Only an alignment setting changes: the first parametrization is reused, the alignment runs again.
    settings.align_aspect = 1000.0  # only pairs already aligned qualify
    strict = run_job(obj, settings)
    assert strict.reused and strict.result.stats["rerun_from"] == "align"
    assert strict.result.stats["seconds"]["param"] == stats["seconds"]["param"]
    assert strict.result.stats["align_constraints"] < stats["align_constraints"]
    # Switched off: the first parametrization as it was, without the second solve.
    settings.align_singularities = False
    plain = run_job(obj, settings)
    assert plain.reused and plain.result.stats["rerun_from"] == "align"
    assert "align_pairs" not in plain.result.stats and "align" not in plain.result.stats["seconds"]
    # The applied alignment moved cones: the maps differ (a count such as T-joints need not).
    assert not np.array_equal(plain.result.corner_uv, aligned.result.corner_uv)
    # ... which is what a fresh run without alignment gives.
    fresh_run_matching(obj, settings, plain.result, ("fine_quads", "patches", "t_joints", "stiffening_iterations"))


def test_fit_level_zero_writes_one_polygon_per_patch(scene):
    from tmesh_layout import job, mesh_io
    from tmesh_layout.properties import settings_dict

    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.active_object
    obj.modifiers.new("sub", "SUBSURF").levels = 3
    scene.tmesh_layout.until = "ALL"
    scene.tmesh_layout.fit_level = 0
    job.run_sync(bpy.context, obj, settings_dict(scene.tmesh_layout))
    [fit] = job.find_fit_objects(obj.name)
    stats = json.loads(job.find_result_objects(obj.name)[0][job.PROP_STATS])
    assert len(fit.data.polygons) == stats["patches"]
    ids = np.empty(len(fit.data.polygons), dtype=np.int32)
    fit.data.attributes[mesh_io.ATTR_PATCH].data.foreach_get("value", ids)
    assert np.array_equal(ids, np.arange(stats["patches"]))


def test_reindexed_mesh_reports_in_the_callers_order():
    """A mesh the native side re-indexes for locality (mesh.reorder_min_triangles) comes back in the caller's order:
    every corner's (u, v) and patch-local (s, t) keep the input triangles' orientation, and the singular vertices of a
    subdivided cube are its eight corners, named by their input ids."""
    from conftest import load_native

    if SCRIPTS_DIR not in sys.path:
        sys.path.insert(0, SCRIPTS_DIR)
    import benchmark

    native = load_native()
    verts = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    V = np.array(verts, dtype=np.float64)
    F = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], dtype=np.int32)
    for _ in range(4):  # 1-to-4 midpoint splits: the new vertices after the old ones, as Blender's Subdivide
        V, F = benchmark.subdivide(V, F)
    opts = native.Options()
    opts.until = "tmesh"
    results = {}
    for threshold in (0, -1):
        opts.mesh.reorder_min_triangles = threshold
        res = native.run(V, F, opts)
        assert res.stats["flipped_triangles"] == 0
        assert np.all(signed_areas(res.corner_uv) > 0), "corner (u, v) not in the input triangles' order"
        assert np.all(res.triangle_patch >= 0)
        assert np.all(signed_areas(res.corner_patch_uv) > 0)
        assert sorted(res.singular_vertices.tolist()) == list(range(8))  # the cube's corners keep ids 0..7
        results[threshold] = res
    assert results[0].stats["euler_characteristic"] == results[-1].stats["euler_characteristic"] == 2


def test_shading_and_the_active_uv_map_are_ready_for_texturing(scene):
    """The source's shading per face goes to the result and to the fine quads, and the packed patch UVs are the
    active and render-active UV map (what a bake, texture painting and glTF's TEXCOORD_0 use)."""
    from tmesh_layout import job, mesh_io
    from tmesh_layout.properties import settings_dict

    bpy.ops.mesh.primitive_torus_add(major_segments=48, minor_segments=20)
    obj = bpy.context.active_object
    # Smooth where x > 0, flat elsewhere: the parts are told apart by position, independently of the add-on.
    smooth = np.array([p.center.x > 0 for p in obj.data.polygons])
    obj.data.polygons.foreach_set("use_smooth", smooth)
    obj.data.update()  # so that the evaluated mesh the job reads has the new shading
    scene.tmesh_layout.until = "ALL"
    result, res = job.run_sync(bpy.context, obj, settings_dict(scene.tmesh_layout))

    me = result.data
    assert me.uv_layers.active.name == mesh_io.UV_PATCHES
    assert [layer.name for layer in me.uv_layers if layer.active_render] == [mesh_io.UV_PATCHES]
    source_poly = np.empty(len(me.polygons), dtype=np.int32)
    me.attributes[mesh_io.ATTR_SOURCE_POLYGON].data.foreach_get("value", source_poly)
    result_smooth = np.empty(len(me.polygons), dtype=bool)
    me.polygons.foreach_get("use_smooth", result_smooth)
    assert np.array_equal(result_smooth, smooth[source_poly])

    quads = job.find_quad_objects(obj.name)[0].data
    quad_smooth = np.empty(len(quads.polygons), dtype=bool)
    quads.polygons.foreach_get("use_smooth", quad_smooth)
    x = np.array([p.center.x for p in quads.polygons])
    size = float(np.ptp(helpers.vertex_array(obj.data)[:, 0]))
    far = np.abs(x) > 0.02 * size  # quads clear of the line between the two shadings
    assert far.sum() > 0.9 * len(x)
    assert np.array_equal(quad_smooth[far], x[far] > 0)

    # The fine quads carry the result's packed patch UVs: each quad a square of the common texel size, axis-aligned,
    # counter-clockwise, inside the bounding box of its patch's island on the result.
    assert quads.uv_layers.active.name == mesh_io.UV_PATCHES
    assert [layer.name for layer in quads.uv_layers if layer.active_render] == [mesh_io.UV_PATCHES]
    quv = np.empty(2 * len(quads.loops), dtype=np.float32)
    quads.uv_layers[mesh_io.UV_PATCHES].data.foreach_get("uv", quv)
    quv = quv.reshape(-1, 4, 2).astype(np.float64)
    quad_patch = np.empty(len(quads.polygons), dtype=np.int32)
    quads.attributes[mesh_io.ATTR_PATCH].data.foreach_get("value", quad_patch)
    inside = quad_patch >= 0
    assert inside.all()
    sides = np.roll(quv, -1, axis=1) - quv
    lengths = np.linalg.norm(sides, axis=2)
    unit = float(np.median(lengths))
    assert np.allclose(lengths, unit, rtol=1e-3)
    assert np.allclose(np.min(np.abs(sides), axis=2), 0, atol=1e-4 * unit)  # each side along u or v
    nxt = np.roll(quv, -1, axis=1)
    area = 0.5 * np.sum(quv[:, :, 0] * nxt[:, :, 1] - nxt[:, :, 0] * quv[:, :, 1], axis=1)
    assert np.all(area > 0)
    # On the islands of the result's UVs: within a fine quad of its patch's triangles (a triangle across a patch
    # border belongs to one side), and the islands of the patches (their quads and triangles together) disjoint.
    ruv = np.empty(2 * len(me.loops), dtype=np.float32)
    me.uv_layers[mesh_io.UV_PATCHES].data.foreach_get("uv", ruv)
    ruv = ruv.reshape(-1, 3, 2).astype(np.float64)
    tri_patch = np.empty(len(me.polygons), dtype=np.int32)
    me.attributes[mesh_io.ATTR_PATCH].data.foreach_get("value", tri_patch)
    patches = np.unique(quad_patch)
    lo, hi = np.empty((len(patches), 2)), np.empty((len(patches), 2))
    for i, p in enumerate(patches):
        t, q = ruv[tri_patch == p].reshape(-1, 2), quv[quad_patch == p].reshape(-1, 2)
        assert np.all(q >= t.min(0) - unit) and np.all(q <= t.max(0) + unit), p
        both = np.vstack([t, q])
        lo[i], hi[i] = both.min(0), both.max(0)
    assert_disjoint_inside(lo, hi, 0.0)


def test_custom_normals_are_carried_over(scene):
    """Custom split normals of the source (here all tilted towards +x) are the result's, corner by corner; a coarse
    source, refined for the layout, keeps its shading per face and says that its custom normals were not
    carried over."""
    from tmesh_layout import mesh_io

    bpy.ops.mesh.primitive_grid_add(x_subdivisions=40, y_subdivisions=40, size=2.0)
    obj = bpy.context.active_object
    me = obj.data
    tilted = np.tile(np.array([0.6, 0.0, 0.8]), (len(me.loops), 1))
    mesh_io.set_custom_loop_normals(me, tilted)
    assert me.has_custom_normals
    assert bpy.ops.object.tmesh_layout(until="field") == {"FINISHED"}
    result = bpy.data.objects[obj.name + "_tmesh"]
    assert result.data.has_custom_normals
    got = mesh_io.custom_loop_normals(result.data)
    expected = mesh_io.custom_loop_normals(me)[mesh_io.read_mesh(me).tri_loops.reshape(-1)]
    assert np.allclose(got, expected, atol=1e-3)
    assert "custom normals" not in result["tmesh_warnings"]

    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    mesh_io.set_custom_loop_normals(cube.data, np.tile(np.array([0.0, 0.0, 1.0]), (len(cube.data.loops), 1)))
    assert bpy.ops.object.tmesh_layout(until="field") == {"FINISHED"}
    refined = bpy.data.objects[cube.name + "_tmesh"]
    assert json.loads(refined["tmesh_stats"])["refinement_levels"] > 0
    assert "custom normals are not carried over" in refined["tmesh_warnings"]
