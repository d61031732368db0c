"""Feature-aligned T-mesh patch layouts (Myles, Pietroni, Kovacs, Zorin, SIGGRAPH 2010) for Blender.

The computation is done by the compiled module ``_native`` next to this file (built by CMake); see
docs/addon.md for installation, the operator, the panel and what is written to the result object.
"""

bl_info = {
    "name": "T-Mesh Layout",
    "author": "tmesh_layout authors",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > TMesh; Object > T-Mesh Layout",
    "description": "Feature-aligned T-mesh patch layout of a mesh (cross field, parametrization, patches)",
    "doc_url": "guide/docs/addon.html",
    "category": "Mesh",
}
# doc_url: the user guide that ships inside the add-on (scripts/package_addon.sh renders it into guide/). There is no
# web address: the literal above, relative to this folder, is what Preferences shows of an add-on not enabled yet
# (Blender reads that by parsing the literal); importing the add-on turns it into a file:// URI (_resolve_doc_url).

if "bpy" in locals():  # script reload (F8 / importlib.reload of the package)
    import importlib

    for _name in ("options_map", "packing", "uv_pack", "mesh_io", "job", "properties", "panel", "operators"):
        if _name in locals():
            importlib.reload(locals()[_name])

import os

import bpy

from . import job, mesh_io, operators, options_map, packing, panel, properties, uv_pack  # noqa: F401 (reload, API)

classes = properties.classes + operators.classes + panel.classes

# The guide: bundled in guide/ by the zip; in a checkout of the repository (addon/ on the script path) its Markdown.
_GUIDE_CANDIDATES = ("guide/docs/addon.html", "../../docs/addon.md")


def _resolve_doc_url():
    """bl_info["doc_url"] as a file:// URI of the first guide page found next to this file (the literal if none), also
    in the bl_info Preferences > Add-ons draws: addon_utils keeps a module of its own per installed add-on, parsed
    from the literal, and draws that one even when the add-on is enabled."""
    import pathlib

    here = os.path.dirname(os.path.realpath(__file__))  # a symlinked checkout (scripts/install_addon.sh) too
    for rel in _GUIDE_CANDIDATES:
        path = os.path.normpath(os.path.join(here, rel))
        if os.path.isfile(path):
            bl_info["doc_url"] = pathlib.Path(path).as_uri()
            break
    try:
        import addon_utils

        listed = addon_utils.addons_fake_modules.get(__name__)
    except (ImportError, AttributeError):
        return
    if listed is not None and os.path.realpath(getattr(listed, "__file__", "")) == os.path.realpath(__file__):
        listed.bl_info["doc_url"] = bl_info["doc_url"]


_resolve_doc_url()


def _menu_entry(self, context):
    self.layout.operator(operators.OBJECT_OT_tmesh_layout.bl_idname)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    properties.register_props()
    bpy.types.VIEW3D_MT_object.append(_menu_entry)


def unregister():
    bpy.types.VIEW3D_MT_object.remove(_menu_entry)
    properties.unregister_props()
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
