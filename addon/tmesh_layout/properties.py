"""The add-on's settings: one PropertyGroup on the Scene (``scene.tmesh_layout``)."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from . import options_map

# Defaults and hard bounds from options_map (for the native settings: from the native module's range tables);
# soft_min / soft_max are slider ranges only.
_D = options_map.DEFAULTS
_B = options_map.property_bounds

UNTIL_ITEMS = (
    ("ALL", "All Stages", "Run every stage the native module provides"),
    ("info", "Mesh Info", "Validate the mesh and compute its statistics only"),
    ("field", "Cross Field", "Features and the feature-aligned cross field (singularities)"),
    ("param", "Parametrization", "Global seamless parametrization (UV layer TMesh Param)"),
    ("align", "Alignment", "Parametrization solved again with nearby singularity pairs aligned (Section 6)"),
    ("tmesh", "T-Mesh", "Extract the T-mesh patch layout (patches, seams, TMesh Patches UVs)"),
    ("optimize", "Optimize", "Optimized T-mesh: larger, well-shaped patches (Section 5.3 of the paper)"),
    ("fit", "Surface Fit", "Smooth subdivision surface fitted over the patches (object <name>_tmesh_fit)"),
)


class TMeshLayoutSettings(bpy.types.PropertyGroup):
    """Options of the T-mesh layout job; mapped to the native options by options_map.to_options only."""

    until: EnumProperty(name="Until", description="Last pipeline stage to run", items=UNTIL_ITEMS, default="ALL")
    repair: BoolProperty(
        name="Repair Mesh",
        description="Repair a copy: merge duplicate vertices, drop degenerate and duplicate triangles, split "
        "non-manifold edges and vertices, make the normals consistent (off: reject such meshes)",
        default=_D["repair"],
    )
    sharp_angle_degrees: FloatProperty(
        name="Sharp Angle",
        description="Dihedral angle (degrees) above which an edge is a sharp feature",
        default=_D["sharp_angle_degrees"],
        **_B("sharp_angle_degrees"),
    )
    feature_curves: BoolProperty(
        name="Feature Curves",
        description="Sharp and marked edges are curves the patches follow (off: only the boundaries, the curvature "
        "and its ridges; with Ridge Threshold 0 too, the quickest layout of a coarse subdivided model; the layout "
        "turns both off by itself when no fold-free map follows them)",
        default=_D["feature_curves"],
    )
    sharp_contrast: FloatProperty(
        name="Sharp Contrast",
        description="A connected set of sharp edges is a feature curve only where it bends this many times more "
        "than the surface around it; the creases of organic models and scans (35-60 degrees in a surface bending "
        "10-15 degrees per edge) are curvature instead (0: every sharp edge is a feature curve)",
        default=_D["sharp_contrast"],
        **_B("sharp_contrast"),
    )
    ridge_threshold: FloatProperty(
        name="Ridge Threshold",
        description="Threshold of the ridge/valley feature detection (0 disables curvature features)",
        default=_D["ridge_threshold"],
        **_B("ridge_threshold"),
        soft_max=10.0,
    )
    salient_weight: FloatProperty(
        name="Salient Weight",
        description="Weight of salient directions in the cross-field energy",
        default=_D["salient_weight"],
        **_B("salient_weight"),
        soft_max=10.0,
    )
    param_unit: FloatProperty(
        name="Param Unit",
        description="Parametric unit length in mean edge lengths (larger = coarser layout)",
        default=_D["param_unit"],
        **_B("param_unit"),
        soft_max=20.0,
    )
    min_triangles: IntProperty(
        name="Min Triangles",
        description="A mesh (or loose part) with fewer triangles is too coarse for the layout: a copy is refined by "
        "midpoint subdivision, which keeps its shape, until it has this many; the result is the refined mesh "
        "(0: never refine)",
        default=_D["min_triangles"],
        **_B("min_triangles"),
        soft_max=100000,
    )
    remesh: EnumProperty(
        name="Remesh",
        description="Remesh a copy into even triangles before the layout, sharp edges, boundaries and marked edges "
        "kept on their curves; the result is the remeshed mesh",
        items=(
            ("auto", "Auto", "Remesh a mesh of long thin triangles (a CAD tessellation: more than %g%% of the "
             "triangles with an angle under %g degrees), or any mesh whose layout fails or leaves holes on its own "
             "triangles"
             % (100 * options_map.SLIVER_SHARE, options_map.SLIVER_ANGLE_DEGREES)),
            ("always", "Always", "Remesh every mesh"),
            ("never", "Never", "Lay out the mesh's own triangles"),
        ),
        default=_D["remesh"],
    )
    max_stiffening: IntProperty(
        name="Max Stiffening",
        description="Maximum stiffening iterations of the parametrization",
        default=_D["max_stiffening"],
        **_B("max_stiffening"),
        soft_max=100,
    )
    align_singularities: BoolProperty(
        name="Align Singularities",
        description="Solve the parametrization again with nearby singularity pairs on common parametric lines "
        "(fewer T-joints and patches; the paper's Section 6)",
        default=_D["align_singularities"],
    )
    align_aspect: FloatProperty(
        name="Align Aspect",
        description="Singularity alignment: smallest ratio distance / mismatch of a pair that is aligned (the larger, "
        "the less the field bends)",
        default=_D["align_aspect"],
        **_B("align_aspect"),
        soft_max=20.0,
    )
    max_aspect: FloatProperty(
        name="Max Aspect",
        description="Optimization: bound on the patch aspect ratio (0: no bound)",
        default=_D["max_aspect"],
        **_B("max_aspect"),
        soft_max=20.0,
    )
    max_error: FloatProperty(
        name="Max Error",
        description="Optimization: bound on the patch approximation error as a fraction of the bounding diagonal "
        "(0: no bound; 0.002 gives patches fit for a smooth surface fit)",
        default=_D["max_error"],
        **_B("max_error"),
        soft_max=0.05,
        precision=4,
    )
    target_patches: IntProperty(
        name="Target Patches",
        description="At most this many patches, and close to it (more only where the singularities and sharp "
        "edges need them): the optimization bounds the patch area by the surface area over this count and "
        "adjusts the bound to come close to it from below (0: as few, large patches as the other bounds allow)",
        default=_D["target_patches"],
        **_B("target_patches"),
        soft_max=2000,
    )
    max_patch_area: FloatProperty(
        name="Max Patch Area",
        description="Bound on the area of a patch, in object units squared, e.g. for an even texel density "
        "(0: no bound)",
        default=_D["max_patch_area"],
        **_B("max_patch_area"),
        unit="AREA",
    )
    fit_level: IntProperty(
        name="Fit Control Level",
        description="Surface fit: 0 = the T-mesh is the control mesh (one polygon per patch), 1 = its first "
        "Catmull-Clark refinement (all quads, a closer fit)",
        default=_D["fit_level"],
        **_B("fit_level"),
    )
    use_marked_sharp: BoolProperty(
        name="Marked Sharp", description="Use edges marked sharp as features", default=_D["use_marked_sharp"]
    )
    use_marked_seams: BoolProperty(
        name="Marked Seams", description="Use UV seams as features", default=_D["use_marked_seams"]
    )
    use_marked_creases: BoolProperty(
        name="Marked Creases", description="Use creased edges as features", default=_D["use_marked_creases"]
    )
    crease_threshold: FloatProperty(
        name="Crease Threshold",
        description="Edge crease from which an edge counts as a feature",
        default=_D["crease_threshold"],
        **_B("crease_threshold"),
    )
    write_features: BoolProperty(
        name="Mark Features Sharp", description="Mark the feature edges sharp on the result", default=_D["write_features"]
    )
    write_singularities: BoolProperty(
        name="Write Singularities",
        description="Write singular vertices (attribute tmesh_singularity, vertex group tmesh_singularities)",
        default=_D["write_singularities"],
    )
    write_uvs: BoolProperty(
        name="Write UVs", description="Write the UV layers TMesh Param and TMesh Patches", default=_D["write_uvs"]
    )
    texture_size: IntProperty(
        name="Texture Size",
        description="Pixels of the square texture the patch UVs (TMesh Patches) are packed for: the margin is in "
        "its pixels and the texel density is reported for it",
        default=_D["texture_size"],
        **_B("texture_size"),
        subtype="PIXEL",
    )
    uv_margin: FloatProperty(
        name="UV Margin",
        description="Pixels of that texture between the patch islands and from the border (a bake's margin "
        "grows each island by half of it without bleeding into the next)",
        default=_D["uv_margin"],
        **_B("uv_margin"),
        subtype="PIXEL",
    )
    uv_packer: EnumProperty(
        name="UV Packer",
        description="How the patch islands' rectangles are packed into TMesh Patches (each patch stays one "
        "axis-aligned island at one common scale, UV Margin apart, either way)",
        items=(
            ("SHELF", "Shelf", "The add-on's shelf packer: rows of islands by decreasing height"),
            ("BLENDER", "Blender", "Blender's Pack Islands (no rotation) on one rectangle per island: tighter with "
             "many islands of mixed sizes"),
        ),
        default=_D["uv_packer"],
    )
    write_patches: BoolProperty(
        name="Write Patches",
        description="Write patch ids (attribute tmesh_patch, face maps) and seams between patches",
        default=_D["write_patches"],
    )
    write_patch_colors: BoolProperty(
        name="Patch Colors",
        description="Write a colour per patch (colour attribute tmesh_patch_color, the active one): FBX export keeps "
        "it; for glTF export, turn Colors off and Attributes on (tmesh_patch is written as _TMESH_PATCH)",
        default=_D["write_patch_colors"],
    )
    write_quads: BoolProperty(
        name="Write Quad Mesh",
        description="Also create <name>_tmesh_quads: the fine quad mesh of the parametrization, patch per quad",
        default=_D["write_quads"],
    )
    write_fit: BoolProperty(
        name="Write Fitted Surface",
        description="Also create <name>_tmesh_fit: the fitted control mesh (one polygon per patch, feature edges "
        "creased) under a Subdivision Surface modifier showing the fitted smooth surface",
        default=_D["write_fit"],
    )
    result_topology: EnumProperty(
        name="Result Mesh",
        description="Mesh of the result object",
        items=(
            ("TRIANGLES", "Triangles", "Triangulated copy, one polygon per triangle: every result maps exactly"),
            (
                "POLYGONS",
                "Polygons",
                "Copy keeping the source polygons: patches by majority of a polygon's triangles, UVs per corner "
                "(approximate where a cut runs through a polygon), feature edges only where they are polygon edges",
            ),
        ),
        default=_D["result_topology"],
    )
    # Read-only storage of the last run (the panel shows it; the result object also keeps its own copy).
    last_stats: StringProperty(name="Last Statistics", description="JSON statistics of the last run", options={"HIDDEN"})
    last_object: StringProperty(name="Last Object", description="Source object of the last run", options={"HIDDEN"})


def settings_dict(settings):
    """The property group (or the operator) as a plain dict with the keys of options_map.DEFAULTS."""
    return {key: getattr(settings, key) for key in options_map.DEFAULTS}


def operator_annotations():
    """The settings as properties of the operator (the same names, defaults and ranges as the Scene's group, so that
    the redo panel and ``bpy.ops.object.tmesh_layout(max_aspect=2.5)`` work). SKIP_SAVE: an operator call starts
    from the Scene's values, not from the last call's, see operators.operator_values."""
    group = TMeshLayoutSettings.__annotations__
    return {
        key: group[key].function(**{**group[key].keywords, "options": {"SKIP_SAVE"}}) for key in options_map.DEFAULTS
    }


def apply_settings(settings, values):
    """Sets every key of ``values`` (a dict of options_map keys) on the property group or the operator."""
    for key, value in values.items():
        setattr(settings, key, value)


classes = (TMeshLayoutSettings,)


def register_props():
    bpy.types.Scene.tmesh_layout = bpy.props.PointerProperty(type=TMeshLayoutSettings)


def unregister_props():
    del bpy.types.Scene.tmesh_layout
