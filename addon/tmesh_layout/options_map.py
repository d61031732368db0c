"""Mapping from the add-on's settings to the native ``Options``: the only place the two meet.

This module imports no ``bpy`` so it can be tested with plain Python. The settings travel as a plain
``dict`` (``properties.settings_dict`` builds it from the Scene's property group; headless scripts build it
from their command line), which keeps the operator, the scripts and the tests on one code path.

The defaults and ranges of the native settings are not written here: they come from the compiled module
(``_native.Options()`` and ``_native.option_ranges()``, i.e. the member initialisers and the range tables
beside the options structs in native/include/tmesh/*.h). Only the add-on's own settings have theirs below.
"""

import glob
import importlib.util
import os
import sys

# Stage identifiers in pipeline order. "ALL" means "every stage the native module has" (until = "").
STAGES = ("info", "field", "param", "align", "tmesh", "optimize", "fit")
UNTIL_ALL = "ALL"
RESULT_TOPOLOGIES = ("TRIANGLES", "POLYGONS")
UV_PACKERS = ("SHELF", "BLENDER")  # packing.pack_rectangles, uv_pack.pack_rectangles_blender
REMESH_POLICIES = ("auto", "always", "never")

# (setting, dotted attribute path on _native.Options): every native setting but "until".
_NATIVE_FIELDS = (
    ("repair", "mesh.repair"),
    ("min_triangles", "mesh.min_triangles"),
    ("remesh", "mesh.remesh"),
    ("sharp_angle_degrees", "mesh.sharp_angle_degrees"),
    ("sharp_angle_degrees", "features.sharp_angle_degrees"),
    ("feature_curves", "features.feature_curves"),
    ("sharp_contrast", "features.min_sharp_contrast"),
    ("ridge_threshold", "features.ridge_threshold"),
    ("salient_weight", "field.salient_weight"),
    ("param_unit", "param.unit_in_edge_lengths"),
    ("max_stiffening", "param.max_stiffening_iterations"),
    ("align_singularities", "align.enabled"),
    ("align_aspect", "align.min_aspect"),
    ("max_aspect", "optimize.max_aspect"),
    ("max_error", "optimize.max_error"),
    ("target_patches", "optimize.target_patches"),
    ("max_patch_area", "optimize.max_patch_area"),
    ("fit_level", "fit.control_level"),
)
_NATIVE_MODULE = "tmesh_layout._native"


def _load_native():
    """The compiled module next to this file. In the package (Blender) a relative import; loaded on its own
    (plain-Python tests) it is loaded by its path under the package's name, once, so that a later import of the
    package finds the same module (a second load of a pybind11 module under another name fails)."""
    here = os.path.dirname(os.path.abspath(__file__))
    missing = ("tmesh_layout: the native module _native is not built (no _native.*.so in %s); it holds the "
               "settings' defaults and ranges; build it with 'cmake -S . -B build && cmake --build build --target "
               "_native'" % here)
    if __package__:
        try:
            from . import _native  # noqa: PLC0415
        except ImportError as exc:
            raise ImportError("%s (%s)" % (missing, exc)) from exc
        return _native
    if _NATIVE_MODULE in sys.modules:
        return sys.modules[_NATIVE_MODULE]
    paths = sorted(glob.glob(os.path.join(here, "_native.*.so")))
    if not paths:
        raise ImportError(missing)
    spec = importlib.util.spec_from_file_location(_NATIVE_MODULE, paths[0])
    module = importlib.util.module_from_spec(spec)
    sys.modules[_NATIVE_MODULE] = module
    spec.loader.exec_module(module)
    return module


def _native_defaults_and_ranges(native):
    """(defaults, ranges) of the native settings: values of a fresh native.Options() and, for the numeric ones,
    the entries of native.option_ranges() (the first path of a setting that has two)."""
    fresh = native.Options()
    table = native.option_ranges()
    defaults, ranges = {"until": UNTIL_ALL}, {}
    for key, path in _NATIVE_FIELDS:
        group, field = path.split(".")
        defaults.setdefault(key, getattr(getattr(fresh, group), field))
        if field in table[group]:
            ranges.setdefault(key, table[group][field])
    return defaults, ranges


_native = _load_native()
_NATIVE_DEFAULTS, NATIVE_RANGES = _native_defaults_and_ranges(_native)
# Share of slivers and their angle that make remesh "auto" remesh a copy (for descriptions).
SLIVER_SHARE = _native.MeshOptions.sliver_share
SLIVER_ANGLE_DEGREES = _native.MeshOptions.sliver_angle_degrees

# Every setting with its default. The native ones map onto _native.Options in to_options(); the others steer
# what the add-on reads from and writes to Blender.
DEFAULTS = {
    # -- native options (defaults from _native) --
    "until": _NATIVE_DEFAULTS["until"],  # "ALL" or one of STAGES (last stage to run)
    "repair": _NATIVE_DEFAULTS["repair"],  # repair degenerate/duplicate/.../flipped elements on a copy (False = reject)
    "min_triangles": _NATIVE_DEFAULTS["min_triangles"],  # a coarser mesh is refined (midpoint subdivision of a copy)
    "remesh": _NATIVE_DEFAULTS["remesh"],  # remesh a copy: "auto" (a mesh of slivers), "always", "never"
    "sharp_angle_degrees": _NATIVE_DEFAULTS["sharp_angle_degrees"],  # dihedral angle above which an edge is sharp
    "feature_curves": _NATIVE_DEFAULTS["feature_curves"],  # sharp and marked edges are curves the patches follow
    # a set of sharp edges bending less than this many times the surface around it is curvature, not a feature
    "sharp_contrast": _NATIVE_DEFAULTS["sharp_contrast"],
    "ridge_threshold": _NATIVE_DEFAULTS["ridge_threshold"],  # ridge/valley detection threshold (0 disables)
    "salient_weight": _NATIVE_DEFAULTS["salient_weight"],  # weight of salient directions in the cross-field energy
    "param_unit": _NATIVE_DEFAULTS["param_unit"],  # parametric unit in mean edge lengths
    "max_stiffening": _NATIVE_DEFAULTS["max_stiffening"],  # maximum stiffening iterations of the parametrization
    "align_singularities": _NATIVE_DEFAULTS["align_singularities"],  # singularity alignment (Section 6)
    "align_aspect": _NATIVE_DEFAULTS["align_aspect"],  # alignment: smallest distance / mismatch of an aligned pair
    "max_aspect": _NATIVE_DEFAULTS["max_aspect"],  # optimization: bound on the patch aspect ratio (0 = no bound)
    "max_error": _NATIVE_DEFAULTS["max_error"],  # optimization: bound on the patch error, fraction of the diagonal
    "target_patches": _NATIVE_DEFAULTS["target_patches"],  # optimization: at most this many patches (0 = off)
    "max_patch_area": _NATIVE_DEFAULTS["max_patch_area"],  # optimization: bound on the patch area, object units squared
    "fit_level": _NATIVE_DEFAULTS["fit_level"],  # surface fit control mesh: 0 = the T-mesh, 1 = its refinement
    # -- add-on options (Blender side only) --
    "use_marked_sharp": True,  # pass edges marked sharp as user features
    "use_marked_seams": False,  # pass UV seams as user features
    "use_marked_creases": False,  # pass edges with crease >= crease_threshold as user features
    "crease_threshold": 0.5,  # crease weight from which an edge counts as marked (ADDON_RANGES)
    "write_features": True,  # mark feature edges sharp on the result
    "write_singularities": True,  # vertex attribute + vertex group of singular vertices
    "write_uvs": True,  # UV layers "TMesh Param" and "TMesh Patches"
    "texture_size": 1024,  # pixels of the square texture the patch UVs are packed for (margin, texel density)
    "uv_margin": 4.0,  # pixels between the patch islands and from the border, on that texture
    # packer of the patch islands' rectangles: "SHELF" (packing.py) or "BLENDER" (Blender's pack_islands, uv_pack.py)
    "uv_packer": "SHELF",
    "write_patches": True,  # face attribute tmesh_patch, face maps, seams between patches
    "write_patch_colors": False,  # colour attribute tmesh_patch_color (a colour per patch; FBX keeps it)
    "write_quads": True,  # second object "<name>_tmesh_quads": the fine quad mesh, patch per quad
    "write_fit": True,  # third object "<name>_tmesh_fit": fitted control mesh under a Subdivision Surface modifier
    "result_topology": "TRIANGLES",  # result mesh: "TRIANGLES" (exact, one polygon per triangle) or "POLYGONS"
}
# Built-in presets (the panel's preset menu, the headless --preset): the defaults with these values changed. A preset
# sets every setting, so that the result does not depend on the preset applied before it.
PRESETS = {
    "Default": {},
    # The paper's aspect bound (Table 1): square patches along the part's sharp edges.
    "Mechanical Part": {"max_aspect": 2.5},
    # Creases of organic models and scans are curvature: the field follows it and its ridges, no feature curves.
    "Organic or Scan": {"feature_curves": False},
    # Patches near square (even texel density over a patch), packed UVs and the quad mesh; no surface fit.
    "Texturing": {"max_aspect": 2.0, "until": "optimize", "write_fit": False},
    # Patches small enough for the fitted surface to stay within 0.2% of the bounding diagonal.
    "Surface Fit": {"max_error": 0.002, "fit_level": 1, "write_fit": True},
}


# Command-line names of the presets ("mechanical-part" for "Mechanical Part").
PRESET_IDS = {name.lower().replace(" ", "-"): name for name in PRESETS}


def preset_values(name):
    """The full settings dict of a built-in preset, by name or command-line name (KeyError naming the presets for an
    unknown one)."""
    name = PRESET_IDS.get(name, name)
    if name not in PRESETS:
        raise KeyError("unknown preset %r (presets: %s)" % (name, ", ".join(PRESET_IDS)))
    return normalized(PRESETS[name])


# Ranges of the add-on's own numeric settings: (min, max), both included.
ADDON_RANGES = {"crease_threshold": (0.0, 1.0), "texture_size": (16, 65536), "uv_margin": (0.0, 64.0)}
ADDON_INTEGERS = ("texture_size",)

NATIVE_KEYS = ("until",) + tuple(dict.fromkeys(key for key, _ in _NATIVE_FIELDS))
ADDON_KEYS = tuple(k for k in DEFAULTS if k not in NATIVE_KEYS)
# Settings the stages up to the first fine quad mesh depend on (the feature-marking ones change the feature edges
# passed in); the others (alignment, optimization, fit, what is written) can reuse an earlier parametrization.
EARLY_KEYS = ("repair", "min_triangles", "remesh", "sharp_angle_degrees", "feature_curves", "sharp_contrast",
              "ridge_threshold", "salient_weight", "param_unit", "max_stiffening", "use_marked_sharp", "use_marked_seams",
              "use_marked_creases", "crease_threshold")
# Settings of the align stage: when only these (and later ones) change, the first parametrization is reused.
ALIGN_KEYS = ("align_singularities", "align_aspect")


def in_range(spec, value):
    """Whether ``value`` is valid for a range of ``native.option_ranges()``: finite, and 0 when 0 is special
    (``spec["zero"]``), or inside [min, max] with the ends open as flagged."""
    if value != value or value in (float("inf"), float("-inf")):
        return False
    if spec["zero"] is not None and value == 0:
        return True
    above = value > spec["min"] if spec["min_open"] else value >= spec["min"]
    below = value < spec["max"] if spec["max_open"] else value <= spec["max"]
    return above and below


def property_bounds(key):
    """Keyword arguments ``min`` / ``max`` of the Blender property of a numeric setting, from its range (an
    unbounded end is left out; an open end is the bound itself, which normalized() then rejects; min is 0 when 0
    is a special value below the range, e.g. "off")."""
    if key in ADDON_RANGES:
        low, high = ADDON_RANGES[key]
        return {"min": low, "max": high}
    spec = NATIVE_RANGES[key]
    cast = int if spec["integer"] else float
    out = {}
    low = spec["min"]
    if spec["zero"] is not None and not low <= 0:
        low = 0
    if low != float("-inf"):
        out["min"] = cast(low)
    if spec["max"] != float("inf"):
        out["max"] = cast(spec["max"])
    return out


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
    packer = str(out["uv_packer"]).upper()
    if packer not in UV_PACKERS:
        raise ValueError("uv_packer must be one of %s, got %r" % (", ".join(UV_PACKERS), out["uv_packer"]))
    out["uv_packer"] = packer
    remesh = str(out["remesh"]).lower()
    if remesh not in REMESH_POLICIES:
        raise ValueError("remesh must be one of %s, got %r" % (", ".join(REMESH_POLICIES), out["remesh"]))
    out["remesh"] = remesh
    numeric = tuple(NATIVE_RANGES) + tuple(ADDON_RANGES)
    for key in NATIVE_KEYS + ADDON_KEYS:
        if key not in numeric + ("until", "remesh", "result_topology", "uv_packer"):
            out[key] = bool(out[key])
    for key in numeric:
        integer = (key in NATIVE_RANGES and NATIVE_RANGES[key]["integer"]) or key in ADDON_INTEGERS
        try:
            out[key] = int(out[key]) if integer else float(out[key])
        except (TypeError, ValueError):
            raise ValueError("%s must be %s, got %r" % (key, "an integer" if integer else "a number", out[key])) from None
        if out[key] != out[key]:
            raise ValueError("%s must not be NaN" % key)
    for key, spec in NATIVE_RANGES.items():
        if not in_range(spec, out[key]):
            raise ValueError("%s must be %s, got %r" % (key, spec["text"], out[key]))
    for key, (low, high) in ADDON_RANGES.items():
        if not low <= out[key] <= high:
            raise ValueError("%s must be in [%s, %s], got %r" % (key, low, high, out[key]))
    if not out["uv_margin"] < 0.25 * out["texture_size"]:
        raise ValueError("uv_margin must be below a quarter of texture_size (%d pixels), got %r"
                         % (out["texture_size"], out["uv_margin"]))
    return out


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


def summary_rows(stats):
    """The panel's short table: (label, value) for patches, T-joints, singularities, the fit error, the texel
    density of the patch UVs and the seconds, those the run computed."""
    rows = []
    for key, label in (("patches", "Patches"), ("t_joints", "T-Joints"), ("singularities", "Singularities")):
        if key in stats:
            rows.append((label, str(stats[key])))
    if "fit_l2" in stats and "fit_linf" in stats:
        rows.append(("Fit Error", "%.3g%% / %.3g%% (L2 / max)" % (100 * stats["fit_l2"], 100 * stats["fit_linf"])))
    texels = stats.get("texel_density")
    if isinstance(texels, dict) and "median" in texels:
        rows.append(("Texel Density", "%.4g px/unit (%.4g-%.4g) at %d px" % (
            texels["median"], texels["min"], texels["max"], texels["texture_size"])))
    seconds = stats.get("seconds")
    if isinstance(seconds, dict) and "total" in seconds:
        rows.append(("Seconds", "%.2f" % float(seconds["total"])))
    return rows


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
