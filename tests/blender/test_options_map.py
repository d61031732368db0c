"""options_map.py as plain Python, against the real native Options (in Blender and with /usr/bin/python3)."""

import pytest

from conftest import load_native, load_plain_module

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
    ],
)
def test_bad_values_raise_value_error_naming_the_setting(values, message):
    with pytest.raises(ValueError, match=message):
        options_map.normalized(values)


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
