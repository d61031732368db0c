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


def _checker_material(scale):
    """An emission shader of mod(floor(x s) + floor(y s) + floor(z s), 2) over object coordinates, with an image
    node (the active one) for the bake to write into."""
    mat = bpy.data.materials.new("checker")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    xyz = nodes.new("ShaderNodeSeparateXYZ")
    links.new(nodes.new("ShaderNodeTexCoord").outputs["Object"], xyz.inputs[0])
    total = None
    for axis in range(3):
        scaled = nodes.new("ShaderNodeMath")
        scaled.operation = "MULTIPLY"
        scaled.inputs[1].default_value = scale
        links.new(xyz.outputs[axis], scaled.inputs[0])
        floor = nodes.new("ShaderNodeMath")
        floor.operation = "FLOOR"
        links.new(scaled.outputs[0], floor.inputs[0])
        if total is not None:
            add = nodes.new("ShaderNodeMath")
            add.operation = "ADD"
            links.new(total.outputs[0], add.inputs[0])
            links.new(floor.outputs[0], add.inputs[1])
            floor = add
        total = floor
    parity = nodes.new("ShaderNodeMath")
    parity.operation = "WRAP"  # into [0, 2): a floored modulo (MODULO truncates)
    parity.inputs[1].default_value = 2.0
    parity.inputs[2].default_value = 0.0
    links.new(total.outputs[0], parity.inputs[0])
    emission = nodes.new("ShaderNodeEmission")
    links.new(parity.outputs[0], emission.inputs["Color"])
    links.new(emission.outputs[0], nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
    image_node = nodes.new("ShaderNodeTexImage")
    nodes.active = image_node
    return mat, image_node


def test_a_bake_through_the_active_uv_map_reproduces_an_object_space_checker(scene):
    """Cycles bakes an object-space checker through the result's active UV map (TMesh Patches) into an image; read
    back at each triangle's UV centroid, the image has the checker's value at the triangle's 3D centroid on >= 95%
    of the triangles (the others straddle a checker edge). Through the unpacked TMesh Param map, which overlaps
    itself, it does not."""
    from tmesh_layout import mesh_io

    result, _ = _lay_out(patch_colors=False)
    me = result.data
    assert me.uv_layers.active.name == mesh_io.UV_PATCHES
    scale = 2.0
    mat, image_node = _checker_material(scale)
    me.materials.clear()
    me.materials.append(mat)
    size = 512
    image_node.image = bpy.data.images.new("bake", size, size, float_buffer=True)
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.cycles.use_denoising = False  # Debian's Blender has no OpenImageDenoise: a bake with it writes nothing
    xyz = mesh_io.vertex_positions(me)[mesh_io.loop_vertices(me)].reshape(-1, 3, 3).mean(axis=1)
    expected = np.mod(np.floor(xyz * scale).sum(axis=1), 2.0)

    def share_right(uv_map):
        me.uv_layers.active = me.uv_layers[uv_map]
        assert bpy.ops.object.bake(type="EMIT", margin=2, use_clear=True) == {"FINISHED"}
        pixels = np.empty(size * size * 4, dtype=np.float32)
        image_node.image.pixels.foreach_get(pixels)
        red = pixels.reshape(size, size, 4)[:, :, 0]
        uv = np.empty(2 * len(me.loops), dtype=np.float32)
        me.uv_layers[uv_map].data.foreach_get("uv", uv)
        ij = np.clip((uv.reshape(-1, 3, 2).mean(axis=1) * size).astype(int), 0, size - 1)
        return float(np.mean(np.round(red[ij[:, 1], ij[:, 0]]) == expected))

    patches, param = share_right(mesh_io.UV_PATCHES), share_right(mesh_io.UV_PARAM)
    print("bake shares: TMesh Patches %.4f, TMesh Param %.4f" % (patches, param))
    assert patches >= 0.95 and param < 0.8, (patches, param)
