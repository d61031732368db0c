"""Smoke test of the headless script: run_layout.py --sample in a subprocess writes .blend, .png, .json."""

import json
import os

import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

from conftest import SCRIPTS_DIR, shared_mesh  # noqa: E402
from helpers import run_captured, run_layout_command  # noqa: E402


def _blender(args, tmp_path):
    return run_captured(run_layout_command(args), tmp_path, timeout=300)


def test_sample_writes_blend_png_json(tmp_path):
    out = tmp_path / "out"
    args = ["--sample", "--sample-cell", "0.1", "--until", "field", "--resolution", "160x120", "--out", str(out)]
    proc = _blender(args, tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    for name in ("result.blend", "result.png", "layout.json", "report.txt"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    doc = json.loads((out / "layout.json").read_text())
    assert isinstance(doc, dict) and doc
    assert "genus:" in proc.stdout and "genus" in (out / "report.txt").read_text()
    with open(out / "result.png", "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_batch_and_failure_exit_code(tmp_path):
    cube = shared_mesh("cube.obj")
    out = tmp_path / "batch"
    missing = str(tmp_path / "missing.obj")
    proc = _blender(["--input", cube, missing, "--until", "info", "--no-render", "--out", str(out)], tmp_path)
    assert proc.returncode != 0, "a missing input must fail the batch"
    assert "missing" in proc.stderr
    assert (out / "cube" / "layout.json").is_file() and (out / "cube" / "result.blend").is_file()
    summary = json.loads((out / "batch.json").read_text())
    assert summary["failures"] == ["missing"]
    assert summary["results"][0]["stats"]["vertices"] == 1016


def test_preset_option_sets_the_defaults_and_reaches_the_child_runs():
    """--preset starts every setting from the add-on's preset; options given beside it win; a batch's child runs get
    the same settings."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("run_layout_under_test", os.path.join(SCRIPTS_DIR, "run_layout.py"))
    run_layout = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run_layout)
    from tmesh_layout import options_map

    args = run_layout.parse_args(["--sample", "--out", "x", "--preset", "texturing"])
    assert run_layout.settings_from_args(args) == options_map.preset_values("Texturing")
    args = run_layout.parse_args(["--sample", "--out", "x", "--preset", "organic-or-scan", "--max-aspect", "3"])
    settings = run_layout.settings_from_args(args)
    assert settings["feature_curves"] is False and settings["max_aspect"] == 3.0
    child = run_layout.parse_args(run_layout.child_argv(args, "in.obj", "out"))
    assert run_layout.settings_from_args(child) == settings
    assert run_layout.settings_from_args(run_layout.parse_args(["--sample", "--out", "x"])) == options_map.normalized({})
