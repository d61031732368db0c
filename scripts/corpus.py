#!/usr/bin/python3
"""Corpus run: the CLI `tmesh layout` over every mesh of ../shared/meshes and ../shared/meshes/corpus, one at a time,
each under a time limit, and an independent check of every layout it writes (docs/benchmark.md, "Corpus run").

    scripts/corpus.sh [--timeout 120] [--only NAME[,NAME]] [--jobs 1] [--cli build/tmesh] [--no-write] [--keep DIR]
                      [--commit TEXT]

Per mesh it runs `nice -n 10 CLI layout MESH --out DIR` and checks the written files, not the tool's own statistics:

  uncovered  triangles whose layout.json "triangles" entry has patch < 0 (or a patch id that does not exist, or no
             entry at all), plus input triangles that no refined triangle comes from. The input triangles are counted
             from the OBJ file itself; a coarse mesh (or loose part) is refined by midpoint subdivision first, and
             then layout.json's "refinement" (refined.obj) is the mesh every triangle id and param.obj refer to:
             its triangle_origin must cover every input triangle, and the refined triangles of each input triangle
             must add up to its area. A mesh of slivers is remeshed instead ("refinement": "remeshed"): then only
             the total areas must agree (within REMESH_AREA_TOLERANCE)
  flipped    triangles of param.obj whose signed area in the per-corner vt is <= 0; the triangles of a part that
             failed (stats "parts", status "failed") have no parametrization (patch -1 and every vt (0, 0)) and are
             left out (they are uncovered)
  st_flipped triangles in a patch whose corners in its (s, t) (layout.json "triangles" "st", what the patch UVs and
             the texturing use) are not counter-clockwise (signed area <= 0)
  left_out   the tool's flipped triangles of the parametrization that its fine quads left out, the holes around them
             closed with quads (stats "quad_masked_triangles": the param stage's last resort)
  holes      the tool's grid cells dropped by the quad extraction (stats "quad_dropped_cells") plus the fine quads of
             quads.obj that no patch of layout.json lists ("free quads", counted here)
  patches, T-joints  the entries of layout.json's "patches" and the T-mesh vertices of type "tjoint"

A layout is valid when the CLI exits 0, uncovered, st_flipped and holes are all 0, and flipped is 0 or every flipped
triangle is one the fine quads left out (flipped <= left_out). A mesh is a success when its
layout is valid, or when it is one of EXPECTED_ERRORS (moebius: exit 2 with "orientable" in the message).

Writes benchmarks/corpus.csv (one row per mesh) and the "## Corpus" section of BENCHMARKS.md (between the markers
below; appended when they are absent; the rest of the file is left alone). With --only, the other meshes' rows are
kept from the existing benchmarks/corpus.csv (each row has its own date and commit). `--self-check` tests the
checking code on a synthetic layout without running the CLI.
"""
import argparse
import concurrent.futures
import csv
import datetime
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MESH_DIRS = [("shared", os.path.join(REPO, "..", "shared", "meshes")),
             ("corpus", os.path.join(REPO, "..", "shared", "meshes", "corpus"))]
BEGIN, END = "<!-- corpus:begin -->", "<!-- corpus:end -->"
# meshes that must fail with a clear error: name -> (exit code, text the message must contain)
EXPECTED_ERRORS = {"moebius": (2, "orientable")}
# A remeshed copy (layout.json "refinement": "remeshed") lies on the input surface: its area may differ from the
# input's only by the chords of curved parts.
REMESH_AREA_TOLERANCE = 0.01

COLUMNS = ["mesh", "set", "triangles", "refined_triangles", "refinement_levels", "status", "exit", "valid",
           "success", "flipped", "left_out", "st_flipped", "uncovered", "holes", "dropped_cells", "free_quads", "patches", "t_joints", "parts",
           "failed_parts", "seconds", "cpu_seconds", "peak_rss_mb", "tool_flipped", "tool_holes", "tool_t_joints",
           "unit", "param_attempts", "message", "date", "commit"]


# ---------------------------------------------------------------------------------------------------------------
# Checking a written layout
# ---------------------------------------------------------------------------------------------------------------

def _obj_faces(path, with_vt=False):
    """Faces of an OBJ file as triangles (polygons fan-triangulated): vertex indices, and vt indices if asked
    (0-based; negative indices resolved). Returns (V, F) or (V, VT, F, FT) as numpy arrays."""
    verts, uvs, faces, ftex = [], [], [], []
    with open(path, "r", errors="replace") as f:
        for line in f:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("vt "):
                uvs.append([float(x) for x in line.split()[1:3]])
            elif line.startswith("f "):
                corners = line.split()[1:]
                vi, ti = [], []
                for c in corners:
                    parts = c.split("/")
                    v = int(parts[0])
                    vi.append(v - 1 if v > 0 else len(verts) + v)
                    if with_vt:
                        t = int(parts[1]) if len(parts) > 1 and parts[1] else 0
                        ti.append(t - 1 if t > 0 else (len(uvs) + t if t < 0 else -1))
                for k in range(1, len(vi) - 1):
                    faces.append([vi[0], vi[k], vi[k + 1]])
                    if with_vt:
                        ftex.append([ti[0], ti[k], ti[k + 1]])
    V = np.array(verts, dtype=float).reshape(-1, 3)
    F = np.array(faces, dtype=np.int64).reshape(-1, 3)
    if not with_vt:
        return V, F
    return V, np.array(uvs, dtype=float).reshape(-1, 2), F, np.array(ftex, dtype=np.int64).reshape(-1, 3)


def count_triangles(obj_path):
    """Triangles of an input OBJ after fan triangulation (what the CLI's triangle ids refer to)."""
    n = 0
    with open(obj_path, "r", errors="replace") as f:
        for line in f:
            if line.startswith("f "):
                n += max(0, len(line.split()) - 3)
    return n


def _quad_count(path):
    with open(path, "r", errors="replace") as f:
        return sum(1 for line in f if line.startswith("f "))


def _triangle_areas(V, F):
    """3D areas of the triangles F of vertices V."""
    if not len(F):
        return np.zeros(0)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def _edge_components(F):
    """Edge-connected components of the triangles F: one label per triangle (the smallest triangle id of its
    component)."""
    n = len(F)
    if not n:
        return np.zeros(0, dtype=np.int64)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    e.sort(axis=1)
    t = np.tile(np.arange(n, dtype=np.int64), 3)
    order = np.lexsort((e[:, 1], e[:, 0]))
    e, t = e[order], t[order]
    same = np.all(e[1:] == e[:-1], axis=1)
    a, b = t[:-1][same], t[1:][same]  # triangles sharing an edge (consecutive in the sorted edge list)
    label = np.arange(n, dtype=np.int64)
    while True:  # min-label propagation with pointer jumping
        old = label.copy()
        m = np.minimum(label[a], label[b])
        np.minimum.at(label, a, m)
        np.minimum.at(label, b, m)
        label = label[label]
        if np.array_equal(label, old):
            return label


def _main_warning(warnings, r):
    """The warning that best explains an invalid layout: a failed part, then dropped cells / holes, then flips."""
    keys = []
    if r.get("failed_parts"):
        keys.append("has no layout")
    if r.get("holes"):
        keys.append("left as holes")
    if r.get("flipped") or r.get("uncovered"):
        keys += ["flipped", "fail", "error"]
    keys += ["left as holes", "has no layout", "fail", "hole"]
    for k in keys:
        for w in warnings:
            if k in str(w):
                return str(w)
    return str(warnings[0]) if warnings else ""


def _check_refined_areas(input_path, input_triangles, origin, hit, RV, RF, prob):
    """The refined triangles of an input triangle cover it: their areas add up to its area (the OBJ at input_path
    read again)."""
    IV, IF = _obj_faces(input_path)
    if len(IF) == input_triangles:
        a_in = _triangle_areas(IV, IF)
        a_sum = np.zeros(input_triangles)
        np.add.at(a_sum, origin, _triangle_areas(RV, RF))
        tol = 1e-6 * a_in + 1e-12 * max(float(a_in.max()) if len(a_in) else 0.0, 1e-300)
        off = np.nonzero(hit & (np.abs(a_sum - a_in) > tol))[0]
        if len(off):  # a repair's edge flip moves area between neighbours: compare such groups' sums
            comp = _edge_components(IF[off])
            d_in, d_ref, g_tol = np.zeros(len(off)), np.zeros(len(off)), np.zeros(len(off))
            np.add.at(d_in, comp, a_in[off])
            np.add.at(d_ref, comp, a_sum[off])
            np.add.at(g_tol, comp, tol[off])
            off = off[(np.abs(d_ref - d_in) > g_tol)[comp]]
        if len(off):
            prob.append("%d input triangles differ in area from their refined triangles (first: %d)" % (
                len(off), int(off[0])))


def _check_refinement(ref, RV, RF, input_triangles, input_path, r, prob):
    """Step (0) of check_layout with a "refinement" in layout.json: its counts against refined.obj (RV, RF; None if
    there is none) and its triangle_origin against the input. Returns (origin, n_ref, not_refined)."""
    origin = np.asarray(ref.get("triangle_origin", []), dtype=np.int64).reshape(-1)
    n_ref = len(origin)
    r["refinement_levels"] = ref.get("levels")
    if ref.get("triangles") != n_ref:
        prob.append("refinement: %s triangles but %d triangle_origin entries" % (ref.get("triangles"), n_ref))
    if RF is None:
        prob.append("refinement without refined.obj")
    else:
        if len(RF) != n_ref:
            prob.append("refined.obj has %d triangles, triangle_origin %d" % (len(RF), n_ref))
        if ref.get("vertices") != len(RV):
            prob.append("refined.obj has %d vertices, refinement %s" % (len(RV), ref.get("vertices")))
    bad_origin = int(np.count_nonzero((origin < 0) | (origin >= input_triangles)))
    if bad_origin:
        prob.append("%d triangle_origin entries are no input triangle" % bad_origin)
    hit = np.zeros(input_triangles, dtype=bool)
    hit[origin[(origin >= 0) & (origin < input_triangles)]] = True
    not_refined = int(np.count_nonzero(~hit))
    if ref.get("remeshed"):
        # a remeshed copy: its triangles name the nearest input triangle, so an input needle may have none;
        # the copy must cover the same surface: the areas agree within REMESH_AREA_TOLERANCE
        not_refined = 0
        if input_path and RF is not None:
            IV, IF = _obj_faces(input_path)
            a_in, a_out = float(_triangle_areas(IV, IF).sum()), float(_triangle_areas(RV, RF).sum())
            if abs(a_out - a_in) > REMESH_AREA_TOLERANCE * a_in:
                prob.append("the remeshed copy's area %.6g differs from the input's %.6g by more than %g%%" % (
                    a_out, a_in, 100 * REMESH_AREA_TOLERANCE))
    elif not_refined:
        prob.append("%d input triangles have no refined triangle (first: %d)" % (
            not_refined, int(np.nonzero(~hit)[0][0])))
    # the refined triangles of an input triangle cover it: their areas add up to its area
    if input_path and RF is not None and len(RF) == n_ref and not bad_origin and not ref.get("remeshed"):
        _check_refined_areas(input_path, input_triangles, origin, hit, RV, RF, prob)
    return origin, n_ref, not_refined


def _check_coverage(layout, ref, n_ref, n_patches, not_refined, r, prob):
    """Step (1) of check_layout: which of the n_ref (refined) triangles are in a patch. Returns that mask."""
    tris = layout.get("triangles") or []
    ids = np.array([t.get("patch", -1) if isinstance(t, dict) else -1 for t in tris], dtype=np.int64)
    if len(ids) > n_ref:
        ids = ids[:n_ref]
    bad_ids = int(np.count_nonzero(ids >= n_patches))
    if bad_ids:
        prob.append("%d triangles name a patch that does not exist" % bad_ids)
    if len(tris) != n_ref:
        prob.append("layout.json has %d triangles, the %s mesh %d" % (
            len(tris), "refined" if ref is not None else "input", n_ref))
    covered = np.zeros(n_ref, dtype=bool)
    covered[:len(ids)] = (ids >= 0) & (ids < n_patches)
    r["uncovered"] = int(np.count_nonzero(~covered)) + not_refined
    r["st_flipped"] = _st_flipped(tris[:n_ref], covered[:len(tris)], prob)
    return covered


def _st_flipped(tris, covered, prob):
    """Triangles in a patch whose three (s, t) corners are not counter-clockwise (or missing)."""
    bad = 0
    for t, c in zip(tris, covered):
        if not c:
            continue
        st = t.get("st") if isinstance(t, dict) else None
        try:
            (s0, t0), (s1, t1), (s2, t2) = st
            area2 = (s1 - s0) * (t2 - t0) - (t1 - t0) * (s2 - s0)
        except (TypeError, ValueError):
            area2 = None
        if area2 is None or not area2 > 0:
            bad += 1
    return bad


def _check_param(out_dir, RV, RF, n_ref, covered, origin, parts, r, prob):
    """Step (3) of check_layout: flipped triangles of the parametrization, from param.obj's per-corner vt."""
    param = os.path.join(out_dir, "param.obj")
    r["failed_part_triangles"] = 0
    if os.path.exists(param):
        PV, VT, F, FT = _obj_faces(param, with_vt=True)
        if len(F) != n_ref:
            prob.append("param.obj has %d triangles, layout.json's mesh %d" % (len(F), n_ref))
        elif RF is not None and len(RF) == len(F):
            # the same triangles as refined.obj (vertex numbering may differ): corner positions
            d = np.abs(PV[F] - RV[RF]).max() if len(F) else 0.0
            scale = max(float(np.abs(RV).max()) if len(RV) else 0.0, 1.0)
            if d > 1e-9 * scale:
                prob.append("param.obj's triangles are not refined.obj's (corners up to %.3g apart)" % d)
        if len(F) and (FT.min() < 0 or FT.max() >= len(VT)):
            prob.append("param.obj has faces without valid vt")
            r["flipped"] = len(F)
        else:
            a, b, c = VT[FT[:, 0]], VT[FT[:, 1]], VT[FT[:, 2]]
            area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
            flipped = ~(area2 > 0)  # <= 0 or NaN
            # a part without a layout (stats "parts" status "failed", also one inside a part) has no
            # parametrization: every corner's vt is (0, 0) and its patch is -1; those triangles are uncovered, not
            # flipped
            if len(F) == n_ref:
                none = np.all(VT[FT] == 0.0, axis=(1, 2)) & ~covered
                r["failed_part_triangles"] = int(np.count_nonzero(none))
                flipped &= ~none
                for i, n_tri, _ in r["failed_parts"]:
                    first = parts[i].get("first_triangle")
                    if first is not None and np.any(covered[origin == first]):
                        prob.append("failed part %d has triangles in patches (first: %s)" % (i + 1, first))
            r["flipped"] = int(np.count_nonzero(flipped))
    else:
        prob.append("no param.obj")
        r["flipped"] = None


def _check_holes(out_dir, stats, patches, r, prob):
    """Step (4) of check_layout: the tool's dropped grid cells, and fine quads in no patch (counted here)."""
    r["dropped_cells"] = stats.get("quad_dropped_cells")
    quads = os.path.join(out_dir, "quads.obj")
    if os.path.exists(quads) and patches is not None:
        nq = _quad_count(quads)
        used = np.zeros(nq, dtype=np.int64)
        for p in patches:
            q = np.asarray(p.get("quads", []), dtype=np.int64)
            q = q[(q >= 0) & (q < nq)]
            np.add.at(used, q, 1)
        r["free_quads"] = int(np.count_nonzero(used == 0))
        twice = int(np.count_nonzero(used > 1))
        if twice:
            prob.append("%d fine quads are in more than one patch" % twice)
    else:
        r["free_quads"] = None
        prob.append("no quads.obj or no patches")
    r["holes"] = (r["dropped_cells"] or 0) + (r["free_quads"] or 0)


def _tool_numbers(layout, stats, r):
    """Step (5) of check_layout: T-joints of the T-mesh, and what the tool says."""
    tm = layout.get("tmesh") or {}
    r["t_joints"] = sum(1 for v in tm.get("vertices", []) if v.get("type") == "tjoint") if tm else None
    r["tool_flipped"] = stats.get("flipped_triangles")
    r["left_out"] = stats.get("quad_masked_triangles") or 0
    r["tool_t_joints"] = stats.get("t_joints")
    r["tool_patches"] = stats.get("patches")
    ts = tm.get("stats", {})
    r["tool_holes"] = "dropped cells %s, defect vertices %s, T-mesh holes %s (closed %s, non-rectangular %s)" % (
        stats.get("quad_dropped_cells"), stats.get("quad_defect_vertices"), ts.get("holes", stats.get("holes")),
        ts.get("holesClosed"), ts.get("nonRectangularHoles"))


def check_layout(out_dir, input_triangles, input_path=None):
    """Checks the files `tmesh layout` wrote to out_dir against an input of input_triangles triangles (the OBJ at
    input_path, if given, also checks "refinement"'s triangle_origin by the areas).

    A coarse mesh (or loose part) is refined by midpoint subdivision first: layout.json's "refinement" then gives
    the refined mesh (also refined.obj) that every triangle id of layout.json and every face of param.obj refers to,
    and triangle_origin, the input triangle of each refined triangle. Counts are then over the refined triangles.

    Returns a dict: refined_triangles (what the ids refer to), refinement_levels, uncovered, flipped, free_quads,
    dropped_cells, holes, patches, t_joints, parts / failed_parts (the tool's stats["parts"]; failed ones as
    (index, input triangles, error)), failed_part_triangles (triangles without a parametrization, patch -1 and
    every vt (0, 0): counted as uncovered, not as flipped), the tool's own numbers (tool_flipped, tool_holes,
    tool_t_joints, tool_patches), warnings, main_warning and problems (a list of strings, empty when the files are complete and
    consistent)."""
    r = {"problems": []}
    prob = r["problems"]
    with open(os.path.join(out_dir, "layout.json")) as f:
        layout = json.load(f)
    stats = layout.get("stats", {})
    patches = layout.get("patches")
    n_patches = len(patches) if patches is not None else 0
    r["patches"] = n_patches
    if patches is None:
        prob.append("layout.json has no patches")

    # (0) the mesh the ids refer to: the input, or its refinement
    ref = layout.get("refinement")
    refined_obj = os.path.join(out_dir, "refined.obj")
    RV = RF = None
    if os.path.exists(refined_obj):
        RV, RF = _obj_faces(refined_obj)
    if ref is not None:
        origin, n_ref, not_refined = _check_refinement(ref, RV, RF, input_triangles, input_path, r, prob)
    else:
        origin = np.arange(input_triangles, dtype=np.int64)
        n_ref = input_triangles
        not_refined = 0
        r["refinement_levels"] = 0
        if RF is not None:
            prob.append("refined.obj without a refinement in layout.json")
    r["refined_triangles"] = n_ref

    # (1) coverage of the (refined) triangles
    covered = _check_coverage(layout, ref, n_ref, n_patches, not_refined, r, prob)

    # (2) the tool's parts (meshes of several components); a failed part's triangles keep patch -1
    parts = stats.get("parts") or []
    r["parts"] = len(parts)
    r["failed_parts"] = [(i, p.get("triangles"), str(p.get("error", "")).splitlines()[0] if p.get("error") else "")
                         for i, p in enumerate(parts) if p.get("status") != "laid out"]

    # (3) flipped triangles of the parametrization, from param.obj's per-corner vt
    _check_param(out_dir, RV, RF, n_ref, covered, origin, parts, r, prob)

    # (4) holes: the tool's dropped grid cells, and fine quads in no patch (counted here)
    _check_holes(out_dir, stats, patches, r, prob)

    # (5) T-joints of the T-mesh, and what the tool says
    _tool_numbers(layout, stats, r)
    r["peak_rss_mb"] = stats.get("peak_rss_mb")
    r["warnings"] = layout.get("warnings", [])
    r["main_warning"] = _main_warning(r["warnings"], r)
    return r


# ---------------------------------------------------------------------------------------------------------------
# Running the CLI
# ---------------------------------------------------------------------------------------------------------------

def _first_error_line(text):
    lines = [l.strip() for l in text.splitlines() if l.strip()]
    for l in lines:
        if "error" in l.lower() or "failure" in l.lower() or "failed" in l.lower():
            return l
    return lines[0] if lines else ""


def run_cli(cli, mesh_path, out_dir, timeout, memory_limit_gb=0):
    """Runs `nice -n 10 cli layout mesh --out out_dir` with a wall-clock limit. Returns (exit code or None on
    timeout, signal number or None, wall seconds, CPU seconds, stderr text)."""
    cmd = ["nice", "-n", "10"]
    if memory_limit_gb and shutil.which("prlimit"):
        cmd += ["prlimit", "--as=%d" % int(memory_limit_gb * 2 ** 30), "--"]
    cmd += [cli, "layout", mesh_path, "--out", out_dir]
    os.makedirs(out_dir, exist_ok=True)
    err_path = os.path.join(out_dir, "stderr.txt")
    with open(os.path.join(out_dir, "stdout.txt"), "wb") as out, open(err_path, "wb") as err:
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL, start_new_session=True)
        status, usage, timed_out = None, None, False
        while True:
            pid, st, ru = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                status, usage = st, ru
                break
            if time.monotonic() - t0 > timeout:
                timed_out = True
                for sig, grace in ((signal.SIGTERM, 3.0), (signal.SIGKILL, None)):
                    try:
                        os.killpg(proc.pid, sig)  # the session started for this run only
                    except ProcessLookupError:
                        pass
                    t1 = time.monotonic()
                    while grace is None or time.monotonic() - t1 < grace:
                        pid, st, ru = os.wait4(proc.pid, os.WNOHANG)
                        if pid:
                            status, usage = st, ru
                            break
                        time.sleep(0.05)
                    if status is not None:
                        break
                break
            time.sleep(0.02)
        seconds = time.monotonic() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped above: keep Popen from waiting again
    with open(err_path, "r", errors="replace") as f:
        stderr = f.read()
    cpu = usage.ru_utime + usage.ru_stime if usage else None
    if timed_out:
        return None, None, seconds, cpu, stderr
    if os.WIFSIGNALED(status):
        return None, os.WTERMSIG(status), seconds, cpu, stderr
    return os.WEXITSTATUS(status), None, seconds, cpu, stderr


def _param_summary(row, out_dir):
    """The tool's unit and parametrization attempts (name: flipped after the attempt), when layout.json exists."""
    try:
        with open(os.path.join(out_dir, "layout.json")) as f:
            stats = json.load(f).get("stats", {})
    except (OSError, ValueError):
        return
    row["unit"] = stats.get("unit_in_edge_lengths", "")
    row["param_attempts"] = ", ".join("%s: %s flipped" % (a.get("name"), a.get("flipped_triangles"))
                                      for a in stats.get("param_attempts") or [])


def _check_finished(row, out_dir, path):
    """Fills a finished run's row from the independent check of its layout in out_dir."""
    row["status"] = "finished"
    try:
        c = check_layout(out_dir, row["triangles"], path)
    except (OSError, ValueError, KeyError, TypeError, IndexError) as e:
        row.update(valid="no", message="cannot check the layout: %s" % e)
    else:
        for k in ("refined_triangles", "refinement_levels", "flipped", "left_out", "st_flipped", "uncovered", "holes",
                  "dropped_cells",
                  "free_quads", "patches", "t_joints", "parts", "peak_rss_mb", "tool_flipped", "tool_holes",
                  "tool_t_joints"):
            row[k] = "" if c.get(k) is None else c[k]
        row["failed_parts"] = len(c["failed_parts"])
        ok = (c["uncovered"] == 0 and c["st_flipped"] == 0 and c["holes"] == 0 and not c["problems"] and
              c["flipped"] is not None and c["flipped"] <= c["left_out"])
        row["valid"] = "yes" if ok else "no"
        notes = list(c["problems"])
        for i, n_tri, err in c["failed_parts"][:2]:
            notes.append("part %d of %d (%s input triangles) failed: %s" % (i + 1, c["parts"], n_tri, err))
        if len(c["failed_parts"]) > 2:
            notes.append("%d more failed parts" % (len(c["failed_parts"]) - 2))
        if c["tool_flipped"] is not None and c["tool_flipped"] != c["flipped"]:
            notes.append("the tool reports %s flipped" % c["tool_flipped"])
        if c["tool_t_joints"] is not None and c["t_joints"] is not None and c["tool_t_joints"] != c["t_joints"]:
            notes.append("the tool reports %s T-joints" % c["tool_t_joints"])
        if not ok and c["main_warning"]:
            w = c["main_warning"]
            if c["failed_parts"] and "has no layout" in w:  # named above; another cause of the laid-out parts
                w = _main_warning([x for x in c["warnings"] if "has no layout" not in str(x)],
                                  dict(c, failed_parts=[])) if (c["holes"] or c["flipped"]) else ""
            if w:
                notes.append("warning: " + w)
        row["message"] = "; ".join(notes)


def recheck_rows(meshes, work, csv_path):
    """The rows of csv_path for `meshes`, each finished one checked again on its layout kept in `work` (--keep):
    for a change of the checking code, without running the CLI again (seconds, date and commit stay the run's)."""
    old = {(r.get("set"), r.get("mesh")): r for r in read_csv(csv_path)}
    rows = []
    for name, set_name, path in meshes:
        row = {c: "" for c in COLUMNS}
        row.update(old.get((set_name, name)) or {"mesh": name, "set": set_name})
        out_dir = os.path.join(work, set_name + "_" + name)
        if row.get("status") == "finished" and os.path.isdir(out_dir) and name not in EXPECTED_ERRORS:
            row["triangles"] = count_triangles(path)
            _check_finished(row, out_dir, path)
            _param_summary(row, out_dir)
            row["success"] = "yes" if row["valid"] == "yes" else "no"
        rows.append(row)
    return rows


def run_mesh(name, set_name, path, cli, timeout, work, memory_limit_gb=0, keep=False):
    """Runs and checks one mesh; returns its table row (a dict with COLUMNS)."""
    row = {c: "" for c in COLUMNS}
    row.update(mesh=name, set=set_name, triangles=count_triangles(path))
    out_dir = os.path.join(work, set_name + "_" + name)
    shutil.rmtree(out_dir, ignore_errors=True)
    code, sig, seconds, cpu, stderr = run_cli(cli, path, out_dir, timeout, memory_limit_gb)
    row.update(seconds=round(seconds, 2), cpu_seconds=round(cpu, 2) if cpu is not None else "")
    row["exit"] = code if code is not None else ("signal %d" % sig if sig else "timeout")
    expected = EXPECTED_ERRORS.get(name)
    message = _first_error_line(stderr)
    if code is None and sig is None:
        row.update(status="timeout", valid="no", message="did not finish in %g s" % timeout)
    elif sig is not None:
        row.update(status="crash", valid="no", message="killed by signal %d (%s)%s" % (
            sig, signal.Signals(sig).name, (": " + message) if message else ""))
    elif code != 0:
        row.update(status={1: "internal failure", 2: "rejected", 3: "cancelled"}.get(code, "exit %d" % code),
                   valid="no", message=message)
    else:
        _check_finished(row, out_dir, path)
    _param_summary(row, out_dir)
    if expected is not None:
        want_code, want_text = expected
        row["success"] = "yes" if (code == want_code and want_text in stderr) else "no"
        note = "expected: exit %d naming '%s'" % (want_code, want_text)
        row["message"] = (row["message"] + " (" + note + ")") if row["message"] else note
    else:
        row["success"] = "yes" if row["valid"] == "yes" else "no"
    if not keep:
        shutil.rmtree(out_dir, ignore_errors=True)
    return row


# ---------------------------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------------------------

def _md_cell(v):
    s = str(v).replace("|", "\\|").replace("\n", " ")
    return s if len(s) <= 240 else s[:237] + "..."


def markdown_section(rows, meta):
    ok = sum(1 for r in rows if r["success"] == "yes")
    valid = sum(1 for r in rows if r["valid"] == "yes")
    finished = sum(1 for r in rows if r["status"] == "finished")
    n = len(rows)
    L = [BEGIN, "## Corpus", "",
         "Generated by `scripts/corpus.sh` (`scripts/corpus.py`; docs/benchmark.md, \"Corpus run\"): `tmesh layout` "
         "with default options on every `.obj` of `../shared/meshes` and `../shared/meshes/corpus`, one run each, "
         "layouts checked from the written files. Do not edit by hand.", ""]
    for k, v in meta.items():
        L.append("- %s: %s" % (k, v))
    L += ["", "**Success rate: %d of %d (%.1f%%)**; %d finished, %d valid layouts%s." % (
        ok, n, 100.0 * ok / n if n else 0.0, finished, valid,
        "".join("; %s counts as a success with its expected error" % m for m in sorted(EXPECTED_ERRORS)
                if any(r["mesh"] == m for r in rows))), ""]
    head = ["mesh", "triangles", "refined", "status", "valid", "flipped", "left out", "st flipped", "uncovered",
            "holes", "patches", "T-joints", "seconds", "message"]
    keys = ["mesh", "triangles", "refined_triangles", "status", "valid", "flipped", "left_out", "st_flipped",
            "uncovered", "holes", "patches", "t_joints", "seconds", "message"]
    L.append("| " + " | ".join(head) + " |")
    L.append("|" + "---|" * len(head))
    for r in rows:
        cells = []
        for k in keys:
            v = r.get(k, "")
            if k == "mesh":
                v = ("corpus/" if r.get("set") == "corpus" else "") + str(v)
            if k == "refined_triangles" and str(v) == str(r.get("triangles", "")):
                v = ""  # neither refined nor remeshed
            if k == "valid" and r.get("success") == "yes" and r.get("valid") != "yes":
                v = "expected error"
            cells.append(_md_cell("–" if v == "" else v))
        L.append("| " + " | ".join(cells) + " |")
    L += ["", "holes = grid cells the quad extraction dropped (the tool's `quad_dropped_cells`) + fine quads of "
          "`quads.obj` in no patch (counted by the script); refined = triangles after the midpoint subdivision of a "
          "coarse mesh or part or the remeshing of a mesh of slivers (`layout.json` \"refinement\"), which flipped and uncovered then count; flipped = "
          "triangles of `param.obj` with signed vt area <= 0 (a failed part's left out: it is uncovered); "
          "uncovered = triangles whose `layout.json` patch is -1 (or missing), and input triangles no refined "
          "triangle comes from. "
          "`benchmarks/corpus.csv` has every column, the tool's own counts and the CPU seconds.", END]
    return "\n".join(L) + "\n"


def replace_section(text, section):
    """text with the part between BEGIN and END (markers included) replaced by section, or section appended."""
    b, e = text.find(BEGIN), text.find(END)
    if b >= 0 and e > b:
        return text[:b] + section.rstrip("\n") + text[e + len(END):]
    return text.rstrip("\n") + "\n\n" + section


def read_csv(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def write_csv(path, rows):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


# ---------------------------------------------------------------------------------------------------------------

def list_meshes():
    meshes = []
    for set_name, d in MESH_DIRS:
        if not os.path.isdir(d):
            print("corpus: %s not found (%s): skipped" % (set_name, os.path.normpath(d)), file=sys.stderr)
            continue
        for fn in sorted(os.listdir(d)):
            if fn.endswith(".obj") and os.path.isfile(os.path.join(d, fn)):
                meshes.append((fn[:-4], set_name, os.path.join(d, fn)))
    return meshes


def _commit():
    try:
        h = subprocess.run(["git", "-C", REPO, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                           timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return h + (" + working tree changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return ""


def self_check():
    """Checks check_layout and replace_section on a synthetic layout (no CLI). Exits 1 on a mismatch."""
    with tempfile.TemporaryDirectory() as d:
        # 3 triangles; triangle 1 is flipped in vt and in its (s, t), triangle 2 has patch -1; 3 fine quads, quad 2 in
        # no patch
        with open(os.path.join(d, "param.obj"), "w") as f:
            f.write("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\n"
                    "f 1/1 2/2 3/3\nf 2/2 3/3 4/4\nf 2/2 4/4 3/3\n")
        with open(os.path.join(d, "quads.obj"), "w") as f:
            f.write("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\nf 1 2 3 4\nf 1 2 3 4\n")
        layout = {"stats": {"flipped_triangles": 0, "quad_dropped_cells": 2, "t_joints": 1},
                  "tmesh": {"vertices": [{"type": "tjoint"}, {"type": "regular"}]},
                  "patches": [{"quads": [0]}, {"quads": [1]}],
                  "triangles": [{"patch": 0, "st": [[0, 0], [1, 0], [0, 1]]},
                                {"patch": 1, "st": [[0, 0], [0, 1], [1, 0]]}, {"patch": -1}]}
        with open(os.path.join(d, "layout.json"), "w") as f:
            json.dump(layout, f)
        c = check_layout(d, 3)
        want = {"uncovered": 1, "flipped": 1, "st_flipped": 1, "left_out": 0, "free_quads": 1, "dropped_cells": 2, "holes": 3, "patches": 2,
                "t_joints": 1}
        bad = {k: (c[k], v) for k, v in want.items() if c[k] != v}
        c4 = check_layout(d, 4)  # one input triangle more than layout.json lists
        if c4["uncovered"] != 2 or not c4["problems"]:
            bad["missing triangle"] = (c4["uncovered"], 2)
    with tempfile.TemporaryDirectory() as d:
        # refined layout: input triangle 0 (a coarse part) refined once into 4 triangles, one flipped in vt and one
        # at patch -1; input triangle 1 (a loose part) failed: kept unrefined, vt all 0, patch -1
        inp = os.path.join(d, "input.obj")
        with open(inp, "w") as f:
            f.write("v 0 0 0\nv 2 0 0\nv 0 2 0\nv 10 0 0\nv 11 0 0\nv 10 1 0\nf 1 2 3\nf 4 5 6\n")
        verts = "v 0 0 0\nv 2 0 0\nv 0 2 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 10 0 0\nv 11 0 0\nv 10 1 0\n"
        faces = [(1, 4, 6), (4, 2, 5), (6, 5, 3), (4, 5, 6), (7, 8, 9)]
        with open(os.path.join(d, "refined.obj"), "w") as f:
            f.write("# refined\n" + verts + "".join("f %d %d %d\n" % t for t in faces))
        vt = [(0, 0), (2, 0), (0, 2), (1, 0), (1, 1), (0, 1), (0, 0), (0, 0), (0, 0)]
        with open(os.path.join(d, "param.obj"), "w") as f:
            f.write(verts + "".join("vt %g %g\n" % u for u in vt) + "f 1/1 4/4 6/6\nf 4/4 2/2 5/5\n"
                    "f 6/6 5/5 3/3\nf 4/4 5/6 6/5\nf 7/7 8/8 9/9\n")
        with open(os.path.join(d, "quads.obj"), "w") as f:
            f.write("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\nf 1 2 3 4\n")
        layout = {"stats": {"flipped_triangles": 1, "quad_dropped_cells": 0, "t_joints": 0, "parts": [
                      {"triangles": 1, "first_triangle": 0, "status": "laid out"},
                      {"triangles": 1, "first_triangle": 1, "status": "failed", "error": "parametrization: x"}]},
                  "tmesh": {"vertices": [{"type": "regular"}]},
                  "patches": [{"quads": [0]}, {"quads": [1]}],
                  "refinement": {"levels": 1, "vertices": 9, "triangles": 5, "triangle_origin": [0, 0, 0, 0, 1]},
                  "triangles": [{"patch": 0}, {"patch": 0}, {"patch": 1}, {"patch": -1}, {"patch": -1}]}
        with open(os.path.join(d, "layout.json"), "w") as f:
            json.dump(layout, f)
        c = check_layout(d, 2, inp)
        want = {"refined_triangles": 5, "refinement_levels": 1, "uncovered": 2, "flipped": 1,
                "failed_part_triangles": 1, "parts": 2, "holes": 0, "problems": []}
        bad.update({"refined " + k: (c[k], v) for k, v in want.items() if c[k] != v})
        if [p[0] for p in c["failed_parts"]] != [1]:
            bad["failed_parts"] = (c["failed_parts"], [(1, 1, "parametrization: x")])
        # triangle_origin that misses input triangle 1 (and so gives triangle 0 too much area)
        layout["refinement"]["triangle_origin"] = [0, 0, 0, 0, 0]
        layout["stats"]["parts"] = []
        with open(os.path.join(d, "layout.json"), "w") as f:
            json.dump(layout, f)
        c = check_layout(d, 2, inp)
        if c["uncovered"] != 3 or not any("no refined triangle" in p for p in c["problems"]) or \
                not any("differ in area" in p for p in c["problems"]):
            bad["origin not covering"] = (c["uncovered"], c["problems"])
        # the old expectation, one entry per input triangle, is a mismatch once refined
        layout["refinement"]["triangle_origin"] = [0, 0, 0, 0, 1]
        layout["triangles"] = layout["triangles"][:2]
        with open(os.path.join(d, "layout.json"), "w") as f:
            json.dump(layout, f)
        c = check_layout(d, 2, inp)
        if c["uncovered"] != 3 or not any("layout.json has 2 triangles" in p for p in c["problems"]):
            bad["short triangles list"] = (c["uncovered"], c["problems"])
    with tempfile.TemporaryDirectory() as d:
        # a repair's edge flip (diagonal 0-2 -> 1-3 of a quad): the two triangles' areas trade places, which is no
        # mismatch; a wrong triangle_origin (both from triangle 0) is
        inp = os.path.join(d, "input.obj")
        verts = "v 0 0 0\nv 2 0 0\nv 2 1 0\nv 0 3 0\n"
        with open(inp, "w") as f:
            f.write(verts + "f 1 2 3\nf 1 3 4\n")
        with open(os.path.join(d, "refined.obj"), "w") as f:
            f.write(verts + "f 1 2 4\nf 2 3 4\n")
        with open(os.path.join(d, "param.obj"), "w") as f:
            f.write(verts + "vt 0 0\nvt 2 0\nvt 2 1\nvt 0 3\nf 1/1 2/2 4/4\nf 2/2 3/3 4/4\n")
        with open(os.path.join(d, "quads.obj"), "w") as f:
            f.write("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
        layout = {"stats": {"quad_dropped_cells": 0}, "tmesh": {"vertices": []}, "patches": [{"quads": [0]}],
                  "refinement": {"levels": 0, "vertices": 4, "triangles": 2, "triangle_origin": [0, 1]},
                  "triangles": [{"patch": 0}, {"patch": 0}]}
        for origin, ok in (([0, 1], True), ([0, 0], False)):
            layout["refinement"]["triangle_origin"] = origin
            with open(os.path.join(d, "layout.json"), "w") as f:
                json.dump(layout, f)
            c = check_layout(d, 2, inp)
            if any("differ in area" in p for p in c["problems"]) == ok or c["flipped"] != 0:
                bad["edge flip, origin %s" % origin] = (c["problems"], c["flipped"])
    text = "# B\n\nintro\n" + BEGIN + "\nold\n" + END + "\n\n## After\n"
    t2 = replace_section(text, BEGIN + "\nnew\n" + END + "\n")
    if "old" in t2 or "new" not in t2 or "## After" not in t2 or t2.count(BEGIN) != 1:
        bad["replace_section"] = (t2, "")
    t3 = replace_section("# B\n", BEGIN + "\nx\n" + END + "\n")
    if not t3.startswith("# B\n\n" + BEGIN):
        bad["append"] = (t3, "")
    if bad:
        print("corpus self-check FAILED: " + "; ".join("%s: got %r, want %r" % (k, g, w) for k, (g, w) in bad.items()))
        return 1
    print("corpus self-check passed")
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--timeout", type=float, default=120.0, help="seconds per mesh (default 120)")
    p.add_argument("--only", default="", help="comma-separated mesh names (file names without .obj)")
    p.add_argument("--jobs", type=int, default=1, help="meshes run at the same time (default 1)")
    p.add_argument("--cli", default=os.path.join(REPO, "build", "tmesh"), help="the tmesh executable")
    p.add_argument("--no-write", action="store_true", help="print the table only; write no file")
    p.add_argument("--out", default=REPO, help="folder of BENCHMARKS.md and benchmarks/corpus.csv (default: repo)")
    p.add_argument("--keep", default="", help="keep every layout in this folder (default: a temporary one, removed)")
    p.add_argument("--memory-limit-gb", type=float, default=8.0,
                   help="address-space limit of each CLI run (prlimit --as; 0 = none; default 8)")
    p.add_argument("--commit", default="",
                   help="the commit the CLI was built from, for the report (default: this checkout's HEAD)")
    p.add_argument("--self-check", action="store_true", help="test the checking code on a synthetic layout and exit")
    p.add_argument("--recheck", action="store_true",
                   help="run no CLI: check the layouts kept in --keep DIR again and update their rows")
    args = p.parse_args(argv)
    if args.self_check:
        return self_check()
    cli = os.path.abspath(args.cli)
    if not os.access(cli, os.X_OK):
        print("corpus: the CLI %s does not exist (build it, or pass --cli)" % cli, file=sys.stderr)
        return 2
    meshes = list_meshes()
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    if only:
        unknown = set(only) - {m[0] for m in meshes}
        if unknown:
            print("corpus: unknown mesh(es): %s" % ", ".join(sorted(unknown)), file=sys.stderr)
            return 2
        meshes = [m for m in meshes if m[0] in only]
    if not meshes:
        print("corpus: no meshes found", file=sys.stderr)
        return 2

    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    commit = args.commit or _commit()
    load0 = os.getloadavg()[0]
    # Several meshes at a time share the cores: each run's library threads (the loose parts' pool, the solves beside
    # the attempt chain) get its share, unless the caller set TMESH_THREADS (docs/parametrization.md, "Both cores").
    if args.jobs > 1 and not os.environ.get("TMESH_THREADS"):
        os.environ["TMESH_THREADS"] = str(max(1, len(os.sched_getaffinity(0)) // args.jobs))
    work = os.path.abspath(args.keep) if args.keep else tempfile.mkdtemp(prefix="tmesh_corpus_")
    os.makedirs(work, exist_ok=True)
    rows = [None] * len(meshes)
    t_start = time.monotonic()
    if args.recheck:
        if not args.keep:
            print("corpus: --recheck needs --keep DIR (the layouts of the earlier run)", file=sys.stderr)
            return 2
        rows = recheck_rows(meshes, work, os.path.join(args.out, "benchmarks", "corpus.csv"))
    try:
        with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            futures = {} if args.recheck else {
                pool.submit(run_mesh, n, s, path, cli, args.timeout, work, args.memory_limit_gb, bool(args.keep)): i
                for i, (n, s, path) in enumerate(meshes)}
            for fut in concurrent.futures.as_completed(futures):
                i = futures[fut]
                r = fut.result()
                r.update(date=date, commit=commit)
                rows[i] = r
                print("%-22s %6s tris  %-16s valid=%-3s flipped=%-4s uncovered=%-5s holes=%-4s patches=%-4s "
                      "T=%-4s %7.1f s  %s" % (r["mesh"], r["triangles"], r["status"], r["valid"], r["flipped"],
                                              r["uncovered"], r["holes"], r["patches"], r["t_joints"],
                                              r["seconds"], r["message"][:100]), flush=True)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    wall = time.monotonic() - t_start

    csv_path = os.path.join(args.out, "benchmarks", "corpus.csv")
    all_rows = rows
    kept = 0
    if only and not args.no_write:  # keep the other meshes' rows of the last full run
        new = {(r["set"], r["mesh"]): r for r in rows}
        old = read_csv(csv_path)
        merged = [new.pop((r.get("set"), r.get("mesh")), None) or r for r in old]
        kept = len(merged) - (len(rows) - len(new))
        order = {(s, n): i for i, (n, s, _) in enumerate(list_meshes())}
        all_rows = sorted(merged + list(new.values()),
                          key=lambda r: order.get((r.get("set"), r.get("mesh")), len(order)))
    meta = {"Date": date + ("" if not kept else " (%d of %d rows; the other %d from earlier runs, see their date "
                                                 "in benchmarks/corpus.csv)" % (len(rows), len(all_rows), kept)),
            "Commit": commit or "–",
            "CLI": "`%s` (built %s)" % (os.path.relpath(cli, REPO), datetime.datetime.fromtimestamp(
                os.path.getmtime(cli), datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")),
            "Limits": "%g s wall clock per mesh, `nice -n 10`%s, %d at a time%s" % (
                args.timeout, ", %g GiB address space" % args.memory_limit_gb if args.memory_limit_gb else "",
                max(1, args.jobs), ", TMESH_THREADS=%s" % os.environ["TMESH_THREADS"]
                if os.environ.get("TMESH_THREADS") else ""),
            "Machine": "%d cores, load average %.2f at the start, %.2f at the end; the run took %.0f s" % (
                os.cpu_count() or 0, load0, os.getloadavg()[0], wall)}
    section = markdown_section(all_rows, meta)
    print()
    print(section)
    if args.no_write:
        return 0
    write_csv(csv_path, all_rows)
    md_path = os.path.join(args.out, "BENCHMARKS.md")
    text = open(md_path).read() if os.path.exists(md_path) else "# Benchmarks\n"
    with open(md_path + ".tmp", "w") as f:
        f.write(replace_section(text, section))
    os.replace(md_path + ".tmp", md_path)
    print("wrote %s and %s" % (md_path, csv_path))
    return 0


if __name__ == "__main__":
    sys.exit(main())
