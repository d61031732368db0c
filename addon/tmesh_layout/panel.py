"""View3D sidebar tab "TMesh": options, the run button and the statistics of the last run per object."""

import bpy

from . import job as job_mod
from . import options_map


class VIEW3D_PT_tmesh_layout(bpy.types.Panel):
    bl_label = "T-Mesh Layout"
    bl_idname = "VIEW3D_PT_tmesh_layout"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "TMesh"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.tmesh_layout
        layout.use_property_split = True
        layout.use_property_decorate = False

        col = layout.column()
        col.prop(settings, "until")
        col.prop(settings, "repair")
        col.prop(settings, "feature_curves")
        row = col.row()
        row.enabled = settings.feature_curves
        row.prop(settings, "sharp_angle_degrees")
        row = col.row()
        row.enabled = settings.feature_curves
        row.prop(settings, "sharp_contrast")
        col.prop(settings, "ridge_threshold")
        col.prop(settings, "salient_weight")
        col.prop(settings, "param_unit")
        col.prop(settings, "min_triangles")
        col.prop(settings, "remesh")
        col.prop(settings, "max_stiffening")
        col.prop(settings, "align_singularities")
        row = col.row()
        row.enabled = settings.align_singularities
        row.prop(settings, "align_aspect")
        col.prop(settings, "max_aspect")
        col.prop(settings, "max_error")
        col.prop(settings, "fit_level")

        box = layout.box()
        box.label(text="Marked Edges as Features")
        box.prop(settings, "use_marked_sharp")
        box.prop(settings, "use_marked_seams")
        box.prop(settings, "use_marked_creases")
        row = box.row()
        row.enabled = settings.use_marked_creases
        row.prop(settings, "crease_threshold")

        box = layout.box()
        box.label(text="Write to Result")
        box.prop(settings, "result_topology")
        box.prop(settings, "write_features")
        box.prop(settings, "write_singularities")
        box.prop(settings, "write_uvs")
        box.prop(settings, "write_fit")
        box.prop(settings, "write_patches")
        box.prop(settings, "write_quads")

        layout.operator("object.tmesh_layout", icon="MOD_REMESH")
        _draw_stats(layout, context.active_object)


def _draw_stats(layout, obj):
    box = layout.box()
    stats = job_mod.result_stats(obj)
    if stats is None:
        box.label(text="No layout computed for this object")
        return
    source = obj.get(job_mod.PROP_SOURCE, obj.name)
    box.label(text="Last run: %s" % source, icon="INFO")
    col = box.column(align=True)
    for line in options_map.format_stats(stats):
        col.label(text=line)


classes = (VIEW3D_PT_tmesh_layout,)
