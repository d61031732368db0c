"""options_map.py as plain Python, against the real native Options (in Blender and with /usr/bin/python3)."""

import math
import re

import pytest

from conftest import IN_BLENDER, load_native, load_plain_module

options_map = load_plain_module("options_map")


@pytest.fixture(scope="module")
def native():
    module = load_native()
    if module is None:
        pytest.fail("the native module is not built: cmake --build build --target _native")
    return module


def test_defaults_match_native_defaults(native):
    """The add-on's defaults are the native defaults, so an untouched panel runs the documented pipeline."""
    opts, settings, unsupported = options_map.to_options({}, native)
    fresh = native.Options()
    assert unsupported == []
    assert opts.until == "" and settings["until"] == "ALL"
    assert opts.mesh.repair == fresh.mesh.repair
    assert opts.mesh.sharp_angle_degrees == pytest.approx(fresh.mesh.sharp_angle_degrees)
    assert opts.features.sharp_angle_degrees == pytest.approx(fresh.features.sharp_angle_degrees)
    assert opts.features.ridge_threshold == pytest.approx(fresh.features.ridge_threshold)
    assert opts.field.salient_weight == pytest.approx(fresh.field.salient_weight)
    if hasattr(fresh, "param"):
        assert opts.param.unit_in_edge_lengths == pytest.approx(fresh.param.unit_in_edge_lengths)
        assert opts.param.max_stiffening_iterations == fresh.param.max_stiffening_iterations
    assert opts.optimize.max_aspect == pytest.approx(fresh.optimize.max_aspect)
    assert opts.optimize.max_error == pytest.approx(fresh.optimize.max_error)
    assert opts.fit.control_level == fresh.fit.control_level


def test_values_reach_native_fields(native):
    values = {
        "until": "field",
        "repair": False,
        "sharp_angle_degrees": 50.0,
        "ridge_threshold": 2.5,
        "salient_weight": 0.25,
        "param_unit": 3.0,
        "max_stiffening": 7,
        "max_aspect": 2.5,
        "max_error": 0.004,
        "fit_level": 0,
    }
    opts, settings, unsupported = options_map.to_options(values, native)
    assert opts.optimize.max_aspect == 2.5 and opts.optimize.max_error == 0.004
    assert opts.fit.control_level == 0
    assert opts.until == "field"
    assert opts.mesh.repair is False
    assert opts.mesh.sharp_angle_degrees == 50.0 and opts.features.sharp_angle_degrees == 50.0
    assert opts.features.ridge_threshold == 2.5
    assert opts.field.salient_weight == 0.25
    if hasattr(opts, "param"):
        assert opts.param.unit_in_edge_lengths == 3.0 and opts.param.max_stiffening_iterations == 7
        assert unsupported == []
    else:  # this native build has no parametrization stage yet: reported, not silently dropped
        assert unsupported == ["param.unit_in_edge_lengths", "param.max_stiffening_iterations"]
    summary = options_map.options_summary(opts)
    assert summary["until"] == "field" and summary["mesh.repair"] is False


@pytest.mark.parametrize("until", ["ALL", "all", "", "info", "FIELD", "param", "tmesh", "optimize", "fit"])
def test_until_names(native, until):
    opts, settings, _ = options_map.to_options({"until": until}, native)
    expected = "" if until.lower() in ("all", "") else until.lower()
    assert opts.until == expected


@pytest.mark.parametrize(
    "values, message",
    [
        ({"until": "quads"}, "until"),
        ({"sharp_angle_degrees": -1.0}, "sharp_angle_degrees"),
        ({"sharp_angle_degrees": 181.0}, "sharp_angle_degrees"),
        ({"param_unit": 0.0}, "param_unit"),
        ({"salient_weight": float("nan")}, "salient_weight"),
        ({"max_stiffening": -2}, "max_stiffening"),
        ({"ridge_threshold": "abc"}, "ridge_threshold"),
        ({"crease_threshold": 1.5}, "crease_threshold"),
        ({"max_aspect": 0.5}, "max_aspect"),
        ({"max_error": -0.1}, "max_error"),
        ({"fit_level": 2}, "fit_level"),
        ({"uv_packer": "xatlas"}, "uv_packer"),
    ],
)
def test_bad_values_raise_value_error_naming_the_setting(values, message):
    with pytest.raises(ValueError, match=message):
        options_map.normalized(values)


def test_uv_packer_names():
    assert options_map.DEFAULTS["uv_packer"] == "SHELF" and options_map.normalized({})["uv_packer"] == "SHELF"
    assert options_map.normalized({"uv_packer": "blender"})["uv_packer"] == "BLENDER"


def test_unknown_key_raises():
    with pytest.raises(KeyError, match="bogus"):
        options_map.normalized({"bogus": 1})


def test_format_stats_orders_and_times():
    lines = options_map.format_stats(
        {"genus": 1, "vertices": 10, "index_sum": 0.0, "extra": 2.5, "seconds": {"info": 0.5, "total": 1.25}}
    )
    assert lines[0] == "vertices: 10"
    assert lines[1] == "genus: 1"
    assert "extra: 2.5" in lines
    assert lines[-1] == "time: info 0.50s, total 1.25s"


# ---- one source of defaults and ranges: the native range tables (native/include/tmesh/*.h) ----------------------

NUMERIC_NATIVE_KEYS = tuple(options_map.NATIVE_RANGES)


def _native_paths(key):
    return [path for k, path in options_map._NATIVE_FIELDS if k == key]


def test_every_native_setting_has_a_native_default_and_numeric_ones_a_range(native):
    """DEFAULTS of the native settings are a fresh native Options' values and option_ranges()' defaults."""
    fresh = native.Options()
    table = native.option_ranges()
    assert set(options_map.NATIVE_KEYS) == {"until"} | {k for k, _ in options_map._NATIVE_FIELDS}
    for key in options_map.NATIVE_KEYS:
        if key == "until":
            continue
        for path in _native_paths(key):
            group, field = path.split(".")
            value = getattr(getattr(fresh, group), field)
            assert options_map.DEFAULTS[key] == value and type(options_map.DEFAULTS[key]) is type(value), path
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                spec = table[group][field]
                assert spec["default"] == value, path
                assert options_map.NATIVE_RANGES[key] == spec, path  # both paths of sharp_angle_degrees agree
    assert set(NUMERIC_NATIVE_KEYS) == {"min_triangles", "sharp_angle_degrees", "sharp_contrast", "ridge_threshold",
                                        "salient_weight", "param_unit", "max_stiffening", "align_aspect", "max_aspect", "max_error",
                                        "target_patches", "max_patch_area",
                                        "fit_level"}


def test_option_ranges_cover_the_bound_members(native):
    """Every exported range is a member of the bound options object, with the exported default."""
    fresh = native.Options()
    for group, fields in native.option_ranges().items():
        for field, spec in fields.items():
            assert getattr(getattr(fresh, group), field) == spec["default"], (group, field)
            assert spec["text"], (group, field)


def _just_outside_and_bounds(spec):
    """(values that must be rejected, values that must be accepted) at the ends of a range."""
    step = (lambda v, d: v + d) if spec["integer"] else (lambda v, d: math.nextafter(v, d * math.inf))
    bad, good = [], []
    for end, inward in ((spec["min"], 1), (spec["max"], -1)):
        if math.isinf(end):
            continue
        is_open = spec["min_open"] if inward == 1 else spec["max_open"]
        if is_open:
            bad.append(end)
            good.append(step(end, inward))
        else:
            good.append(end)
            bad.append(step(end, -inward))
    if spec["zero"] is not None:
        good.append(0)
        bad = [v for v in bad if v != 0]
    return bad, good


@pytest.mark.parametrize("key", NUMERIC_NATIVE_KEYS)
def test_normalized_checks_the_native_range(native, key):
    """normalized() accepts each bound and rejects the value just outside it, naming the setting and the native
    range; the native validate() agrees on every one of those values."""
    spec = options_map.NATIVE_RANGES[key]
    bad, good = _just_outside_and_bounds(spec)
    assert bad, key
    cast = int if spec["integer"] else float
    for value in good:
        assert options_map.normalized({key: value})[key] == cast(value)
    for value in bad:
        with pytest.raises(ValueError, match=re.escape("%s must be %s, got " % (key, spec["text"]))):
            options_map.normalized({key: value})
    for path in _native_paths(key):
        group, field = path.split(".")
        for value, valid in [(v, True) for v in good] + [(v, False) for v in bad]:
            opts = native.Options()
            setattr(getattr(opts, group), field, cast(value))
            if valid:
                getattr(opts, group).validate()
                opts.validate()
            else:
                with pytest.raises(native.InvalidInputError, match=r"option \w+ must be "):
                    getattr(opts, group).validate()
                with pytest.raises(native.InvalidInputError):
                    opts.validate()


@pytest.mark.parametrize("key", NUMERIC_NATIVE_KEYS + tuple(options_map.ADDON_RANGES))
def test_property_bounds_are_the_ranges(key):
    """The Blender properties' min / max: the range's ends (0 where 0 means off below the range, none where the
    range is unbounded)."""
    bounds = options_map.property_bounds(key)
    if key in options_map.ADDON_RANGES:
        assert (bounds["min"], bounds["max"]) == options_map.ADDON_RANGES[key]
        return
    spec = options_map.NATIVE_RANGES[key]
    low = 0 if spec["zero"] is not None and spec["min"] > 0 else spec["min"]
    assert bounds.get("min", -math.inf) == low
    assert bounds.get("max", math.inf) == spec["max"]


def test_remesh_thresholds_are_the_native_constants(native):
    assert options_map.SLIVER_SHARE == native.MeshOptions.sliver_share
    assert options_map.SLIVER_ANGLE_DEGREES == native.MeshOptions.sliver_angle_degrees


@pytest.mark.skipif(not IN_BLENDER, reason="the Blender properties need Blender")
def test_blender_properties_read_the_native_source(addon, native):
    """Each numeric property's default, hard min and hard max are the native default and range (float properties
    are single precision), and the Remesh 'auto' description states the native thresholds."""
    import bpy

    rna = bpy.types.Scene.bl_rna.properties["tmesh_layout"].fixed_type.properties
    for key in NUMERIC_NATIVE_KEYS + tuple(options_map.ADDON_RANGES):
        prop = rna[key]
        assert prop.default == pytest.approx(options_map.DEFAULTS[key], rel=1e-6), key
        bounds = options_map.property_bounds(key)
        if "min" in bounds:
            assert prop.hard_min == pytest.approx(bounds["min"], rel=1e-6), key
        if "max" in bounds:
            assert prop.hard_max == pytest.approx(bounds["max"], rel=1e-6), key
    assert rna["uv_packer"].default == options_map.DEFAULTS["uv_packer"]
    assert tuple(item.identifier for item in rna["uv_packer"].enum_items) == options_map.UV_PACKERS
    auto = [item for item in rna["remesh"].enum_items if item.identifier == "auto"][0]
    expected = "more than %g%% of the triangles with an angle under %g degrees" % (
        100 * native.MeshOptions.sliver_share, native.MeshOptions.sliver_angle_degrees)
    assert expected in auto.description


def test_presets_are_full_valid_settings_that_differ_from_the_defaults():
    """Every built-in preset is a complete, valid settings dict; each but Default changes something; the
    command-line names find them; an unknown name is an error naming the presets."""
    assert options_map.preset_values("Default") == options_map.normalized({})
    for name, changes in options_map.PRESETS.items():
        values = options_map.preset_values(name)
        assert set(values) == set(options_map.DEFAULTS) and values == options_map.normalized(values)
        assert all(values[key] == value for key, value in changes.items())
        assert (values != options_map.normalized({})) == (name != "Default"), name
        assert options_map.preset_values(name.lower().replace(" ", "-")) == values
    assert options_map.preset_values("texturing")["until"] == "optimize"
    with pytest.raises(KeyError, match="mechanical-part"):
        options_map.preset_values("no such preset")


def test_summary_rows_are_the_main_statistics():
    rows = options_map.summary_rows({"patches": 12, "t_joints": 3, "singularities": 8, "fit_l2": 0.0012,
                                     "fit_linf": 0.02, "vertices": 100, "seconds": {"field": 0.5, "total": 1.25},
                                     "texel_density": {"texture_size": 1024, "min": 80.0, "median": 100.0,
                                                       "max": 125.5}})
    assert rows == [("Patches", "12"), ("T-Joints", "3"), ("Singularities", "8"),
                    ("Fit Error", "0.12% / 2% (L2 / max)"), ("Texel Density", "100 px/unit (80-125.5) at 1024 px"),
                    ("Seconds", "1.25")]
    assert options_map.summary_rows({"vertices": 3}) == []
