"""What a Blender user tries first: every primitive of Add > Mesh, with and without a Subdivision Surface modifier,
objects of several loose parts, a scaled and rotated object, and the same mesh in another face order. Each run goes
through the operator with the default settings and every stage; checked on what the user gets: the operator
finishes, every triangle of the result object is in a patch, and the source is unchanged."""

import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

import helpers  # noqa: E402

PRIMITIVES = {
    "cube": lambda: bpy.ops.mesh.primitive_cube_add(),
    "plane": lambda: bpy.ops.mesh.primitive_plane_add(),
    "grid": lambda: bpy.ops.mesh.primitive_grid_add(),
    "circle": lambda: bpy.ops.mesh.primitive_circle_add(fill_type="NGON"),
    "uv_sphere": lambda: bpy.ops.mesh.primitive_uv_sphere_add(),
    "ico_sphere": lambda: bpy.ops.mesh.primitive_ico_sphere_add(),
    "cylinder": lambda: bpy.ops.mesh.primitive_cylinder_add(),
    "cone": lambda: bpy.ops.mesh.primitive_cone_add(),
    "torus": lambda: bpy.ops.mesh.primitive_torus_add(),
    "suzanne": lambda: bpy.ops.mesh.primitive_monkey_add(),
}
# Not yet laid out in full (issue 24): none. (The subdivided cone is laid out without its features, the last resort;
# the grid cell around the fold in Suzanne's head is filled with quads since 8e498e6.) strict:
# the day a marked case passes, the mark must go.
KNOWN_FAILURES = {}
CASES = [
    pytest.param(name, level, marks=pytest.mark.xfail(reason=KNOWN_FAILURES[(name, level)], strict=True))
    if (name, level) in KNOWN_FAILURES
    else (name, level)
    for name in PRIMITIVES
    for level in (0, 2)
]


@pytest.fixture
def full(scene):
    scene.tmesh_layout.until = "ALL"
    return scene


def _add(name, level):
    PRIMITIVES[name]()
    obj = bpy.context.active_object
    if level:
        obj.modifiers.new("Subdivision", "SUBSURF").levels = level
    return obj


def _patches(result):
    patch = np.empty(len(result.data.polygons), dtype=np.int32)
    result.data.attributes["tmesh_patch"].data.foreach_get("value", patch)
    return patch


def _lay_out(obj):
    """Runs the operator on obj; checks the source is unchanged and every result triangle is in a patch."""
    before = helpers.vertex_array(obj.data).copy()
    polygons = len(obj.data.polygons)
    helpers.make_active(obj)
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    assert np.array_equal(helpers.vertex_array(obj.data), before) and len(obj.data.polygons) == polygons
    result = bpy.data.objects[obj.name + "_tmesh"]
    patch = _patches(result)
    assert (patch >= 0).all(), "%d of %d triangles in no patch" % ((patch < 0).sum(), len(patch))
    return result, json.loads(result["tmesh_stats"])


@pytest.mark.parametrize("name, level", CASES)
def test_primitive_gets_a_layout(full, name, level):
    result, stats = _lay_out(_add(name, level))
    assert stats["patches"] >= 1 and stats["flipped_triangles"] == 0
    # The patches are rectangles in their own UVs: the packed patch UV layer is on the result.
    assert "TMesh Patches" in result.data.uv_layers


def test_loose_parts_get_one_layout(full):
    """A cube and a sphere joined into one object (Ctrl+J): both parts are laid out, patch ids unique."""
    bpy.ops.mesh.primitive_cube_add(location=(-3, 0, 0))
    cube = bpy.context.active_object
    bpy.ops.mesh.primitive_uv_sphere_add(location=(3, 0, 0))
    sphere = bpy.context.active_object
    cube.select_set(True)
    sphere.select_set(True)
    bpy.context.view_layer.objects.active = cube
    bpy.ops.object.join()
    result, stats = _lay_out(cube)
    assert stats["components"] == 2 and len(stats["parts"]) == 2
    assert all(p["status"] == "laid out" for p in stats["parts"])
    assert stats["patches"] == sum(p["stats"]["patches"] for p in stats["parts"])
    # Each part's triangles in patches of their own: the cube (at x = 0 in the joined object) and the sphere (at
    # x = 6) share no patch id.
    centers = np.array([p.center[0] for p in result.data.polygons])
    patch = _patches(result)
    assert not set(patch[centers < 3]) & set(patch[centers > 3])


def test_scaled_and_rotated_object_gets_the_same_layout(full):
    """The layout is of the mesh in object space: the object's transform changes nothing."""
    _, plain = _lay_out(_add("torus", 0))
    obj = _add("torus", 0)
    obj.name = "turned"
    obj.rotation_euler = (0.3, 1.1, -0.4)
    obj.scale = (2.0, 2.0, 2.0)
    result, turned = _lay_out(obj)
    assert turned["patches"] == plain["patches"] and turned["t_joints"] == plain["t_joints"]
    assert np.allclose(np.array(result.matrix_world), np.array(obj.matrix_world), atol=1e-6)
    assert "scale" not in result["tmesh_warnings"]


def test_non_uniform_scale_is_reported(full):
    """A non-uniform object scale is laid out in object space as well, and the warning says so and how to apply it."""
    obj = _add("torus", 0)
    obj.name = "stretched"
    obj.scale = (1.0, 2.5, 1.0)
    result, _ = _lay_out(obj)
    warnings = result["tmesh_warnings"]
    assert "scale (1, 2.5, 1) is not uniform" in warnings and "Ctrl+A" in warnings, warnings


def test_face_order_does_not_change_the_layout(full):
    """The same ico sphere in four random face and vertex orders (Mesh > Sort Elements > Random): one layout."""
    counts = set()
    for seed in range(4):
        obj = _add("ico_sphere", 0)
        obj.name = "sorted_%d" % seed
        helpers.make_active(obj)
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.mesh.sort_elements(type="RANDOMIZE", elements={"VERT", "FACE"}, seed=seed)
        bpy.ops.object.mode_set(mode="OBJECT")
        _, stats = _lay_out(obj)
        counts.add((stats["patches"], stats["t_joints"], stats["fine_quads"]))
    assert len(counts) == 1, counts
