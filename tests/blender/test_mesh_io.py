"""mesh_io's readers and writers on real Blender meshes with known arrays (independent of which native
stages exist, so the param/tmesh write-back is checked before those stages are implemented)."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

import helpers  # noqa: E402


@pytest.fixture
def grid(scene):
    """A 4 x 4 quad grid triangulated into the result layout (polygon t == triangle t)."""
    from tmesh_layout import mesh_io

    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4)
    src = bpy.context.active_object
    arrays = mesh_io.read_mesh(src.data)
    me = mesh_io.mesh_from_triangles("grid_tri", arrays.vertices, arrays.triangles)
    obj = bpy.data.objects.new("grid_tri", me)
    scene.collection.objects.link(obj)
    return src, arrays, obj


def test_read_mesh_matches_loop_triangles(grid):
    src, arrays, obj = grid
    assert arrays.vertices.dtype == np.float64 and arrays.vertices.flags["C_CONTIGUOUS"]
    assert arrays.triangles.dtype == np.int32 and arrays.triangles.shape == (32, 3)
    assert np.array_equal(np.bincount(arrays.tri_poly), np.full(16, 2))
    loop_vert = np.empty(len(src.data.loops), dtype=np.int32)
    src.data.loops.foreach_get("vertex_index", loop_vert)
    assert np.array_equal(loop_vert[arrays.tri_loops], arrays.triangles)
    topo = helpers.topology(obj.data)
    assert topo["faces"] == 32 and topo["euler_characteristic"] == 1 and topo["boundary_loops"] == 1


def test_marked_edges(grid):
    from tmesh_layout import mesh_io

    src = grid[0]
    me = src.data
    n = len(me.edges)
    sharp = np.zeros(n, dtype=bool)
    sharp[[0, 3]] = True
    seam = np.zeros(n, dtype=bool)
    seam[[5]] = True
    crease = np.zeros(n, dtype=np.float32)
    crease[[7, 8]] = (1.0, 0.2)
    me.edges.foreach_set("use_edge_sharp", sharp)
    me.edges.foreach_set("use_seam", seam)
    me.edges.foreach_set("crease", crease)
    ev = mesh_io.edge_vertices(me)

    def pairs(idx):
        return {tuple(p) for p in ev[idx].tolist()}

    assert {tuple(p) for p in mesh_io.marked_edges(me).tolist()} == pairs([0, 3])
    got = mesh_io.marked_edges(me, use_sharp=False, use_seams=True, use_creases=True, crease_threshold=0.5)
    assert {tuple(p) for p in got.tolist()} == pairs([5, 7])
    assert mesh_io.marked_edges(me, use_sharp=False).shape == (0, 2)


def test_edge_lookup_and_sharp_edges(grid):
    from tmesh_layout import mesh_io

    me = grid[2].data
    ev = mesh_io.edge_vertices(me)
    lookup = mesh_io.EdgeLookup(me)
    assert np.array_equal(lookup.find(ev[:, ::-1]), np.arange(len(ev)))
    assert lookup.find([[0, 0]])[0] == -1
    assert mesh_io.write_sharp_edges(me, ev[[2, 4, 4]]) == 2
    sharp = np.empty(len(me.edges), dtype=bool)
    me.edges.foreach_get("use_edge_sharp", sharp)
    assert set(np.flatnonzero(sharp)) == {2, 4}


def test_singularities(grid):
    from tmesh_layout import mesh_io

    obj = grid[2]
    me = obj.data
    mesh_io.write_singularities(obj, me, np.array([3, 7], dtype=np.int32), np.array([0.25, -0.25]))
    mesh_io.write_singularities(obj, me, np.array([7, 9], dtype=np.int32), np.array([-0.25, 0.5]))  # replaces
    values = np.empty(len(me.vertices), dtype=np.float32)
    me.attributes[mesh_io.ATTR_SINGULARITY].data.foreach_get("value", values)
    expected = np.zeros(len(me.vertices))
    expected[[7, 9]] = (-0.25, 0.5)
    assert np.array_equal(values, expected)
    assert len(obj.vertex_groups) == 1
    group = obj.vertex_groups[mesh_io.GROUP_SINGULARITIES]
    assert {v.index for v in me.vertices if v.groups} == {7, 9} and group.weight(9) == 1.0


def test_corner_uv_layer(grid):
    from tmesh_layout import mesh_io

    me = grid[2].data
    n_tri = len(me.polygons)
    corner_uv = np.random.default_rng(1).random((3 * n_tri, 2))
    tri_loops = np.arange(3 * n_tri).reshape(-1, 3)
    mesh_io.write_corner_uv(me, mesh_io.UV_PARAM, corner_uv, tri_loops)
    uv = np.empty(2 * len(me.loops), dtype=np.float32)
    me.uv_layers[mesh_io.UV_PARAM].data.foreach_get("uv", uv)
    assert np.allclose(uv.reshape(-1, 2), corner_uv, atol=1e-6)
    with pytest.raises(ValueError):
        mesh_io.write_corner_uv(me, mesh_io.UV_PARAM, corner_uv[:-3], tri_loops)


def test_patches_attribute_face_maps_and_seams(grid):
    from tmesh_layout import mesh_io

    obj = grid[2]
    me = obj.data
    face_centre = np.array([p.center[:] for p in me.polygons])
    patch = (face_centre[:, 0] > 0).astype(np.int32)  # left / right half of the grid
    poly_patch = mesh_io.write_patches(obj, me, patch, np.arange(len(patch)), 2)
    assert np.array_equal(poly_patch, patch)
    ids = np.empty(len(me.polygons), dtype=np.int32)
    me.attributes[mesh_io.ATTR_PATCH].data.foreach_get("value", ids)
    assert np.array_equal(ids, patch)
    assert [fm.name for fm in obj.face_maps] == ["patch_0", "patch_1"]
    fmv = np.empty(len(me.polygons), dtype=np.int32)
    me.face_maps[0].data.foreach_get("value", fmv)
    assert np.array_equal(fmv, patch)
    # Seams exactly on the 4 grid edges of the line x == 0.
    seam = np.empty(len(me.edges), dtype=bool)
    me.edges.foreach_get("use_seam", seam)
    co = helpers.vertex_array(me)
    ev = mesh_io.edge_vertices(me)
    on_line = (np.abs(co[ev[:, 0], 0]) < 1e-6) & (np.abs(co[ev[:, 1], 0]) < 1e-6)
    assert np.array_equal(seam, on_line) and on_line.sum() == 4


def test_polygon_majority():
    from tmesh_layout import mesh_io

    tri_poly = np.array([0, 0, 0, 1, 1, 2, 3, 3])
    values = np.array([5, 2, 5, 7, 1, -1, 4, 4])
    assert mesh_io.polygon_values(values, tri_poly, 5).tolist() == [5, 1, -1, 4, -1]
    assert mesh_io.polygon_values([3, 1], [0, 1], 2).tolist() == [3, 1]


def test_face_colours(grid):
    from tmesh_layout import mesh_io

    me = grid[2].data
    rgba = np.zeros((len(me.polygons), 4), dtype=np.float32)
    rgba[:, 3] = 1.0
    rgba[::2, 0] = 1.0
    attr = mesh_io.write_face_colors(me, rgba)
    assert me.color_attributes.active_color.name == mesh_io.ATTR_COLOR
    col = np.empty(4 * len(me.loops), dtype=np.float32)
    attr.data.foreach_get("color", col)
    col = col.reshape(-1, 4)
    assert np.allclose(col[0::6, 0], 1.0) and np.allclose(col[3::6, 0], 0.0)
