"""Registration of the add-on and the operator's poll."""

import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

import helpers  # noqa: E402


def test_register_unregister_roundtrip(addon):
    assert hasattr(bpy.types.Scene, "tmesh_layout")
    assert hasattr(bpy.types, "OBJECT_OT_tmesh_layout")
    assert hasattr(bpy.types, "VIEW3D_PT_tmesh_layout")
    addon.unregister()
    try:
        assert not hasattr(bpy.types.Scene, "tmesh_layout")
        assert not hasattr(bpy.types, "OBJECT_OT_tmesh_layout")
        assert not hasattr(bpy.types, "VIEW3D_PT_tmesh_layout")
    finally:
        addon.register()
    assert hasattr(bpy.types, "OBJECT_OT_tmesh_layout")
    fresh = bpy.data.scenes.new("fresh")
    try:
        assert fresh.tmesh_layout.until == "ALL" and fresh.tmesh_layout.repair is True
    finally:
        bpy.data.scenes.remove(fresh)


def test_bl_info_targets_blender_34(addon):
    assert addon.bl_info["blender"] == (3, 4, 0)
    assert addon.classes[0].__name__ == "TMeshLayoutSettings"  # registered before the users of the pointer


def test_poll(scene):
    poll = bpy.ops.object.tmesh_layout.poll
    assert not poll(), "no active object"
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    helpers.make_active(cam)
    assert not poll(), "active object is not a mesh"
    bpy.ops.mesh.primitive_cube_add()
    assert poll(), "active mesh in object mode"
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        assert not poll(), "edit mode"
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    assert poll()


def test_panel_draws_with_and_without_stats(scene):
    """The panel's stats helper finds the last run from the source and from the result object."""
    from tmesh_layout import job

    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    src = bpy.context.active_object
    assert job.result_stats(src) is None
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    result = bpy.data.objects[src.name + "_tmesh"]
    for obj in (src, result):
        stats = job.result_stats(obj)
        assert stats["vertices"] == len(src.data.vertices)
    assert scene.tmesh_layout.last_object == src.name


class _LayoutStub:
    """Records what a panel draws; checks every prop() names a real property."""

    def __init__(self, log):
        self.log = log

    def __setattr__(self, name, value):
        object.__setattr__(self, name, value)

    def _child(self, *args, **kwargs):
        return _LayoutStub(self.log)

    column = row = box = _child

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, "panel draws unknown property %s" % name
        self.log.append(("prop", name))

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def operator(self, idname, **kwargs):
        self.log.append(("operator", idname))


def test_panel_draw_lists_settings_button_and_stats(scene):
    from types import SimpleNamespace

    from tmesh_layout import panel

    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    log = []
    fake = SimpleNamespace(layout=_LayoutStub(log))
    panel.VIEW3D_PT_tmesh_layout.draw(fake, bpy.context)
    assert ("operator", "object.tmesh_layout") in log
    assert ("label", "No layout computed for this object") in log
    drawn = {name for kind, name in log if kind == "prop"}
    assert {"until", "repair", "sharp_angle_degrees", "param_unit", "max_stiffening", "write_uvs"} <= drawn

    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    log.clear()
    panel.VIEW3D_PT_tmesh_layout.draw(fake, bpy.context)
    labels = [name for kind, name in log if kind == "label"]
    assert any(t.startswith("vertices: ") for t in labels) and any(t.startswith("genus: 0") for t in labels)
