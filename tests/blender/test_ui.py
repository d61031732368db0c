"""The add-on in a real Blender window: Blender under Xvfb runs ui_session.py (driven by bpy.app.timers) and
reports what it saw: the modal run, the redo of the last run with changed properties, the sidebar panel drawn in
the window, and a run cancelled with Esc. Screenshots land next to the report (pytest's tmp_path)."""

import json
import os
import shutil
import subprocess

import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

from conftest import TESTS  # noqa: E402


def test_modal_run_redo_panel_and_cancel_in_a_window(tmp_path):
    if shutil.which("xvfb-run") is None:
        pytest.skip("xvfb-run is missing (Debian package xvfb; scripts/test.sh installs it)")
    out = tmp_path / "ui.json"
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x800x24", bpy.app.binary_path, "--factory-startup",
           "--enable-event-simulate", "--python", os.path.join(TESTS, "ui_session.py"), "--", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=str(tmp_path))
    log = proc.stdout[-3000:] + proc.stderr[-3000:]
    assert out.is_file(), log
    seen = json.loads(out.read_text())
    assert seen["errors"] == [], seen["errors"]
    assert "Traceback" not in proc.stdout + proc.stderr, log  # e.g. a draw error of the panel

    # The modal run: invoke returns RUNNING_MODAL, the result appears, and the run is the redo panel's operator.
    assert seen["invoke"] == ["RUNNING_MODAL"]
    assert seen["modal_results"] == ["Torus_tmesh"] and seen["modal_stats"]["patches"] > 0
    assert seen["last_operator"] == "OBJECT_OT_tmesh_layout"
    assert seen["last_max_aspect"] == seen["scene_max_aspect"]
    # The redo with changed properties replaces the result with theirs.
    assert seen["redo"] == ["FINISHED"] and seen["redo_results"] == ["Torus_tmesh"]
    assert seen["redo_stages"].split(",")[-1] == "optimize" and seen["redo_last_target"] == 16
    assert abs(seen["redo_stats"]["patches"] - 16) <= 4
    assert seen["call_panel"] == ["INTERFACE"]
    # Esc cancels: the worker stops, nothing is created.
    assert seen["invoke_cancel"] == ["RUNNING_MODAL"] and seen["worker_running_before_esc"]
    assert not seen["worker_running_after_esc"]
    assert seen["cancel_objects_same"] and seen["cancel_results"] == []
    assert (tmp_path / "after_run.png").is_file() and (tmp_path / "after_redo.png").is_file()
