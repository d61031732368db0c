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
    "category": "Mesh",
}

if "bpy" in locals():  # script reload (F8 / importlib.reload of the package)
    import importlib

    for _name in ("options_map", "packing", "mesh_io", "job", "properties", "panel", "operators"):
        if _name in locals():
            importlib.reload(locals()[_name])

import bpy

from . import job, mesh_io, operators, options_map, packing, panel, properties  # noqa: F401 (reload list, API)

classes = properties.classes + operators.classes + panel.classes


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
