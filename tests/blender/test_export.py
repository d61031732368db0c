"""What survives an export of the result: glTF (read back from its JSON and binary buffer) keeps the patch id itself
with its Attributes option and has the packed patch UV map as TEXCOORD_0; FBX (imported back) keeps the colours per
patch (Patch Colors) and the patch UV map first."""

import json
import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def _read_gltf(path):
    """The first primitive of the first mesh: {attribute: array} and the triangle indices (#T x 3)."""
    with open(path) as f:
        doc = json.load(f)
    with open(os.path.join(os.path.dirname(path), doc["buffers"][0]["uri"]), "rb") as f:
        blob = f.read()

    def accessor(i):
        acc = doc["accessors"][i]
        view = doc["bufferViews"][acc["bufferView"]]
        dtype = np.dtype(_COMPONENTS[acc["componentType"]])
        width = _WIDTH[acc["type"]]
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        data = np.frombuffer(blob, dtype=dtype, count=acc["count"] * width, offset=start).reshape(acc["count"], width)
        if acc.get("normalized"):
            data = data.astype(np.float64) / np.iinfo(dtype).max
        return data

    (mesh,) = doc["meshes"]
    assert len(mesh["primitives"]) == 1, "one material, one primitive"
    prim = mesh["primitives"][0]
    return {name: accessor(i) for name, i in prim["attributes"].items()}, accessor(prim["indices"]).reshape(-1, 3)


def _lay_out(patch_colors):
    """A torus laid out into about 12 patches; the result (selected) and its patch count."""
    bpy.ops.mesh.primitive_torus_add(major_segments=48, minor_segments=16)
    source = bpy.context.active_object
    assert bpy.ops.object.tmesh_layout(until="optimize", target_patches=12,
                                       write_patch_colors=patch_colors) == {"FINISHED"}
    result = bpy.data.objects[source.name + "_tmesh"]
    assert bpy.context.selected_objects == [result]
    assert len(result.data.color_attributes) == int(patch_colors)
    return result, json.loads(result["tmesh_stats"])["patches"]


def test_gltf_keeps_patch_ids_and_the_patch_uvs_first(scene, tmp_path):
    result, patches = _lay_out(patch_colors=False)
    path = str(tmp_path / "result.gltf")
    bpy.ops.export_scene.gltf(filepath=path, export_format="GLTF_SEPARATE", use_selection=True,
                              export_attributes=True, export_colors=False)
    attributes, triangles = _read_gltf(path)
    assert {"_TMESH_PATCH", "TEXCOORD_0", "TEXCOORD_1"} <= set(attributes) and "COLOR_0" not in attributes
    patch = attributes["_TMESH_PATCH"][:, 0]
    # Each triangle is one face of the result: its three corners carry one patch.
    corners = patch[triangles]
    assert np.all(corners[:, 0] == corners[:, 1]) and np.all(corners[:, 0] == corners[:, 2])
    assert sorted(set(patch.astype(int))) == list(range(patches))
    # TEXCOORD_0 is the packed patch map (inside the unit square), TEXCOORD_1 the parametrization.
    uv0, uv1 = attributes["TEXCOORD_0"], attributes["TEXCOORD_1"]
    assert uv0.min() >= -1e-6 and uv0.max() <= 1 + 1e-6
    assert np.ptp(uv1, axis=0).max() > 1.5
    # Per patch, TEXCOORD_0 is one island: the corners of different patches do not overlap in their boxes' interiors.
    boxes = [(uv0[patch == p].min(axis=0), uv0[patch == p].max(axis=0)) for p in range(patches)]
    for i in range(patches):
        for j in range(i + 1, patches):
            overlap = np.minimum(boxes[i][1], boxes[j][1]) - np.maximum(boxes[i][0], boxes[j][0])
            assert not np.all(overlap > 1e-6), (i, j)


def test_fbx_keeps_the_patch_colours(scene, tmp_path):
    result, patches = _lay_out(patch_colors=True)
    path = str(tmp_path / "result.fbx")
    bpy.ops.export_scene.fbx(filepath=path, use_selection=True)
    before = set(bpy.data.objects)
    bpy.ops.import_scene.fbx(filepath=path)
    (imported,) = [o for o in bpy.data.objects if o not in before and o.type == "MESH"]
    colors = imported.data.color_attributes
    assert len(colors) == 1
    data = np.empty(len(colors[0].data) * 4, dtype=np.float32)
    colors[0].data.foreach_get("color", data)
    distinct = {tuple(c) for c in np.round(data.reshape(-1, 4)[:, :3], 3)}
    assert len(distinct) == patches
    assert [uv.name for uv in imported.data.uv_layers][0] == "TMesh Patches"
