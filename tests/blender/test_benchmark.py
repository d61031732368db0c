"""The benchmark (blender_scripts/benchmark.py) end to end on one small mesh, and its QuadriFlow timeout."""

import csv
import importlib.util
import os
import subprocess

import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender: run tests/run_blender_tests.py")

from conftest import SCRIPTS_DIR, shared_mesh  # noqa: E402

BENCHMARK = os.path.join(SCRIPTS_DIR, "benchmark.py")


def _load_benchmark():
    spec = importlib.util.spec_from_file_location("tmesh_benchmark", BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_benchmark_writes_table_quadriflow_and_uv_rows(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    os.symlink(shared_mesh("cube.obj"), meshes / "cube.obj")
    out = tmp_path / "out"
    cmd = [bpy.app.binary_path, "--background", "--factory-startup", "--python-exit-code", "1", "--python", BENCHMARK,
           "--", "--meshes", str(meshes), "--repeat", "1", "--out", str(out),
           "--scaling", "--scaling-mesh", "cube", "--scaling-levels", "0"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    md = (out / "BENCHMARKS.md").read_text()
    table1 = [line for line in md.splitlines() if line.startswith("| cube | 2028 |")]
    assert table1, "no Table 1 row for cube"
    cells = [c.strip() for c in table1[0].strip("|").split("|")]
    assert cells[2] == "8"  # N_s: the cube's 8 corner cones
    assert int(cells[6]) > 0 and int(cells[7]) > 0  # N_Q, N_P
    qf = [line for line in md.splitlines() if line.startswith("| cube | N_Q")]
    assert qf and "| yes |" in qf[0], qf  # QuadriFlow ran in its worker process and changed the mesh
    uv = [line for line in md.splitlines() if line.startswith("| cube | ours: TMesh Patches")]
    assert uv and "| 0 |" in uv[0], uv  # no flipped UV triangle
    with open(out / "benchmarks" / "results.csv") as f:
        rows = list(csv.DictReader(f))
    value = {(r["section"], r["model"], r["metric"]): r["value"] for r in rows}
    assert value[("ours", "cube", "faces")] == "2028"
    assert value[("ours", "cube", "singularities")] == "8"
    assert float(value[("quadriflow", "cube", "seconds")]) > 0
    # the scaling section: the cube itself at level 0, with what its parametrization did
    lines = md.splitlines()
    header = [i for i, line in enumerate(lines) if line.startswith("| level | triangles | fine quads | solves |")]
    assert header, "no parametrization work table in the scaling section"
    work = [c.strip() for c in lines[header[0] + 2].strip("|").split("|")]
    assert work[:3] == ["0", "2028", "816"], work  # level, triangles, the cube's 816 fine quads
    scaled = {(r["config"], r["metric"]): r["value"] for r in rows if r["section"] == "scaling"}
    assert int(work[3]) >= 1 and int(scaled[("level0", "param_solves")]) == int(work[3])


def test_quadriflow_run_that_exceeds_the_timeout_is_reported_not_waited_for(tmp_path):
    bench = _load_benchmark()
    rec = bench.run_quadriflow(bpy, shared_mesh("sphere.obj"), str(tmp_path), 2000, 1, True, 0.1)
    assert rec["target"] == 2000
    assert "did not finish in" in rec["error"]
    ok = bench.run_quadriflow(bpy, shared_mesh("cube.obj"), str(tmp_path), 200, 1, True, 300)
    assert "error" not in ok, ok
    assert ok["changed"] and ok["all_quads"] and ok["faces"] > 0 and ok["seconds"] > 0
