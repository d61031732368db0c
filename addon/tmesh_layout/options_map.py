"""Mapping from the add-on's settings to the native ``Options``: the only place the two meet.

This module imports no ``bpy`` so it can be tested with plain Python. The settings travel as a plain
``dict`` (``properties.settings_dict`` builds it from the Scene's property group; headless scripts build it
from their command line), which keeps the operator, the scripts and the tests on one code path.
"""

# Stage identifiers in pipeline order. "ALL" means "every stage the native module has" (until = "").
STAGES = ("info", "field", "param", "align", "tmesh", "optimize", "fit")
UNTIL_ALL = "ALL"

# Every setting with its default. Keys marked native map onto _native.Options in to_options(); the
# others steer what the add-on reads from and writes to Blender.
DEFAULTS = {
    # -- native options --
    "until": UNTIL_ALL,  # "ALL" or one of STAGES (last stage to run)
    "repair": True,  # repair degenerate/duplicate/unreferenced/non-manifold/flipped elements on a copy (False = reject)
    "min_triangles": 1000,  # a coarser mesh is refined (midpoint subdivision of a copy) to this many triangles (0 = never)
    "remesh": "auto",  # isotropic remeshing of a copy, feature curves kept: "auto" (a mesh of slivers), "always", "never"
    "sharp_angle_degrees": 35.0,  # dihedral angle above which an edge is a sharp feature, degrees in [0, 180]
    "ridge_threshold": 1.0,  # ridge/valley detection threshold (>= 0, 0 disables curvature features)
    "salient_weight": 1.0,  # weight of salient directions in the cross-field energy (>= 0)
    "param_unit": 1.0,  # parametric unit in mean edge lengths (> 0)
    "max_stiffening": 20,  # maximum stiffening iterations of the parametrization (>= 0)
    "align_singularities": True,  # singularity alignment (Section 6): near-miss cone pairs onto common lines
    "align_aspect": 6.0,  # alignment: smallest aspect ratio distance / mismatch of an aligned pair (>= 1)
    "max_aspect": 4.0,  # optimization: bound on the patch aspect ratio (0 = no bound, else >= 1)
    "max_error": 0.0,  # optimization: bound on the patch approximation error, fraction of the diagonal (0 = none)
    "fit_level": 1,  # surface fit control mesh: 0 = the T-mesh itself, 1 = its first Catmull-Clark refinement
    # -- add-on options (Blender side only) --
    "use_marked_sharp": True,  # pass edges marked sharp as user features
    "use_marked_seams": False,  # pass UV seams as user features
    "use_marked_creases": False,  # pass edges with crease >= crease_threshold as user features
    "crease_threshold": 0.5,  # crease weight in [0, 1] from which an edge counts as marked
    "write_features": True,  # mark feature edges sharp on the result
    "write_singularities": True,  # vertex attribute + vertex group of singular vertices
    "write_uvs": True,  # UV layers "TMesh Param" and "TMesh Patches"
    "write_patches": True,  # face attribute tmesh_patch, face maps, seams between patches
    "write_quads": True,  # second object "<name>_tmesh_quads": the fine quad mesh, patch per quad
    "write_fit": True,  # third object "<name>_tmesh_fit": fitted control mesh under a Subdivision Surface modifier
    "result_topology": "TRIANGLES",  # result mesh: "TRIANGLES" (exact, one polygon per triangle) or "POLYGONS"
}
RESULT_TOPOLOGIES = ("TRIANGLES", "POLYGONS")
REMESH_POLICIES = ("auto", "always", "never")

NATIVE_KEYS = (
    "until",
    "repair",
    "min_triangles",
    "remesh",
    "sharp_angle_degrees",
    "ridge_threshold",
    "salient_weight",
    "param_unit",
    "max_stiffening",
    "align_singularities",
    "align_aspect",
    "max_aspect",
    "max_error",
    "fit_level",
)
ADDON_KEYS = tuple(k for k in DEFAULTS if k not in NATIVE_KEYS)
# Settings the stages up to the first fine quad mesh depend on (the feature-marking ones change the feature edges
# passed in); the others (alignment, optimization, fit, what is written) can reuse an earlier parametrization.
EARLY_KEYS = ("repair", "min_triangles", "remesh", "sharp_angle_degrees", "ridge_threshold", "salient_weight", "param_unit", "max_stiffening",
              "use_marked_sharp", "use_marked_seams", "use_marked_creases", "crease_threshold")
# Settings of the align stage: when only these (and later ones) change, the first parametrization is reused.
ALIGN_KEYS = ("align_singularities", "align_aspect")


def normalized(values):
    """Returns a full, validated settings dict: defaults completed by ``values``.

    Raises KeyError for an unknown key and ValueError for a value outside its range, with a message that
    names the setting and the value received.
    """
    unknown = sorted(set(values) - set(DEFAULTS))
    if unknown:
        raise KeyError("unknown tmesh_layout setting(s): %s" % ", ".join(unknown))
    out = dict(DEFAULTS)
    out.update(values)

    until = str(out["until"])
    if until.lower() == "all" or until == "":
        until = UNTIL_ALL
    else:
        until = until.lower()
        if until not in STAGES:
            raise ValueError("until must be ALL or one of %s, got %r" % (", ".join(STAGES), out["until"]))
    out["until"] = until

    topology = str(out["result_topology"]).upper()
    if topology not in RESULT_TOPOLOGIES:
        raise ValueError("result_topology must be one of %s, got %r" % (", ".join(RESULT_TOPOLOGIES), out["result_topology"]))
    out["result_topology"] = topology
    remesh = str(out["remesh"]).lower()
    if remesh not in REMESH_POLICIES:
        raise ValueError("remesh must be one of %s, got %r" % (", ".join(REMESH_POLICIES), out["remesh"]))
    out["remesh"] = remesh
    for key in ("repair", "align_singularities") + ADDON_KEYS:
        if key in ("crease_threshold", "result_topology", "remesh"):
            continue
        out[key] = bool(out[key])
    for key in ("sharp_angle_degrees", "ridge_threshold", "salient_weight", "param_unit", "crease_threshold",
                "max_aspect", "max_error", "align_aspect"):
        try:
            out[key] = float(out[key])
        except (TypeError, ValueError):
            raise ValueError("%s must be a number, got %r" % (key, out[key])) from None
        if out[key] != out[key]:
            raise ValueError("%s must not be NaN" % key)
    for key in ("max_stiffening", "fit_level", "min_triangles"):
        try:
            out[key] = int(out[key])
        except (TypeError, ValueError):
            raise ValueError("%s must be an integer, got %r" % (key, out[key])) from None

    _check_range(out, "sharp_angle_degrees", 0.0, 180.0)
    _check_range(out, "ridge_threshold", 0.0, None)
    _check_range(out, "salient_weight", 0.0, None)
    _check_range(out, "crease_threshold", 0.0, 1.0)
    _check_range(out, "max_stiffening", 0, None)
    _check_range(out, "min_triangles", 0, 10000000)
    _check_range(out, "max_error", 0.0, None)
    _check_range(out, "fit_level", 0, 1)
    _check_range(out, "align_aspect", 1.0, None)
    if out["max_aspect"] != 0.0 and not out["max_aspect"] >= 1.0:
        raise ValueError("max_aspect must be 0 (no bound) or >= 1, got %r" % out["max_aspect"])
    if not out["param_unit"] > 0.0:
        raise ValueError("param_unit must be > 0, got %r" % out["param_unit"])
    return out


def _check_range(values, key, low, high):
    v = values[key]
    if v < low or (high is not None and v > high):
        bound = "[%s, %s]" % (low, high) if high is not None else ">= %s" % low
        raise ValueError("%s must be %s, got %r" % (key, bound, v))


# (setting, dotted attribute path on _native.Options)
_NATIVE_FIELDS = (
    ("repair", "mesh.repair"),
    ("min_triangles", "mesh.min_triangles"),
    ("remesh", "mesh.remesh"),
    ("sharp_angle_degrees", "mesh.sharp_angle_degrees"),
    ("sharp_angle_degrees", "features.sharp_angle_degrees"),
    ("ridge_threshold", "features.ridge_threshold"),
    ("salient_weight", "field.salient_weight"),
    ("param_unit", "param.unit_in_edge_lengths"),
    ("max_stiffening", "param.max_stiffening_iterations"),
    ("align_singularities", "align.enabled"),
    ("align_aspect", "align.min_aspect"),
    ("max_aspect", "optimize.max_aspect"),
    ("max_error", "optimize.max_error"),
    ("fit_level", "fit.control_level"),
)


def to_options(values, native):
    """Builds ``native.Options`` from a settings dict (missing keys take DEFAULTS).

    ``native`` is the compiled ``_native`` module (passed in so this module imports neither it nor bpy).
    Returns (options, settings, unsupported): settings is the normalized dict (add-on keys included);
    unsupported lists the option paths this build of the native module does not have (a stage that is not
    implemented yet); they are skipped, and the caller reports them when their value is not the default.
    """
    s = normalized(values)
    opts = native.Options()
    opts.until = "" if s["until"] == UNTIL_ALL else s["until"]
    unsupported = []
    for key, path in _NATIVE_FIELDS:
        group_name, field = path.split(".")
        group = getattr(opts, group_name, None)
        if group is None or not hasattr(group, field):
            if s[key] != DEFAULTS[key]:
                unsupported.append(path)
            continue
        setattr(group, field, s[key])
    return opts, s, unsupported


def options_summary(options):
    """A plain dict of the native options actually passed (the fields this build has), for reports."""
    out = {"until": options.until or UNTIL_ALL}
    for _, path in _NATIVE_FIELDS:
        group_name, field = path.split(".")
        group = getattr(options, group_name, None)
        if group is not None and hasattr(group, field):
            value = getattr(group, field)
            out[path] = value if isinstance(value, (bool, int, float, str)) else str(value)
    return out


def format_stats(stats):
    """Human-readable lines for the panel from the native ``res.stats`` dict (order fixed, unknown keys last)."""
    order = (
        "vertices",
        "triangles",
        "euler_characteristic",
        "boundary_loops",
        "components",
        "genus",
        "sharp_edges",
        "feature_edges",
        "singularities",
        "index_sum",
        "flipped_triangles",
        "stiffening_iterations",
        "fine_quads",
        "initial_patches",
        "initial_t_joints",
        "patches",
        "tmesh_vertices",
        "t_joints",
    )
    lines = []
    for key in order + tuple(sorted(k for k in stats if k not in order and k != "seconds")):
        if key in stats:
            v = stats[key]
            if isinstance(v, float) and not float(v).is_integer():
                v = "%.4g" % v
            lines.append("%s: %s" % (key.replace("_", " "), v))
    seconds = stats.get("seconds")
    if isinstance(seconds, dict) and seconds:
        parts = ["%s %.2fs" % (k, float(v)) for k, v in seconds.items() if k != "total"]
        if "total" in seconds:
            parts.append("total %.2fs" % float(seconds["total"]))
        lines.append("time: " + ", ".join(parts))
    return lines
