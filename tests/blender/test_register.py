"""Registration of the add-on and the operator's poll."""

import json
from types import SimpleNamespace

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

    def separator(self, **kwargs):
        pass

    def operator(self, idname, text="", **kwargs):
        self.log.append(("operator", idname, text))
        return SimpleNamespace()


def test_panel_draw_lists_settings_button_and_stats(scene):
    from types import SimpleNamespace

    from tmesh_layout import panel

    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    log = []
    fake = SimpleNamespace(layout=_LayoutStub(log))
    panel.VIEW3D_PT_tmesh_layout.draw(fake, bpy.context)
    assert ("operator", "object.tmesh_layout", "") in log
    assert ("label", "No layout computed for this object") in log
    drawn = {name for kind, name, *_ in log if kind == "prop"}
    assert {"until", "repair", "sharp_angle_degrees", "param_unit", "max_stiffening", "write_uvs"} <= drawn

    scene.tmesh_layout.until = "ALL"
    assert bpy.ops.object.tmesh_layout() == {"FINISHED"}
    stats = json.loads(bpy.context.active_object["tmesh_stats"])
    log.clear()
    panel.VIEW3D_PT_tmesh_layout.draw(fake, bpy.context)
    labels = [name for kind, name, *_ in log if kind == "label"]
    # The short table: label, value pairs of the main statistics.
    assert labels[labels.index("Patches") + 1] == str(stats["patches"])
    assert labels[labels.index("T-Joints") + 1] == str(stats["t_joints"])
    assert labels[labels.index("Singularities") + 1] == str(stats["singularities"])
    assert "Fit Error" in labels and "Seconds" in labels
    assert not any(t.startswith("vertices: ") for t in labels), "every statistic is in the sub-panel only"

    # The sub-panel: every statistic, shown once a run exists.
    assert panel.VIEW3D_PT_tmesh_layout_stats.poll(bpy.context)
    log.clear()
    panel.VIEW3D_PT_tmesh_layout_stats.draw(fake, bpy.context)
    labels = [name for kind, name, *_ in log if kind == "label"]
    assert any(t.startswith("vertices: ") for t in labels) and any(t.startswith("genus: 0") for t in labels)
    bpy.ops.mesh.primitive_cube_add()
    assert not panel.VIEW3D_PT_tmesh_layout_stats.poll(bpy.context)


def test_operator_redo_panel_draws_the_same_settings(scene):
    """The redo panel (the operator's draw) shows the same settings as the sidebar panel."""
    from types import SimpleNamespace

    from tmesh_layout import operators, panel

    log, op_log = [], []
    panel.VIEW3D_PT_tmesh_layout.draw(SimpleNamespace(layout=_LayoutStub(log)), bpy.context)
    settings = scene.tmesh_layout
    fake_op = SimpleNamespace(
        layout=_LayoutStub(op_log),
        bl_rna=bpy.ops.object.tmesh_layout.get_rna_type(),  # prop() checks every name against the operator's properties
        **{key: getattr(settings, key) for key in ("feature_curves", "align_singularities", "use_marked_creases",
                                                   "write_patches", "write_uvs")},
    )
    operators.OBJECT_OT_tmesh_layout.draw(fake_op, bpy.context)
    settings_drawn = [e for e in log if e[0] == "prop"]
    assert settings_drawn and settings_drawn == [e for e in op_log if e[0] == "prop"]


def test_presets_set_every_setting_and_user_presets_save_them(scene, tmp_path, monkeypatch):
    """A built-in preset sets every setting of the Scene (also those an earlier preset changed); a user preset
    saved through Blender's preset operator restores the settings it was saved from."""
    from tmesh_layout import options_map, panel

    settings = scene.tmesh_layout
    assert bpy.ops.tmesh_layout.apply_preset(name="Organic or Scan") == {"FINISHED"}
    assert settings.feature_curves is False
    assert bpy.ops.tmesh_layout.apply_preset(name="Surface Fit") == {"FINISHED"}
    expected = options_map.preset_values("Surface Fit")
    for key, value in expected.items():
        got = getattr(settings, key)
        assert got == pytest.approx(value) if isinstance(value, float) else got == value, key
    assert settings.feature_curves is True, "the earlier preset's change stays"

    # A user preset: saved into Blender's user preset folder (here a temporary one), applied back.
    monkeypatch.setattr(bpy.utils, "user_resource", lambda kind, path="", create=False: _user_dir(tmp_path, path))
    settings.max_aspect = 3.25
    settings.remesh = "always"
    assert bpy.ops.tmesh_layout.preset_add(name="My Part") == {"FINISHED"}
    path = tmp_path / "presets" / panel.PRESET_SUBDIR / "My_Part.py"
    assert path.is_file(), list(tmp_path.rglob("*"))
    bpy.ops.tmesh_layout.apply_preset(name="Default")
    assert settings.max_aspect == 4.0 and settings.remesh == "auto"
    assert bpy.ops.script.execute_preset(filepath=str(path), menu_idname="TMESH_PT_presets") == {"FINISHED"}
    assert settings.max_aspect == 3.25 and settings.remesh == "always"


def _user_dir(root, path):
    out = root / path
    out.mkdir(parents=True, exist_ok=True)
    return str(out)


def test_preset_popover_lists_built_in_and_saved_presets(scene, tmp_path, monkeypatch):
    from tmesh_layout import options_map, panel

    def draw(paths):
        monkeypatch.setattr(bpy.utils, "preset_paths", lambda subdir: paths)
        log = []
        fake = SimpleNamespace(layout=_LayoutStub(log), **{k: getattr(panel.TMESH_PT_presets, k) for k in (
            "preset_subdir", "preset_operator", "preset_add_operator")}, bl_idname="TMESH_PT_presets")
        fake.path_menu = lambda *args, **kwargs: bpy.types.Menu.path_menu(fake, *args, **kwargs)
        panel.TMESH_PT_presets.draw(fake, bpy.context)
        return [e for e in log if e[0] == "operator"]

    built_in = [("operator", "tmesh_layout.apply_preset", name) for name in options_map.PRESETS]
    assert draw([]) == built_in + [("operator", "tmesh_layout.preset_add", "")]
    (tmp_path / "My_Part.py").write_text("import bpy\n")
    entries = draw([str(tmp_path)])
    assert entries[: len(built_in)] == built_in
    assert ("operator", "script.execute_preset", "My Part") in entries


def test_doc_url_in_the_checkout_is_the_repository_guide(addon):
    """Run from the repository (addon/ on the script path), the Documentation URL is the checkout's docs/addon.md; the
    literal in the source (what Blender parses of a disabled add-on) is the bundled guide's path."""
    import ast
    import os
    import urllib.parse
    import urllib.request

    from conftest import ADDON_DIR, REPO

    url = addon.bl_info["doc_url"]
    assert url.startswith("file://"), url
    path = urllib.request.url2pathname(urllib.parse.urlparse(url).path)
    assert os.path.samefile(path, os.path.join(REPO, "docs", "addon.md"))
    with open(os.path.join(ADDON_DIR, "__init__.py")) as f:
        tree = ast.parse(f.read())
    (literal,) = [ast.literal_eval(n.value) for n in tree.body
                  if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "bl_info"]
    assert literal["doc_url"] == "guide/docs/addon.html"


def test_packaged_zip_installs_and_runs_in_a_fresh_blender(tmp_path):
    """scripts/package_addon.sh --no-build: the zip installs through Blender's own add-on installer into an empty
    user folder, enables, and lays out a cube there. Its user guide ships in it: before enabling, the bl_info Blender
    parses of the disabled add-on has a doc_url; after enabling, the doc_url of the module and of what Preferences >
    Add-ons draws (addon_utils' own parsed module) is a file URL of the guide's page inside the installed folder, and
    every local link of the guide's pages leads to a file of the guide."""
    import os
    import re
    import subprocess
    import urllib.parse
    import urllib.request
    import zipfile

    from conftest import REPO

    out = tmp_path / "dist"
    subprocess.run(["bash", os.path.join(REPO, "scripts", "package_addon.sh"), "--no-build", "--out", str(out)],
                   check=True, capture_output=True, text=True, timeout=120)
    (zip_path,) = out.glob("tmesh_layout-*.zip")
    names = set(zipfile.ZipFile(zip_path).namelist())
    assert {"tmesh_layout/__init__.py", "tmesh_layout/guide/docs/addon.html", "tmesh_layout/guide/README.html",
            "tmesh_layout/guide/docs/images/fandisk-layout.png"} <= names
    script = (
        "import bpy, sys, addon_utils\n"
        "bpy.ops.preferences.addon_install(filepath=%r)\n"
        "listed = addon_utils.addons_fake_modules['tmesh_layout']\n"
        "print('DISABLED_DOC_URL', addon_utils.module_bl_info(listed)['doc_url'])\n"
        "bpy.ops.preferences.addon_enable(module='tmesh_layout')\n"
        "import tmesh_layout\n"
        "assert tmesh_layout.__file__.startswith(%r), tmesh_layout.__file__\n"
        "print('DOC_URL', tmesh_layout.bl_info['doc_url'])\n"
        "listed = {m.__name__: m for m in addon_utils.modules(refresh=False)}['tmesh_layout']\n"
        "print('LISTED_DOC_URL', addon_utils.module_bl_info(listed)['doc_url'])\n"
        "bpy.ops.object.select_all(action='DESELECT')\n"
        "bpy.context.view_layer.objects.active = bpy.data.objects['Cube']\n"
        "assert bpy.ops.object.tmesh_layout(until='optimize') == {'FINISHED'}\n"
        "import json\n"
        "print('PATCHES', json.loads(bpy.data.objects['Cube_tmesh']['tmesh_stats'])['patches'])\n"
    ) % (str(zip_path), str(tmp_path / "scripts"))
    env = dict(os.environ, BLENDER_USER_SCRIPTS=str(tmp_path / "scripts"), BLENDER_USER_CONFIG=str(tmp_path / "config"))
    proc = subprocess.run([bpy.app.binary_path, "--background", "--factory-startup", "--python-exit-code", "1",
                           "--python-expr", script], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "PATCHES 6\n" in proc.stdout, proc.stdout[-2000:]
    printed = dict(re.findall(r"^(DISABLED_DOC_URL|DOC_URL|LISTED_DOC_URL) (.*)$", proc.stdout, re.M))
    assert printed["DISABLED_DOC_URL"] == "guide/docs/addon.html", printed
    url = printed["DOC_URL"]
    assert printed["LISTED_DOC_URL"] == url, printed
    assert url.startswith("file://"), url
    installed = tmp_path / "scripts" / "addons" / "tmesh_layout"
    page = urllib.request.url2pathname(urllib.parse.urlparse(url).path)
    assert os.path.isfile(page) and os.path.samefile(page, installed / "guide" / "docs" / "addon.html"), page
    guide = installed / "guide"
    pages = sorted(guide.rglob("*.html"))
    assert len(pages) >= 3
    for html_page in pages:
        text = html_page.read_text(encoding="utf-8")
        assert "<table" in text or html_page.name != "addon.html"  # Markdown rendered (python3-markdown)
        for target in re.findall(r'(?:href|src)="([^"]+)"', text):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            linked = (html_page.parent / target.split("#")[0]).resolve()
            assert linked.is_file() and guide.resolve() in linked.parents, "%s links to %s" % (html_page, target)
