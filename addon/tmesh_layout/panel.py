"""View3D sidebar tab "TMesh": presets, options, the run button and the statistics of the last run per object (a short
table, the rest in a sub-panel). draw_settings also draws the operator's redo panel."""

import textwrap

import bpy
from bl_operators.presets import AddPresetBase
from bl_ui.utils import PresetPanel

from . import job as job_mod
from . import options_map, properties

PRESET_SUBDIR = "tmesh_layout"


def draw_settings(layout, settings):
    """The settings of the Scene's group or of the operator (the same property names), grouped as in the panel."""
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
    col.prop(settings, "target_patches")
    col.prop(settings, "max_patch_area")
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
    for key in ("texture_size", "uv_margin", "uv_packer"):
        row = box.row()
        row.enabled = settings.write_uvs
        row.prop(settings, key)
    box.prop(settings, "write_fit")
    box.prop(settings, "write_patches")
    row = box.row()
    row.enabled = settings.write_patches
    row.prop(settings, "write_patch_colors")
    box.prop(settings, "write_quads")


class TMESH_OT_apply_preset(bpy.types.Operator):
    """Set every T-mesh layout setting of the scene to a built-in preset"""

    bl_idname = "tmesh_layout.apply_preset"
    bl_label = "Apply T-Mesh Layout Preset"
    bl_options = {"REGISTER", "UNDO"}

    name: bpy.props.EnumProperty(
        name="Preset", items=[(name, name, "") for name in options_map.PRESETS], default="Default"
    )

    def execute(self, context):
        properties.apply_settings(context.scene.tmesh_layout, options_map.preset_values(self.name))
        return {"FINISHED"}


class TMESH_OT_preset_add(AddPresetBase, bpy.types.Operator):
    """Save the scene's T-mesh layout settings as a preset, or remove a saved one"""

    bl_idname = "tmesh_layout.preset_add"
    bl_label = "Add T-Mesh Layout Preset"
    preset_menu = "TMESH_PT_presets"
    preset_subdir = PRESET_SUBDIR
    preset_defines = ["settings = bpy.context.scene.tmesh_layout"]
    preset_values = ["settings.%s" % key for key in options_map.DEFAULTS]


class TMESH_PT_presets(PresetPanel, bpy.types.Panel):
    """The preset popover in the panel's header: the built-in presets, then the user's (Blender's preset folders,
    scripts/presets/tmesh_layout), with a field to save the current settings as one."""

    bl_label = "T-Mesh Layout Presets"
    preset_subdir = PRESET_SUBDIR
    preset_operator = "script.execute_preset"
    preset_add_operator = "tmesh_layout.preset_add"

    def draw(self, context):
        layout = self.layout
        layout.emboss = "PULLDOWN_MENU"
        layout.operator_context = "EXEC_DEFAULT"
        col = layout.column(align=True)
        for name in options_map.PRESETS:
            col.operator(TMESH_OT_apply_preset.bl_idname, text=name).name = name
        layout.separator()
        if bpy.utils.preset_paths(PRESET_SUBDIR):
            bpy.types.Menu.draw_preset(self, context)
        else:  # no saved preset yet (Menu.path_menu would say "Missing Paths"): only the field to save one
            row = layout.row()
            row.emboss = "NORMAL"
            row.prop(context.window_manager, "preset_name", text="")
            row.operator(self.preset_add_operator, text="", icon="ADD").name = context.window_manager.preset_name


class VIEW3D_PT_tmesh_layout(bpy.types.Panel):
    bl_label = "T-Mesh Layout"
    bl_idname = "VIEW3D_PT_tmesh_layout"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "TMesh"

    def draw_header_preset(self, _context):
        TMESH_PT_presets.draw_panel_header(self.layout)

    def draw(self, context):
        layout = self.layout
        draw_settings(layout, context.scene.tmesh_layout)
        layout.operator("object.tmesh_layout", icon="MOD_REMESH")
        _draw_problem(layout, context)
        _draw_summary(layout, context.active_object)


class VIEW3D_PT_tmesh_layout_stats(bpy.types.Panel):
    """Every statistic of the last run (the T-Mesh Layout panel shows the main ones)."""

    bl_label = "All Statistics"
    bl_idname = "VIEW3D_PT_tmesh_layout_stats"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "TMesh"
    bl_parent_id = VIEW3D_PT_tmesh_layout.bl_idname
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return job_mod.result_stats(context.active_object) is not None

    def draw(self, context):
        col = self.layout.column(align=True)
        for line in options_map.format_stats(job_mod.result_stats(context.active_object)):
            col.label(text=line)


def _draw_problem(layout, context):
    """The last failure's message when it named elements of the active object's mesh, with Select Problem."""
    problem = job_mod.problem_of(context)
    obj = context.active_object
    if problem is None or obj is None or problem["object"] not in (obj.name, obj.get(job_mod.PROP_SOURCE)):
        return
    box = layout.box()
    col = box.column(align=True)
    for i, line in enumerate(textwrap.wrap(problem["message"], 48)):  # labels do not wrap
        col.label(text=line, icon="ERROR" if i == 0 else "BLANK1")
    box.operator("object.tmesh_layout_select_problem", icon="RESTRICT_SELECT_OFF")


def _draw_summary(layout, obj):
    box = layout.box()
    stats = job_mod.result_stats(obj)
    if stats is None:
        box.label(text="No layout computed for this object")
        return
    source = obj.get(job_mod.PROP_SOURCE, obj.name)
    box.label(text="Last run: %s" % source, icon="INFO")
    col = box.column(align=True)
    col.use_property_split = False
    for label, value in options_map.summary_rows(stats):
        row = col.row()
        row.label(text=label)
        row.label(text=value)


classes = (TMESH_OT_apply_preset, TMESH_OT_preset_add, TMESH_PT_presets, VIEW3D_PT_tmesh_layout,
           VIEW3D_PT_tmesh_layout_stats)
