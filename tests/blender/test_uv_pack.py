"""The UV Packer setting Blender (uv_pack.py: Blender's pack_islands on one rectangle per patch island) against the
shelf packer (packing.py): the same guarantees, at least as tight."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

from conftest import assert_disjoint_inside  # noqa: E402


@pytest.mark.parametrize("seed", [0, 1])
def test_random_rectangles_disjoint_padded_one_scale_and_as_tight(scene, seed):
    from tmesh_layout import packing, uv_pack

    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    rng = np.random.default_rng(seed)
    sizes = np.column_stack([rng.uniform(0.1, 5.0, 120), rng.uniform(0.1, 5.0, 120)])
    padding = 4.0 / 1024
    offsets, scale = uv_pack.pack_rectangles_blender(sizes, padding)
    assert np.all(np.isfinite(offsets)) and scale > 0
    assert_disjoint_inside(offsets - padding / 2, offsets + sizes * scale + padding / 2, padding / 2)
    shelf_offsets, shelf_scale = packing.pack_rectangles(sizes, padding)
    assert scale >= shelf_scale * 0.999, (scale, shelf_scale)  # the same rectangles at least as large
    # The scene is as it was: the temporary mesh is gone, the active object and the selection are back.
    assert bpy.context.active_object == cube and cube.select_get() and cube.mode == "OBJECT"
    assert not [m for m in bpy.data.meshes if m.name.startswith("tmesh_layout_pack")]
    assert [o.name for o in bpy.context.scene.objects] == [cube.name]
    again = uv_pack.pack_rectangles_blender(sizes.copy(), padding)
    assert np.array_equal(again[0], offsets) and again[1] == scale
    assert uv_pack.pack_rectangles_blender(np.zeros((0, 2)), padding)[0].shape == (0, 2)
    one, one_scale = uv_pack.pack_rectangles_blender([[4.0, 1.0]], 0.0)
    assert one_scale == pytest.approx(0.25, rel=1e-5) and np.allclose(one, 0.0, atol=1e-6)
    with pytest.raises(ValueError):
        uv_pack.pack_rectangles_blender(sizes, 0.5)


def _patch_uvs(obj):
    from tmesh_layout import mesh_io

    me = obj.data
    uv = np.empty(2 * len(me.loops))
    me.uv_layers[mesh_io.UV_PATCHES].data.foreach_get("uv", uv)
    patch = np.empty(len(me.polygons), dtype=np.int32)
    me.attributes[mesh_io.ATTR_PATCH].data.foreach_get("value", patch)
    loop_patch = np.repeat(patch, [p.loop_total for p in me.polygons])
    return uv.reshape(-1, 2), loop_patch


def test_blender_packer_moves_every_patch_rigidly_on_result_and_quads(scene):
    """Suzanne under Subdivision Surface 1: with UV Packer Blender every patch's UVs (on the result and on the quad
    mesh) are its shelf-packed UVs moved by a translation of its own and scaled by one common factor (axis-aligned,
    unrotated, one island per patch), the islands UV Margin apart and from the border, and the square at least as
    full as the shelf packer's."""
    from tmesh_layout import mesh_io

    bpy.ops.mesh.primitive_monkey_add()
    src = bpy.context.active_object
    src.modifiers.new("Subdivision", "SUBSURF").levels = 1
    margin_px, size = 4.0, 1024
    runs = {}
    for packer in ("SHELF", "BLENDER"):
        bpy.context.view_layer.objects.active = src
        assert bpy.ops.object.tmesh_layout(until="optimize", uv_packer=packer, uv_margin=margin_px,
                                           texture_size=size) == {"FINISHED"}
        result = bpy.data.objects[src.name + "_tmesh"]
        assert result.data.uv_layers.active.name == mesh_io.UV_PATCHES
        runs[packer] = [_patch_uvs(result), _patch_uvs(bpy.data.objects[src.name + "_tmesh_quads"])]
    assert bpy.context.active_object.name == src.name + "_tmesh"
    assert not [m for m in bpy.data.meshes if m.name.startswith("tmesh_layout_pack")]
    fills = {}
    for which in (0, 1):  # result, quad mesh
        (shelf, patch), (blender, patch_b) = runs["SHELF"][which], runs["BLENDER"][which]
        assert np.array_equal(patch, patch_b)
        n = int(patch.max()) + 1
        assert n > 10
        lo = {}
        hi = {}
        for name, uv in (("SHELF", shelf), ("BLENDER", blender)):
            lo[name] = np.array([uv[patch == p].min(0) for p in range(n)])
            hi[name] = np.array([uv[patch == p].max(0) for p in range(n)])
            margin = margin_px / size
            assert_disjoint_inside(lo[name] - margin / 2 + 1e-6, hi[name] + margin / 2 - 1e-6, margin / 2)
            fills[name, which] = float(np.prod(hi[name] - lo[name], axis=1).sum())
        big = int(np.argmax(np.prod(hi["SHELF"] - lo["SHELF"], axis=1)))
        k = (hi["BLENDER"][big] - lo["BLENDER"][big]) / (hi["SHELF"][big] - lo["SHELF"][big])
        assert k[0] == pytest.approx(k[1], rel=1e-4)  # no rotation, no stretch
        predicted = lo["BLENDER"][patch] + (shelf - lo["SHELF"][patch]) * k[0]
        assert np.abs(predicted - blender).max() < 1e-5  # float32 UVs
    assert fills["BLENDER", 0] >= fills["SHELF", 0] * 0.999, fills
