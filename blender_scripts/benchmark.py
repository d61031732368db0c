"""Benchmark: the paper's Table 1 on our pipeline, side by side with the paper and with QuadriFlow.

    blender --background --factory-startup --python-exit-code 1 --python blender_scripts/benchmark.py -- \\
        [--meshes DIR] [--out DIR] [--repeat 3] [--scaling] [--quick] [--skip-quadriflow] [--skip-uv]

(scripts/benchmark.sh wraps this call; docs/benchmark.md explains every column.)

What it does, per OBJ file in --meshes (default: ../shared/meshes next to the repository):
  1. runs the native pipeline (every implemented stage) --repeat times, each run in a fresh /usr/bin/python3
     worker process (this same file with --worker) so that the peak RSS is that mesh's own; reports medians of the
     times and the stats under the documented keys, with the paper's Table 1 numbers and the ratio ours / paper.
     Keys the native build does not produce yet are printed as "–"; the variants unaligned / aligned with
     aspect-ratio constraint / aligned with geometric constraint run when the native Options have the switches
     (VARIANTS below), otherwise they are listed as "not implemented".
  2. runs Blender's QuadriFlow on the same mesh with the target face count = our fine quad count (or F / 2 while
     there is none) and = our patch count (when there is one), timed the same way; checks that the result changed.
     Each QuadriFlow run is its own Blender process (--quadriflow-worker) stopped after --quadriflow-timeout s.
  3. compares UV layouts for texturing: Smart UV Project, angle-based Unwrap with seams on sharp edges, and our
     "TMesh Patches" layout (packed patch rectangles, as the add-on writes it) and "TMesh Param" (the global
     parametrization) when the native result has them.
  4. with --scaling: the pipeline on 1-to-4 midpoint subdivisions of one mesh, one fresh process per size, with the
     time and peak memory of every stage.
  5. writes <out>/BENCHMARKS.md and <out>/benchmarks/results.csv (default out: the repository root).

Worker mode (internal; plain Python, no bpy):
    /usr/bin/python3 benchmark.py --worker --mesh FILE.obj --json OUT.json [--npz OUT.npz] [--subdivide K]
        [--variant NAME] [--until STAGE] [--stage-memory]
"""

import argparse
import csv
import datetime
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
NATIVE_DIR = os.path.join(REPO, "addon", "tmesh_layout")
DEFAULT_MESHES = os.path.join(os.path.dirname(REPO), "shared", "meshes")
# Blender's sys.executable may be a shim of another Python; the native module is built for the system Python 3.
WORKER_PYTHON = "/usr/bin/python3"
QUICK_MESHES = ("cube", "sphere", "fandisk")
DASH = "–"
NOT_IMPLEMENTED = "not implemented"

# ---------------------------------------------------------------------------------------------------------------
# The paper's Table 1 (Myles, Pietroni, Kovacs, Zorin 2010, Section 7), transcribed number by number.
# ---------------------------------------------------------------------------------------------------------------

# Meaning of every column (Table 1's caption and the column groups "unaligned", "sing.", "aligned with a.r.
# constraint", "aligned with geom. constraint"). Times are seconds on the authors' 2010 machine.
PAPER_COLUMNS = {
    "faces": "triangles of the input mesh",
    "N_q": "quads of the coarsest conforming quadrangulation found with mixed-integer quadrangulation "
    "(same feature field, at most 40 stiffening iterations): the conforming baseline",
    "N_s": "singularities of the cross-field",
    "time_fld": "time to smooth the cross-field (s)",
    "niter": "stiffening iterations of the parametrization",
    "time_per_iter": "average time per stiffening iteration (s)",
    "unaligned_N_Q": "unaligned: quads of the fine quadrangulation used for patch generation",
    "unaligned_N_P": "unaligned: patches of the T-mesh",
    "unaligned_N_V": "unaligned: vertices of the T-mesh",
    "unaligned_T_joints": "unaligned: T-joints of the T-mesh",
    "pairs": "singularity pairs aligned (Section 6)",
    "ar_N_Q": "aligned, aspect-ratio constraint: fine quads",
    "ar_N_P": "aligned, aspect-ratio constraint: patches",
    "ar_time_P": "aligned, aspect-ratio constraint: time to generate (optimize) the T-mesh (s)",
    "ar_N_V": "aligned, aspect-ratio constraint: T-mesh vertices",
    "ar_T_joints": "aligned, aspect-ratio constraint: T-joints",
    "geom_N_P": "aligned, geometric-error constraint: patches",
    "geom_time_P": "aligned, geometric-error constraint: time to generate (optimize) the T-mesh (s)",
    "geom_N_V": "aligned, geometric-error constraint: T-mesh vertices",
    "geom_T_joints": "aligned, geometric-error constraint: T-joints",
}

# fmt: off
PAPER_TABLE1 = {
    "holes3": {"faces": 11776, "N_q": 154, "N_s": 16, "time_fld": 25.1, "niter": 1, "time_per_iter": 0.590, "unaligned_N_Q": 15943, "unaligned_N_P": 47, "unaligned_N_V": 69, "unaligned_T_joints": 52, "pairs": 29, "ar_N_Q": 13211, "ar_N_P": 20, "ar_time_P": 0.173, "ar_N_V": 16, "ar_T_joints": 0, "geom_N_P": 232, "geom_time_P": 53.5, "geom_N_V": 401, "geom_T_joints": 346},
    "sculpt": {"faces": 7342, "N_q": 1255, "N_s": 16, "time_fld": 9.00, "niter": 2, "time_per_iter": 0.295, "unaligned_N_Q": 11553, "unaligned_N_P": 65, "unaligned_N_V": 106, "unaligned_T_joints": 82, "pairs": 24, "ar_N_Q": 10792, "ar_N_P": 38, "ar_time_P": 0.725, "ar_N_V": 58, "ar_T_joints": 36, "geom_N_P": 104, "geom_time_P": 12.9, "geom_N_V": 146, "geom_T_joints": 88},
    "joint": {"faces": 8766, "N_q": 776, "N_s": 23, "time_fld": 8.85, "niter": 2, "time_per_iter": 0.629, "unaligned_N_Q": 13715, "unaligned_N_P": 51, "unaligned_N_V": 70, "unaligned_T_joints": 42, "pairs": 23, "ar_N_Q": 13440, "ar_N_P": 45, "ar_time_P": 0.701, "ar_N_V": 59, "ar_T_joints": 32, "geom_N_P": 68, "geom_time_P": 9.17, "geom_N_V": 100, "geom_T_joints": 68},
    "fandisk": {"faces": 14454, "N_q": 4185, "N_s": 32, "time_fld": 27.1, "niter": 8, "time_per_iter": 1.02, "unaligned_N_Q": 54421, "unaligned_N_P": 63, "unaligned_N_V": 93, "unaligned_T_joints": 56, "pairs": 6, "ar_N_Q": 51897, "ar_N_P": 50, "ar_time_P": 1.31, "ar_N_V": 71, "ar_T_joints": 38, "geom_N_P": 153, "geom_time_P": 15.3, "geom_N_V": 193, "geom_T_joints": 76},
    "casting": {"faces": 36828, "N_q": 47845, "N_s": 98, "time_fld": 250, "niter": 7, "time_per_iter": 12.1, "unaligned_N_Q": 756338, "unaligned_N_P": 272, "unaligned_N_V": 403, "unaligned_T_joints": 294, "pairs": 51, "ar_N_Q": 745319, "ar_N_P": 233, "ar_time_P": 70.7, "ar_N_V": 326, "ar_T_joints": 218, "geom_N_P": 297, "geom_time_P": 114, "geom_N_V": 429, "geom_T_joints": 296},
    "screw": {"faces": 9596, "N_q": 1034, "N_s": 10, "time_fld": 10.8, "niter": 4, "time_per_iter": 1.36, "unaligned_N_Q": 13384, "unaligned_N_P": 40, "unaligned_N_V": 74, "unaligned_T_joints": 60, "pairs": 4, "ar_N_Q": 14353, "ar_N_P": 18, "ar_time_P": 6.72, "ar_N_V": 30, "ar_T_joints": 20, "geom_N_P": 182, "geom_time_P": 15.4, "geom_N_V": 235, "geom_T_joints": 102},
    "rockerarm": {"faces": 20088, "N_q": 1076, "N_s": 24, "time_fld": 49.7, "niter": 4, "time_per_iter": 1.50, "unaligned_N_Q": 16311, "unaligned_N_P": 87, "unaligned_N_V": 141, "unaligned_T_joints": 108, "pairs": 24, "ar_N_Q": 16129, "ar_N_P": 54, "ar_time_P": 1.58, "ar_N_V": 79, "ar_T_joints": 50, "geom_N_P": 195, "geom_time_P": 73.3, "geom_N_V": 276, "geom_T_joints": 162},
    "screwdriver": {"faces": 54300, "N_q": 906, "N_s": 20, "time_fld": 352, "niter": 11, "time_per_iter": 12.94, "unaligned_N_Q": 5445, "unaligned_N_P": 55, "unaligned_N_V": 94, "unaligned_T_joints": 74, "pairs": 18, "ar_N_Q": 5306, "ar_N_P": 40, "ar_time_P": 1.59, "ar_N_V": 62, "ar_T_joints": 40, "geom_N_P": 118, "geom_time_P": 41.5, "geom_N_V": 165, "geom_T_joints": 90},
    "maxplanck": {"faces": 50790, "N_q": 2198, "N_s": 15, "time_fld": 555, "niter": 9, "time_per_iter": 1.82, "unaligned_N_Q": 36725, "unaligned_N_P": 57, "unaligned_N_V": 96, "unaligned_T_joints": 72, "pairs": 12, "ar_N_Q": 36725, "ar_N_P": 50, "ar_time_P": 2.92, "ar_N_V": 84, "ar_T_joints": 60, "geom_N_P": 671, "geom_time_P": 232, "geom_N_V": 1224, "geom_T_joints": 1086},
    "bojito": {"faces": 82332, "N_q": 1837, "N_s": 72, "time_fld": 960, "niter": 6, "time_per_iter": 3.02, "unaligned_N_Q": 32974, "unaligned_N_P": 351, "unaligned_N_V": 523, "unaligned_T_joints": 360, "pairs": 94, "ar_N_Q": 31987, "ar_N_P": 165, "ar_time_P": 8.98, "ar_N_V": 230, "ar_T_joints": 146, "geom_N_P": 403, "geom_time_P": 76.7, "geom_N_V": 554, "geom_T_joints": 318},
    "fertility": {"faces": 27954, "N_q": 914, "N_s": 43, "time_fld": 152, "niter": 8, "time_per_iter": 1.05, "unaligned_N_Q": 14211, "unaligned_N_P": 172, "unaligned_N_V": 265, "unaligned_T_joints": 194, "pairs": 39, "ar_N_Q": 14211, "ar_N_P": 146, "ar_time_P": 1.31, "ar_N_V": 247, "ar_T_joints": 188, "geom_N_P": 420, "geom_time_P": 67.5, "geom_N_V": 581, "geom_T_joints": 334},
    "elephant": {"faces": 49918, "N_q": 6395, "N_s": 96, "time_fld": 468, "niter": 31, "time_per_iter": 5.48, "unaligned_N_Q": 59342, "unaligned_N_P": 396, "unaligned_N_V": 635, "unaligned_T_joints": 486, "pairs": 44, "ar_N_Q": 57762, "ar_N_P": 281, "ar_time_P": 4.44, "ar_N_V": 449, "ar_T_joints": 344, "geom_N_P": 366, "geom_time_P": 42.6, "geom_N_V": 587, "geom_T_joints": 450},
}
# fmt: on
# "bojito" is the paper's spelling of the botijo model. Not in shared/meshes: screw, screwdriver, maxplanck, bojito,
# fertility, elephant. Our joint.obj has 41808 triangles (paper: 8766) and casting.obj 36852 (paper: 36828).

# Relative T-spline fit errors L2 / Linf quoted in Section 7 ("Fitting T-splines", geometric error 0.02 of the
# model diameter), as fractions.
PAPER_FIT = {"joint": (0.0008, 0.02), "sculpt": (0.001, 0.02), "botijo": (0.001, 0.01), "fertility": (0.0006, 0.005)}

# ---------------------------------------------------------------------------------------------------------------
# Our columns: (column id, header, how to read it from the merged run record, paper column for the main table).
# ---------------------------------------------------------------------------------------------------------------

# Variants of Table 1. Each is a list of alternative option sets (dotted attribute paths on _native.Options); the
# first set whose every path exists in this native build is used; if none exists the variant is "not implemented".
# Update these when the alignment / optimization stages land with their final option names.
VARIANTS = {
    # Each variant sets the alignment (Section 6) and the geometric error bound explicitly, so it does not depend on
    # the defaults of the build; alternatives are tried in order (older builds had no alignment switch).
    "unaligned": [
        {"align.enabled": False, "optimize.max_error": 0.0},
    ],
    "unaligned_geom": [
        {"align.enabled": False, "optimize.max_error": 0.002},
        {"optimize.max_error": 0.002},
    ],
    "aligned_ar": [
        {"align.enabled": True, "optimize.max_error": 0.0},
    ],
    "aligned_geom": [
        {"align.enabled": True, "optimize.max_error": 0.002},
    ],
    # Table 1's own aspect bound ("maximal patch sizes ... while maintaining aspect ratio constraint 2.5"); our default
    # is 4. The side-by-side table uses the aligned one.
    "unaligned_ar25": [
        {"align.enabled": False, "optimize.max_error": 0.0, "optimize.max_aspect": 2.5},
    ],
    "aligned_ar25": [
        {"align.enabled": True, "optimize.max_error": 0.0, "optimize.max_aspect": 2.5},
    ],
    # The fit at the patch count of the paper's fits (Table 1, geometric-constraint column; Section 7): the models of
    # PAPER_FIT only, the count asked for with optimize.target_patches (PAPER_PATCHES: that model's geom_N_P).
    "fit_paper_patches": [
        {"align.enabled": True, "optimize.max_error": 0.0, "optimize.target_patches": "PAPER_PATCHES"},
    ],
}
# The variant value replaced by the mesh's patch count of Table 1's geometric-constraint column.
PAPER_PATCHES = "PAPER_PATCHES"
VARIANT_TITLES = {
    "unaligned": "unaligned",
    "unaligned_geom": "unaligned with geometric constraint (patch error <= 0.002 of the diagonal)",
    "aligned_ar": "aligned with aspect-ratio constraint",
    "aligned_geom": "aligned with geometric constraint (patch error <= 0.002 of the diagonal)",
    "unaligned_ar25": "unaligned, at the paper's aspect bound 2.5",
    "aligned_ar25": "aligned with aspect-ratio constraint, at the paper's aspect bound 2.5",
    "fit_paper_patches": "aligned, Target Patches = the paper's patch count of its fits (geometric-constraint N_P)",
}
# Paper columns compared with each variant (ours key -> paper key).
VARIANT_PAPER = {
    "unaligned": {"fine_quads": "unaligned_N_Q", "patches": "unaligned_N_P", "tmesh_vertices": "unaligned_N_V",
                  "t_joints": "unaligned_T_joints"},
    # The paper has no unaligned run with the geometric bound: its aligned one is the nearest (Table 1, last group).
    "unaligned_geom": {"patches": "geom_N_P", "tmesh_time": "geom_time_P", "tmesh_vertices": "geom_N_V",
                       "t_joints": "geom_T_joints", "fit_l2": None, "fit_linf": None},
    "aligned_ar": {"fine_quads": "ar_N_Q", "patches": "ar_N_P", "tmesh_time": "ar_time_P", "tmesh_vertices": "ar_N_V",
                   "t_joints": "ar_T_joints", "aligned_pairs": "pairs"},
    "aligned_geom": {"patches": "geom_N_P", "tmesh_time": "geom_time_P", "tmesh_vertices": "geom_N_V",
                     "t_joints": "geom_T_joints", "aligned_pairs": "pairs"},
}
VARIANT_PAPER["unaligned_ar25"] = VARIANT_PAPER["unaligned"]
VARIANT_PAPER["fit_paper_patches"] = {"patches": "geom_N_P", "tmesh_vertices": "geom_N_V", "t_joints": "geom_T_joints"}
VARIANT_PAPER["aligned_ar25"] = VARIANT_PAPER["aligned_ar"]
# The run the side-by-side table compares with the paper: Table 1's aspect bound, alignment on.
PAPER_RUN = "aligned_ar25"

STAGE_ORDER = ("info", "field", "param", "align", "tmesh", "optimize", "fit")


# ---------------------------------------------------------------------------------------------------------------
# Mesh helpers (numpy only; used by the worker and by the Blender side)
# ---------------------------------------------------------------------------------------------------------------


def read_obj(path):
    """Reads `v` and `f` lines of an OBJ; polygons are fan-triangulated. Returns (#V x 3 float64, #F x 3 int32)."""
    verts = []
    faces = []
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("v "):
                verts.append(line[2:])
            elif line.startswith("f "):
                faces.append(line[2:].split())
    V = np.array(" ".join(verts).split(), dtype=np.float64).reshape(-1, 3) if verts else np.zeros((0, 3))
    nv = V.shape[0]
    tris = []
    if faces and all(len(t) == 3 for t in faces):
        idx = np.array([int(tok.split("/")[0]) for t in faces for tok in t], dtype=np.int64).reshape(-1, 3)
    else:
        for t in faces:
            ids = [int(tok.split("/")[0]) for tok in t]
            for k in range(1, len(ids) - 1):
                tris.append((ids[0], ids[k], ids[k + 1]))
        idx = np.array(tris, dtype=np.int64).reshape(-1, 3)
    idx = np.where(idx < 0, nv + idx, idx - 1)  # 1-based, negative = relative
    return V, idx.astype(np.int32)


def subdivide(V, F):
    """One 1-to-4 midpoint subdivision (every triangle into four; new vertices at edge midpoints)."""
    nv = V.shape[0]
    t = F.shape[0]
    a, b, c = F[:, 0].astype(np.int64), F[:, 1].astype(np.int64), F[:, 2].astype(np.int64)
    ends = np.concatenate([np.stack([a, b], 1), np.stack([b, c], 1), np.stack([c, a], 1)])
    lo, hi = ends.min(1), ends.max(1)
    keys, inverse = np.unique(lo * nv + hi, return_inverse=True)
    mids = 0.5 * (V[keys // nv] + V[keys % nv])
    m = (nv + inverse).reshape(3, t)
    mab, mbc, mca = m[0], m[1], m[2]
    F2 = np.concatenate(
        [np.stack([a, mab, mca], 1), np.stack([mab, b, mbc], 1), np.stack([mca, mbc, c], 1), np.stack([mab, mbc, mca], 1)]
    )
    return np.concatenate([V, mids]), F2.astype(np.int32)


def bounding_diagonal(V):
    return float(np.linalg.norm(V.max(0) - V.min(0))) if V.shape[0] else 0.0


# ---------------------------------------------------------------------------------------------------------------
# Options and variants (work on any _native.Options: attribute paths are probed, never assumed)
# ---------------------------------------------------------------------------------------------------------------


def _resolve(opts, path):
    obj = opts
    parts = path.split(".")
    for p in parts[:-1]:
        if not hasattr(obj, p):
            return None, None
        obj = getattr(obj, p)
    return (obj, parts[-1]) if hasattr(obj, parts[-1]) else (None, None)


def variant_settings(opts, name):
    """The option set used for variant `name` in this build, or None if the build has none of the alternatives."""
    for alternative in VARIANTS[name]:
        if all(_resolve(opts, path)[0] is not None for path in alternative):
            return alternative
    return None


def apply_settings(opts, settings, mesh_name=""):
    """Sets the option paths; PAPER_PATCHES stands for the mesh's geom_N_P of Table 1."""
    for path, value in settings.items():
        if value == PAPER_PATCHES:
            value = PAPER_TABLE1[mesh_name]["geom_N_P"]
        obj, attr = _resolve(opts, path)
        setattr(obj, attr, value)


def option_tree(opts, prefix="", depth=0):
    """{dotted path: value} of the plain-valued attributes of an Options object (for the report)."""
    out = {}
    for name in dir(opts):
        if name.startswith("_"):
            continue
        try:
            value = getattr(opts, name)
        except Exception:  # a property that cannot be read on a default object
            continue
        if callable(value):
            continue
        path = prefix + name
        if isinstance(value, (bool, int, float, str)):
            out[path] = value
        elif depth < 3:
            out.update(option_tree(value, path + ".", depth + 1))
    return out


# ---------------------------------------------------------------------------------------------------------------
# Worker (runs in a fresh /usr/bin/python3 process: one pipeline run, its time and its peak memory)
# ---------------------------------------------------------------------------------------------------------------


def _proc_status_kib(field):
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def _reset_peak_rss():
    """Resets VmHWM (Linux >= 4.0: writing 5 to clear_refs); returns False if not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _cpu_seconds():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def worker_main(argv):
    p = argparse.ArgumentParser(prog="benchmark.py --worker")
    p.add_argument("--worker", action="store_true")
    p.add_argument("--mesh", required=True)
    p.add_argument("--json", required=True)
    p.add_argument("--npz", default="")
    p.add_argument("--subdivide", type=int, default=0)
    p.add_argument("--variant", default="")
    p.add_argument("--until", default="")
    p.add_argument("--stage-memory", action="store_true", help="per-stage peak RSS through the progress callback")
    p.add_argument("--native-dir", default=NATIVE_DIR, help="folder holding the _native module")
    args = p.parse_args(argv)
    out = {"mesh": args.mesh, "variant": args.variant, "until": args.until}
    try:
        sys.path.insert(0, args.native_dir)
        import _native  # noqa: E402

        V, F = read_obj(args.mesh)
        for _ in range(args.subdivide):
            V, F = subdivide(V, F)
        out["input_triangles"] = int(F.shape[0])
        out["input_vertices"] = int(V.shape[0])
        opts = _native.Options()
        opts.until = args.until
        if args.variant:
            settings = variant_settings(opts, args.variant)
            if settings is None:
                raise RuntimeError("variant %s is not implemented by this native build" % args.variant)
            mesh_name = os.path.splitext(os.path.basename(args.mesh))[0]
            apply_settings(opts, settings, mesh_name)
            out["variant_settings"] = {k: (PAPER_TABLE1[mesh_name]["geom_N_P"] if v == PAPER_PATCHES else v)
                                       for k, v in settings.items()}
        import gc

        gc.collect()
        # Resident memory before the run (Python, numpy, the module, the mesh arrays); the peak is then measured
        # from here (VmHWM reset), so the OBJ parsing does not count.
        out["baseline_rss_mb"] = (_proc_status_kib("VmRSS") or 0) / 1024.0
        can_reset = _reset_peak_rss()
        out["peak_method"] = "VmHWM reset before the run" if can_reset else "VmHWM since process start"
        progress = None
        stage_peaks = []  # [progress stage name, peak RSS MiB during it, seconds]
        if args.stage_memory:
            out["stage_memory_method"] = "VmHWM reset per stage" if can_reset else "cumulative VmHWM"
            current = {"stage": None, "t": time.perf_counter()}

            def progress(stage, fraction):
                if stage != current["stage"]:
                    now = time.perf_counter()
                    if current["stage"] is not None:
                        stage_peaks.append([current["stage"], (_proc_status_kib("VmHWM") or 0) / 1024.0,
                                            now - current["t"]])
                        if can_reset:
                            _reset_peak_rss()
                    current["stage"] = stage
                    current["t"] = now
                return True

        cpu0 = _cpu_seconds()
        t0 = time.perf_counter()
        res = _native.run(np.ascontiguousarray(V), np.ascontiguousarray(F), options=opts, progress=progress)
        wall = time.perf_counter() - t0
        cpu = _cpu_seconds() - cpu0
        if args.stage_memory and current["stage"] is not None:
            stage_peaks.append([current["stage"], (_proc_status_kib("VmHWM") or 0) / 1024.0,
                                time.perf_counter() - current["t"]])
        out["stats"] = res.stats
        out["stages"] = list(res.stages)
        out["warnings"] = list(res.warnings)
        out["wall_seconds"] = wall
        out["cpu_seconds"] = cpu
        # VmHWM, not ru_maxrss: Linux carries the parent's peak RSS across fork + exec into ru_maxrss (the stats key
        # peak_rss_mb of the native module uses getrusage, so under Blender it reports Blender's peak).
        out["peak_rss_mb"] = (_proc_status_kib("VmHWM") or 0) / 1024.0
        if stage_peaks:
            out["stage_peaks"] = stage_peaks
            out["peak_rss_mb"] = max([out["peak_rss_mb"]] + [s[1] for s in stage_peaks])
        out["options"] = option_tree(opts)
        if args.npz:
            arrays = {}
            for name in ("corner_patch_uv", "triangle_patch", "patch_sizes", "corner_uv"):
                value = getattr(res, name, None)
                if value is not None:
                    arrays[name] = np.asarray(value)
            if arrays:
                np.savez(args.npz, **arrays)
                out["arrays"] = sorted(arrays)
    except BaseException as e:  # reported to the parent, which prints it in the table
        out["error"] = "%s: %s" % (type(e).__name__, str(e).strip().splitlines()[0] if str(e).strip() else "")
    with open(args.json, "w") as f:
        json.dump(out, f)
    return 0


# Folder of the private copy of the native module used by every run (set by snapshot_native).
_NATIVE_SNAPSHOT = {"dir": NATIVE_DIR}


def snapshot_native(tmpdir, attempts=30, wait=20.0):
    """Copies the built module into tmpdir and imports the copy: every run of one benchmark then uses the same
    build even if another build rewrites addon/tmesh_layout meanwhile. Waits while the file is being written."""
    import glob
    import importlib
    import shutil

    dest = os.path.join(tmpdir, "native")
    os.makedirs(dest, exist_ok=True)
    last = None
    for attempt in range(attempts):
        files = sorted(glob.glob(os.path.join(NATIVE_DIR, "_native*.so")))
        if files:
            for f in os.listdir(dest):
                os.remove(os.path.join(dest, f))
            target = os.path.join(dest, os.path.basename(files[0]))
            shutil.copy2(files[0], target)
            probe = subprocess.run([WORKER_PYTHON, "-c", "import sys; sys.path.insert(0, %r); import _native" % dest],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            if probe.returncode == 0:
                _NATIVE_SNAPSHOT["dir"] = dest
                _NATIVE_SNAPSHOT["built"] = datetime.datetime.fromtimestamp(
                    os.path.getmtime(files[0]), datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
                sys.path.insert(0, dest)
                return importlib.import_module("_native")
            last = probe.stderr.decode(errors="replace").strip().splitlines()[-1:]
        else:
            last = ["no _native*.so in %s (build it: scripts/setup.sh)" % NATIVE_DIR]
        log("native module not importable yet (%s); retrying in %.0f s" % (" ".join(last), wait))
        time.sleep(wait)
    raise SystemExit("cannot import the native module: %s" % " ".join(last or []))


def run_worker(mesh, tmpdir, tag, timeout, subdivide_levels=0, variant="", until="", npz=False, stage_memory=False):
    """Runs one worker process; returns its record (with "error" on failure)."""
    json_path = os.path.join(tmpdir, tag + ".json")
    npz_path = os.path.join(tmpdir, tag + ".npz") if npz else ""
    cmd = [WORKER_PYTHON, os.path.abspath(__file__), "--worker", "--mesh", mesh, "--json", json_path,
           "--native-dir", _NATIVE_SNAPSHOT["dir"]]
    if npz_path:
        cmd += ["--npz", npz_path]
    if subdivide_levels:
        cmd += ["--subdivide", str(subdivide_levels)]
    if variant:
        cmd += ["--variant", variant]
    if until:
        cmd += ["--until", until]
    if stage_memory:
        cmd.append("--stage-memory")
    limit = int(_NATIVE_SNAPSHOT.get("memory_limit_gb", 0) * 1024 ** 3)

    def limit_memory():  # in the child: a runaway allocation fails with bad_alloc instead of starving the machine
        if limit > 0:
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=timeout,
                              preexec_fn=limit_memory)
    except subprocess.TimeoutExpired:
        return {"error": "timeout after %d s" % timeout}
    elapsed = time.perf_counter() - t0
    if not os.path.exists(json_path):
        if proc.returncode < 0:
            import signal

            try:
                sig = signal.Signals(-proc.returncode).name
            except ValueError:
                sig = str(-proc.returncode)
            tail = [l for l in proc.stderr.decode(errors="replace").strip().splitlines() if l.strip()][-1:]
            return {"error": "native crash: worker killed by %s%s" % (sig, (" (%s)" % tail[0][:200]) if tail else "")}
        tail = proc.stderr.decode(errors="replace").strip().splitlines()[-1:] if proc.stderr else []
        return {"error": "worker exited with %d %s" % (proc.returncode, " ".join(tail))}
    with open(json_path) as f:
        rec = json.load(f)
    rec["process_seconds"] = elapsed
    if npz_path and os.path.exists(npz_path):
        rec["npz"] = npz_path
    return rec


# ---------------------------------------------------------------------------------------------------------------
# Reading a run record
# ---------------------------------------------------------------------------------------------------------------


def _num(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _median(values):
    values = [v for v in values if _num(v)]
    return statistics.median(values) if values else None


def merge_runs(runs):
    """Merges the records of repeated runs: medians of every numeric stat and time, counts checked for equality."""
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return {"error": runs[0].get("error", "no run") if runs else "no run", "runs": 0}
    merged = {"runs": len(ok), "stages": ok[0]["stages"], "warnings": ok[0].get("warnings", []),
              "input_triangles": ok[0].get("input_triangles"), "options": ok[0].get("options", {})}
    stats = {}
    varying = []
    for key, value in ok[0]["stats"].items():
        if key == "seconds" and isinstance(value, dict):
            stats["seconds"] = {k: _median([r["stats"].get("seconds", {}).get(k) for r in ok]) for k in value}
        elif _num(value):
            vals = [r["stats"].get(key) for r in ok]
            stats[key] = _median(vals)
            if isinstance(value, int) and len(set(v for v in vals if _num(v))) > 1:
                varying.append("%s %s" % (key, "/".join(str(v) for v in vals)))
        elif isinstance(value, list) and value and all(_num(v) for v in value):
            # e.g. seconds per iteration: element-wise median when the lengths agree
            lists = [r["stats"].get(key) for r in ok]
            if all(isinstance(l, list) and len(l) == len(value) for l in lists):
                stats[key] = [statistics.median(col) for col in zip(*lists)]
            else:
                stats[key] = value
        else:
            stats[key] = value
    merged["stats"] = stats
    merged["varying"] = varying
    for key in ("wall_seconds", "cpu_seconds", "process_seconds"):
        merged[key] = _median([r.get(key) for r in ok])
    merged["peak_rss_mb"] = max(r.get("peak_rss_mb", 0) for r in ok)
    merged["baseline_rss_mb"] = _median([r.get("baseline_rss_mb") for r in ok])
    merged["npz"] = next((r["npz"] for r in ok if r.get("npz")), None)
    if any("error" in r for r in runs):
        merged["partial_errors"] = [r["error"] for r in runs if "error" in r]
    return merged


def seconds_of(rec, stage):
    sec = rec.get("stats", {}).get("seconds", {})
    return sec.get(stage) if isinstance(sec, dict) else None


def tmesh_time(rec):
    parts = [seconds_of(rec, s) for s in ("tmesh", "optimize")]
    parts = [p for p in parts if _num(p)]
    return sum(parts) if parts else None


def time_per_iteration(rec):
    """(value, derived): seconds per stiffening iteration from the stats, or param time / iterations."""
    st = rec.get("stats", {})
    for key in ("seconds_per_iteration", "iteration_seconds", "stiffening_seconds"):
        v = st.get(key)
        if _num(v):
            return v, False
        if isinstance(v, list) and v and all(_num(x) for x in v):
            return sum(v) / len(v), False
    n = st.get("stiffening_iterations")
    p = seconds_of(rec, "param")
    if _num(n) and n > 0 and _num(p):
        return p / n, True
    return None, False


# Ours: column id -> (header, getter). Getter returns a number, None (key absent: "–") or a string.
def _stat(key):
    return lambda rec: rec.get("stats", {}).get(key)


OUR_COLUMNS = [
    ("faces", "faces", _stat("triangles")),
    ("singularities", "N_s", _stat("singularities")),
    ("field_time", "field s", lambda r: seconds_of(r, "field")),
    ("stiffening_iterations", "niter", _stat("stiffening_iterations")),
    ("time_per_iteration", "s/iter", lambda r: time_per_iteration(r)[0]),
    ("fine_quads", "N_Q", _stat("fine_quads")),
    ("patches", "N_P", _stat("patches")),
    ("tmesh_vertices", "N_V", _stat("tmesh_vertices")),
    ("t_joints", "T-joints", _stat("t_joints")),
    ("aligned_pairs", "pairs", _stat("aligned_pairs")),
    ("tmesh_time", "T-mesh s", tmesh_time),
    ("flipped_triangles", "flipped", _stat("flipped_triangles")),
    ("fit_l2", "fit L2", _stat("fit_l2")),
    ("fit_linf", "fit Linf", _stat("fit_linf")),
    ("total_time", "total s", lambda r: seconds_of(r, "total")),
    ("cpu_time", "CPU s", lambda r: r.get("cpu_seconds")),
    ("peak_rss_mb", "peak RSS MiB", lambda r: r.get("peak_rss_mb")),
]
# Main comparison with the paper: our column id -> paper column (N_Q..T-joints use the paper variant matching ours).
PAPER_COMPARE = [
    ("faces", "faces"),
    ("singularities", "N_s"),
    ("field_time", "time_fld"),
    ("stiffening_iterations", "niter"),
    ("time_per_iteration", "time_per_iter"),
    ("fine_quads", "{v}_N_Q"),
    ("patches", "{v}_N_P"),
    ("tmesh_vertices", "{v}_N_V"),
    ("t_joints", "{v}_T_joints"),
    ("aligned_pairs", "pairs"),
    ("tmesh_time", "ar_time_P"),
]


def column_value(rec, col_id):
    for cid, _, getter in OUR_COLUMNS:
        if cid == col_id:
            return getter(rec)
    return None


# ---------------------------------------------------------------------------------------------------------------
# Formatting
# ---------------------------------------------------------------------------------------------------------------


def fmt(v, digits=3):
    if v is None:
        return DASH
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int) or (isinstance(v, float) and v.is_integer() and abs(v) >= 1 and abs(v) < 1e15):
        return str(int(v))
    if v == 0:
        return "0"
    if abs(v) >= 1000:
        return "%.0f" % v
    return "%.*g" % (digits, v)


def fmt2(v):
    return DASH if v is None else "%.2f" % v


def fmt_ratio(ours, paper):
    if not _num(ours) or not _num(paper) or paper == 0:
        return DASH
    r = ours / paper
    return "%.2f" % r if abs(r) >= 0.1 else "%.2g" % r


def md_table(headers, rows):
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for r in rows:
        out.append("| " + " | ".join(str(c).replace("|", "/") for c in r) + " |")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------------------------
# Blender side: mesh objects, QuadriFlow, UV unwrapping
# ---------------------------------------------------------------------------------------------------------------


def build_object(bpy, name, V, F):
    me = bpy.data.meshes.new(name)
    me.vertices.add(V.shape[0])
    me.vertices.foreach_set("co", V.astype(np.float32).ravel())
    me.loops.add(F.size)
    me.loops.foreach_set("vertex_index", F.astype(np.int32).ravel())
    me.polygons.add(F.shape[0])
    me.polygons.foreach_set("loop_start", np.arange(0, F.size, 3, dtype=np.int32))
    me.polygons.foreach_set("loop_total", np.full(F.shape[0], 3, dtype=np.int32))
    me.update(calc_edges=True)
    me.validate(verbose=False)
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def copy_object(bpy, obj, name):
    c = obj.copy()
    c.data = obj.data.copy()
    c.name = name
    bpy.context.scene.collection.objects.link(c)
    return c


def make_active(bpy, obj):
    if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)


def remove_object(bpy, obj):
    me = obj.data
    bpy.data.objects.remove(obj, do_unlink=True)
    if me is not None and me.users == 0:
        bpy.data.meshes.remove(me)


def quadriflow_once(bpy, base, target, sharp):
    """One QuadriFlow remesh of a copy of `base` in this Blender process; returns a record of that run."""
    n_in = len(base.data.polygons)
    c = copy_object(bpy, base, base.name + "_qf")
    make_active(bpy, c)
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    status = bpy.ops.object.quadriflow_remesh(
        target_faces=int(target), seed=0, use_preserve_sharp=sharp, use_preserve_boundary=True
    )
    seconds = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    me = c.data
    nf = len(me.polygons)
    sizes = np.empty(nf, dtype=np.int32)
    me.polygons.foreach_get("loop_total", sizes)
    rec = {"seconds": seconds, "cpu_seconds": cpu, "faces": nf, "vertices": len(me.vertices),
           "changed": "FINISHED" in status and (nf != n_in or bool(np.all(sizes == 4))),
           "all_quads": bool(nf and np.all(sizes == 4))}
    remove_object(bpy, c)
    return rec


def quadriflow_worker_main(bpy, argv):
    """Internal: one QuadriFlow run in its own Blender process (the parent applies a timeout: QuadriFlow can hang,
    e.g. fandisk at 5468 target faces ran 15 minutes without finishing). Writes the record to --json."""
    p = argparse.ArgumentParser(prog="benchmark.py --quadriflow-worker")
    p.add_argument("--quadriflow-worker", action="store_true")
    p.add_argument("--mesh", required=True)
    p.add_argument("--target", type=int, required=True)
    p.add_argument("--sharp", type=int, default=1)
    p.add_argument("--json", required=True)
    args = p.parse_args(argv)
    out = {}
    try:
        bpy.ops.wm.read_homefile(use_empty=True)
        V, F = read_obj(args.mesh)
        base = build_object(bpy, os.path.splitext(os.path.basename(args.mesh))[0], V, F)
        out = quadriflow_once(bpy, base, args.target, bool(args.sharp))
    except BaseException as e:
        out["error"] = "%s: %s" % (type(e).__name__, str(e).strip().splitlines()[0] if str(e).strip() else "")
    with open(args.json, "w") as f:
        json.dump(out, f)


def run_quadriflow(bpy, mesh, tmpdir, target, repeat, sharp, timeout):
    """Median wall/CPU time of QuadriFlow on `mesh`, each run in a fresh Blender process (same Blender, same
    operator and arguments, timed around the operator call only) so that a run that hangs is stopped after
    `timeout` seconds instead of stopping the benchmark. Returns a record ("error" when no run finished)."""
    runs = []
    for i in range(repeat):
        json_path = os.path.join(tmpdir, "qf_%s_%d_%d.json" % (os.path.splitext(os.path.basename(mesh))[0],
                                                              target, i))
        cmd = [bpy.app.binary_path, "--background", "--factory-startup", "--python-exit-code", "1",
               "--python", os.path.abspath(__file__), "--", "--quadriflow-worker", "--mesh", mesh,
               "--target", str(int(target)), "--sharp", "1" if sharp else "0", "--json", json_path]
        try:
            subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"target": int(target), "error": "did not finish in %d s (run %d; stopped)" % (timeout, i + 1)}
        if not os.path.exists(json_path):
            return {"target": int(target), "error": "Blender worker wrote no result (run %d)" % (i + 1)}
        with open(json_path) as f:
            rec = json.load(f)
        if "error" in rec:
            return {"target": int(target), "error": rec["error"]}
        runs.append(rec)
    return {
        "target": int(target),
        "seconds": statistics.median(r["seconds"] for r in runs),
        "cpu_seconds": statistics.median(r["cpu_seconds"] for r in runs),
        "faces": int(statistics.median(r["faces"] for r in runs)),
        "vertices": int(statistics.median(r["vertices"] for r in runs)),
        "changed": all(r["changed"] for r in runs),
        "all_quads": all(r["all_quads"] for r in runs),
        "runs": repeat,
        "process": "one Blender process per run, timeout %d s" % timeout,
    }


def corner_uvs_of(obj):
    me = obj.data
    uv = np.empty(len(me.loops) * 2, dtype=np.float32)
    me.uv_layers.active.data.foreach_get("uv", uv)
    return uv.reshape(-1, 2).astype(np.float64)


def blender_smart_uv(bpy, base, angle_degrees=66.0):
    c = copy_object(bpy, base, base.name + "_smart")
    make_active(bpy, c)
    if not c.data.uv_layers:
        c.data.uv_layers.new(name="UVMap")
    t0 = time.perf_counter()
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(angle_limit=math.radians(angle_degrees), island_margin=0.0)
    bpy.ops.object.mode_set(mode="OBJECT")
    dt = time.perf_counter() - t0
    uv = corner_uvs_of(c)
    remove_object(bpy, c)
    return uv, dt


def blender_angle_based(bpy, base, sharp_degrees):
    c = copy_object(bpy, base, base.name + "_unwrap")
    make_active(bpy, c)
    if not c.data.uv_layers:
        c.data.uv_layers.new(name="UVMap")
    t0 = time.perf_counter()
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_mode(type="EDGE")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.mesh.edges_select_sharp(sharpness=math.radians(sharp_degrees))
    bpy.ops.mesh.mark_seam(clear=False)
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.unwrap(method="ANGLE_BASED", margin=0.001)
    bpy.ops.object.mode_set(mode="OBJECT")
    dt = time.perf_counter() - t0
    uv = corner_uvs_of(c)
    remove_object(bpy, c)
    return uv, dt


def _load_packing():
    """The add-on's packing module (no bpy), loaded by path so the add-on package itself is not imported."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("tmesh_packing", os.path.join(NATIVE_DIR, "packing.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------------------------------------------------------
# UV layout metrics (numpy; per-corner UVs with row 3 t + k = corner k of triangle t)
# ---------------------------------------------------------------------------------------------------------------


def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


def uv_metrics(V, F, uv):
    """Seam length / bounding diagonal, charts, packing efficiency, area and angle distortion, flipped triangles."""
    T = F.shape[0]
    U = np.asarray(uv, dtype=np.float64).reshape(T, 3, 2)
    P = V[F]
    if not np.all(np.isfinite(U)):
        return {"error": "non-finite UVs"}
    lo = U.reshape(-1, 2).min(0)
    extent = float((U.reshape(-1, 2).max(0) - lo).max())
    if extent <= 0:
        return {"error": "degenerate UVs"}
    Un = (U - lo) / extent  # fitted into the unit square, aspect kept
    e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    area3 = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    d1, d2 = Un[:, 1] - Un[:, 0], Un[:, 2] - Un[:, 0]
    sarea = 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    major = 1.0 if np.sum(sarea > 0) >= np.sum(sarea < 0) else -1.0
    flipped = int(np.sum(sarea * major <= 0))
    uv_area = np.abs(sarea)
    ok = area3 > 0
    density = np.sqrt(uv_area[ok] / area3[ok])
    w = area3[ok]
    mean = float(np.sum(w * density) / np.sum(w))
    std = float(np.sqrt(np.sum(w * (density - mean) ** 2) / np.sum(w)))

    def angles(X):
        out = np.empty((X.shape[0], 3))
        for k in range(3):
            a = X[:, (k + 1) % 3] - X[:, k]
            b = X[:, (k + 2) % 3] - X[:, k]
            na = np.linalg.norm(a, axis=1)
            nb = np.linalg.norm(b, axis=1)
            cosv = np.sum(a * b, axis=1) / np.maximum(na * nb, 1e-300)
            out[:, k] = np.arccos(np.clip(cosv, -1.0, 1.0))
        return out

    angle_dev = float(np.degrees(np.mean(np.abs(angles(P[ok]) - angles(Un[ok])))))

    # Seams: interior edges whose two sides disagree on the UVs of an endpoint.
    nv = V.shape[0]
    va = F.astype(np.int64)
    vb = np.roll(va, -1, axis=1)
    ua = Un
    ub = np.roll(Un, -1, axis=1)
    keys = (np.minimum(va, vb) * nv + np.maximum(va, vb)).ravel()
    order = np.argsort(keys, kind="stable")
    sk = keys[order]
    first = np.flatnonzero(np.r_[True, sk[1:] != sk[:-1]])
    counts = np.diff(np.r_[first, sk.size])
    pair = first[counts == 2]
    h0, h1 = order[pair], order[pair + 1]
    tol = 1e-5
    ua_f, ub_f = ua.reshape(-1, 2), ub.reshape(-1, 2)
    va_f = va.ravel()
    same_dir = va_f[h0] == va_f[h1]  # non-oriented pair; normally opposite
    uv0_a, uv0_b = ua_f[h0], ub_f[h0]
    uv1_a = np.where(same_dir[:, None], ua_f[h1], ub_f[h1])  # UV of h0's start vertex seen from h1
    uv1_b = np.where(same_dir[:, None], ub_f[h1], ua_f[h1])
    seam = (np.abs(uv0_a - uv1_a).max(1) > tol) | (np.abs(uv0_b - uv1_b).max(1) > tol)
    pa = V[va_f[h0]]
    pb = V[vb.ravel()[h0]]
    seam_len = float(np.sum(np.linalg.norm(pa - pb, axis=1)[seam]))
    diag = bounding_diagonal(V)

    # Charts: triangles connected across non-seam interior edges.
    parent = list(range(T))
    t0s = (h0[~seam] // 3).tolist()
    t1s = (h1[~seam] // 3).tolist()
    for x, y in zip(t0s, t1s):
        rx, ry = _find(parent, x), _find(parent, y)
        if rx != ry:
            parent[rx] = ry
    charts = len({_find(parent, i) for i in range(T)})
    return {
        "seam_length_rel": seam_len / diag if diag > 0 else None,
        "seam_edges": int(np.sum(seam)),
        "charts": charts,
        "packing": float(np.sum(uv_area)),  # fraction of the unit square covered (overlaps counted twice)
        "area_distortion": std / mean if mean > 0 else None,
        "angle_distortion_deg": angle_dev,
        "flipped": flipped,
    }


# ---------------------------------------------------------------------------------------------------------------
# The benchmark
# ---------------------------------------------------------------------------------------------------------------


def parse_args(argv):
    p = argparse.ArgumentParser(prog="benchmark.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--meshes", default=DEFAULT_MESHES, help="folder of OBJ files (default: ../shared/meshes)")
    p.add_argument("--out", default=REPO, help="output folder for BENCHMARKS.md and benchmarks/results.csv")
    p.add_argument("--repeat", type=int, default=3, help="runs per measurement; medians are reported")
    p.add_argument("--variant-repeat", type=int, default=0, help="runs per variant (default: --repeat)")
    p.add_argument("--scaling", action="store_true", help="also run the scaling test on subdivided meshes")
    p.add_argument("--scaling-mesh", default="holes3",
                   help="mesh name (in --meshes) for --scaling (holes3: 11776 triangles, so levels 0-3 are the "
                        "issue's ~10k / 40k / 160k / 640k series: 11776 / 47104 / 188416 / 753664)")
    p.add_argument("--scaling-levels", default="0,1,2,3", help="subdivision levels for --scaling")
    p.add_argument("--scaling-repeat", type=int, default=0,
                   help="runs per scaling size, medians reported (default: --repeat)")
    p.add_argument("--scaling-max-triangles", type=int, default=1_000_000, help="skip larger scaling sizes")
    p.add_argument("--quick", action="store_true", help="cube, sphere, fandisk; repeat 1 (for development)")
    p.add_argument("--only", nargs="+", metavar="NAME", help="run only these meshes (names without .obj)")
    p.add_argument("--skip-quadriflow", action="store_true")
    p.add_argument("--skip-uv", action="store_true")
    p.add_argument("--quadriflow-max-faces", type=int, default=150_000, help="skip larger QuadriFlow targets")
    p.add_argument("--no-quadriflow-sharp", dest="quadriflow_sharp", action="store_false",
                   help="run QuadriFlow without use_preserve_sharp")
    p.add_argument("--sharp-angle", type=float, default=35.0, help="degrees, for the seams of the angle-based unwrap")
    p.add_argument("--timeout", type=int, default=3600, help="seconds per pipeline run")
    p.add_argument("--quadriflow-timeout", type=int, default=600,
                   help="seconds per QuadriFlow run (each runs in its own Blender process)")
    p.add_argument("--memory-limit-gb", type=float, default=12.0,
                   help="address-space limit of each pipeline run (0 = none)")
    args = p.parse_args(argv)
    if args.quick:
        args.repeat = 1
    if args.repeat < 1:
        p.error("--repeat must be >= 1")
    if not args.variant_repeat:
        args.variant_repeat = args.repeat
    return args


def log(*parts):
    print("[benchmark]", *parts, flush=True)


def machine_info():
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    mem = int(line.split()[1]) / 1024.0 / 1024.0
    except OSError:
        pass
    commit = None
    try:
        commit = subprocess.run(["git", "-C", REPO, "rev-parse", "--short", "HEAD"], stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL, timeout=10).stdout.decode().strip() or None
    except Exception:
        pass
    return {"nproc": os.cpu_count(), "cpu": cpu, "memory_gib": mem, "os": platform.platform(),
            "python": platform.python_version(), "commit": commit}


def list_meshes(args):
    if not os.path.isdir(args.meshes):
        raise SystemExit("mesh folder not found: %s (use --meshes DIR)" % args.meshes)
    files = sorted(f for f in os.listdir(args.meshes) if f.lower().endswith(".obj"))
    names = [os.path.splitext(f)[0] for f in files]
    wanted = args.only or (QUICK_MESHES if args.quick else None)
    if wanted:
        missing = [w for w in wanted if w not in names]
        if missing:
            log("not found in %s: %s" % (args.meshes, ", ".join(missing)))
        files = [f for f, n in zip(files, names) if n in wanted]
    # Paper models first, in the paper's order, then the others by name.
    order = list(PAPER_TABLE1)
    files.sort(key=lambda f: (order.index(os.path.splitext(f)[0]) if os.path.splitext(f)[0] in order else 99, f))
    return [os.path.join(args.meshes, f) for f in files]


def run_pipeline_repeated(mesh, tmpdir, name, repeat, timeout, variant="", npz=True):
    runs = []
    for i in range(repeat):
        runs.append(run_worker(mesh, tmpdir, "%s_%s_%d" % (name, variant or "default", i), timeout,
                               variant=variant, npz=npz and i == 0))
        if "error" in runs[-1]:
            break  # deterministic failures repeat; do not spend the time
    merged = merge_runs(runs)
    if "error" in merged and not variant:
        fallback = fallback_run(mesh, tmpdir, name, timeout, merged["error"], npz=npz)
        if fallback is not None:
            until = fallback["fallback_until"]
            more = [run_worker(mesh, tmpdir, "%s_until_%s_%d" % (name, until, i), timeout, until=until)
                    for i in range(1, repeat)]
            return merge_runs([fallback] + more) | {k: fallback[k] for k in ("failed_full_run", "fallback_until")}
    return merged


def fallback_run(mesh, tmpdir, name, timeout, error, stages=STAGE_ORDER[:-1], **kwargs):
    """After a failed full run: one run up to each earlier stage in turn (latest first) until one succeeds, so the
    tables still get the numbers of the stages that work. Returns the record or None."""
    for until in reversed(stages):
        rec = run_worker(mesh, tmpdir, "%s_until_%s" % (name, until), timeout, until=until, **kwargs)
        if "error" not in rec:
            rec["failed_full_run"] = error
            rec["fallback_until"] = until
            return rec
    return None


def benchmark_mesh(bpy, args, mesh, tmpdir, variants_available, packing):
    name = os.path.splitext(os.path.basename(mesh))[0]
    V, F = read_obj(mesh)
    log("%s: %d vertices, %d triangles" % (name, V.shape[0], F.shape[0]))
    entry = {"name": name, "vertices": int(V.shape[0]), "triangles": int(F.shape[0])}

    t0 = time.perf_counter()
    rec = run_pipeline_repeated(mesh, tmpdir, name, args.repeat, args.timeout)
    entry["ours"] = rec
    if "error" in rec:
        log("  pipeline failed: %s" % rec["error"])
    else:
        log("  pipeline: %s, total %.2f s (median of %d)%s" % (
            ",".join(rec["stages"]), seconds_of(rec, "total") or float("nan"), rec["runs"],
            " [fallback: until %s after: %s]" % (rec["fallback_until"], rec["failed_full_run"])
            if "fallback_until" in rec else ""))

    entry["variants"] = {}
    for vname in VARIANTS:
        if variants_available.get(vname) is None:
            entry["variants"][vname] = {"error": NOT_IMPLEMENTED}
            continue
        if vname == "fit_paper_patches" and name not in PAPER_FIT:
            entry["variants"][vname] = {"error": "not one of the paper's fits"}
            continue
        entry["variants"][vname] = run_pipeline_repeated(mesh, tmpdir, name, args.variant_repeat, args.timeout,
                                                         variant=vname, npz=False)
        log("  variant %s: %s" % (vname, entry["variants"][vname].get("error", "ok")))
    entry["pipeline_wall"] = time.perf_counter() - t0

    base = None
    if not (args.skip_quadriflow and args.skip_uv):
        base = build_object(bpy, name, V, F)

    entry["quadriflow"] = []
    if not args.skip_quadriflow:
        stats = rec.get("stats", {})
        targets = []
        if _num(stats.get("fine_quads")) and stats["fine_quads"] > 0:
            targets.append(("N_Q (our fine quads)", int(stats["fine_quads"])))
        else:
            targets.append(("F/2 (no fine quads yet)", max(1, F.shape[0] // 2)))
        if _num(stats.get("patches")) and stats["patches"] > 0:
            targets.append(("N_P (our patches)", int(stats["patches"])))
        for label, target in targets:
            if target > args.quadriflow_max_faces:
                entry["quadriflow"].append({"label": label, "target": target,
                                            "error": "skipped: target above --quadriflow-max-faces %d"
                                            % args.quadriflow_max_faces})
                continue
            qf = run_quadriflow(bpy, mesh, tmpdir, target, args.repeat, args.quadriflow_sharp,
                                args.quadriflow_timeout)
            qf["label"] = label
            entry["quadriflow"].append(qf)
            if "error" in qf:
                log("  QuadriFlow %s=%d: %s" % (label, target, qf["error"]))
            else:
                log("  QuadriFlow %s=%d: %d faces in %.2f s (changed: %s)" % (
                    label, target, qf["faces"], qf["seconds"], qf["changed"]))

    entry["uv"] = []
    if not args.skip_uv:
        methods = []
        try:
            uv, dt = blender_smart_uv(bpy, base)
            methods.append(("Smart UV Project (66°)", uv, dt))
        except Exception as e:  # an operator failing on one mesh must not end the benchmark
            entry["uv"].append({"method": "Smart UV Project (66°)", "error": str(e).splitlines()[0]})
        try:
            uv, dt = blender_angle_based(bpy, base, args.sharp_angle)
            methods.append(("Unwrap angle-based, seams on sharp > %g°" % args.sharp_angle, uv, dt))
        except Exception as e:
            entry["uv"].append({"method": "Unwrap angle-based", "error": str(e).splitlines()[0]})
        arrays = {}
        if rec.get("npz"):
            with np.load(rec["npz"]) as z:
                arrays = {k: z[k] for k in z.files}
        ours_time = seconds_of(rec, "total")
        if all(k in arrays for k in ("corner_patch_uv", "triangle_patch", "patch_sizes")):
            if arrays["triangle_patch"].shape[0] == F.shape[0]:
                uv = packing.patch_uvs(arrays["corner_patch_uv"], arrays["triangle_patch"], arrays["patch_sizes"])
                methods.append(("ours: TMesh Patches (packed)", uv, ours_time))
            else:
                entry["uv"].append({"method": "ours: TMesh Patches (packed)",
                                    "error": "triangle count changed by repair"})
        else:
            entry["uv"].append({"method": "ours: TMesh Patches (packed)", "error": NOT_IMPLEMENTED})
        if "corner_uv" in arrays and arrays["corner_uv"].shape[0] == 3 * F.shape[0]:
            methods.append(("ours: TMesh Param (global parametrization)", arrays["corner_uv"], ours_time))
        for method, uv, dt in methods:
            try:
                m = uv_metrics(V, F, uv)
            except Exception as e:
                m = {"error": "metrics failed: %s" % e}
            m["method"] = method
            m["seconds"] = dt
            entry["uv"].append(m)
        # keep the listing order: Blender methods, then ours
        entry["uv"].sort(key=lambda m: (m["method"].startswith("ours"), m["method"]))
    if base is not None:
        remove_object(bpy, base)
    return entry


def run_scaling(args, tmpdir):
    """The scaling series. The repeats run in rounds over the sizes (0, 1, 2, 3, 0, 1, 2, 3, ...) rather than one size
    after the other, so that a slow stretch of the shared machine falls on every size alike and the growth between
    sizes (the figure the series is for) is measured within each round."""
    path = os.path.join(args.meshes, args.scaling_mesh + ".obj")
    if not os.path.exists(path):
        return {"error": "scaling mesh not found: %s" % path}
    V, F = read_obj(path)
    out = {"mesh": args.scaling_mesh, "sizes": [], "rounds": "interleaved"}
    levels = [int(x) for x in args.scaling_levels.split(",") if x.strip()]
    repeats = args.scaling_repeat or args.repeat
    runs = {}      # level -> records of its successful full (or as-at-the-smaller-size) runs
    first = {}     # level -> its first record (the fallback's, if the full run failed)
    until = ""     # once a size fails and falls back to stage S, the larger sizes start at S
    until_of = {}  # level -> the stage its runs stop at
    for k in range(repeats):
        for level in levels:
            tris = F.shape[0] * 4 ** level
            if tris > args.scaling_max_triangles:
                first.setdefault(level, {"level": level, "triangles": tris,
                                         "error": "skipped: above --scaling-max-triangles"})
                continue
            if k > 0 and ("error" in first[level] or "failed_full_run" in first[level] and
                          first[level]["failed_full_run"] != "as at the smaller size"):
                continue  # failures and fallbacks are not repeated
            log("scaling: %s level %d (%d triangles), round %d of %d" % (args.scaling_mesh, level, tris, k + 1,
                                                                          repeats))
            if k == 0:
                until_of[level] = until
            rec = run_worker(path, tmpdir, "scaling_%d_%d" % (level, k), args.timeout, subdivide_levels=level,
                             until=until_of[level], stage_memory=True)
            if k == 0:
                if until and "error" not in rec:
                    rec["fallback_until"] = until
                    rec["failed_full_run"] = "as at the smaller size"
                if "error" in rec:
                    stages = STAGE_ORDER[: STAGE_ORDER.index(until)] if until else STAGE_ORDER[:-1]
                    fallback = fallback_run(path, tmpdir, "scaling_%d" % level, args.timeout, rec["error"],
                                            stages=stages, subdivide_levels=level, stage_memory=True)
                    rec = fallback or rec
                    until = rec.get("fallback_until", until)
                rec["level"] = level
                rec["triangles"] = tris
                first[level] = rec
            if "error" not in rec:
                runs.setdefault(level, []).append(rec)
            if "error" in rec:
                log("  failed: %s" % rec["error"])
            else:
                log("  total %.2f s, peak %.0f MiB" % (seconds_of(rec, "total") or float("nan"),
                                                        rec["peak_rss_mb"]))
    for level in levels:
        rec = first[level]
        done = runs.get(level, [])
        if len(done) > 1:
            peaks = {}
            for r in done:
                for name, mib, _ in r.get("stage_peaks", []):
                    peaks[name] = max(peaks.get(name, 0), mib)
            merged = merge_runs(done)
            merged["stage_peaks"] = [[name, peaks[name], sec] for name, _, sec in rec.get("stage_peaks", [])]
            merged["round_totals"] = [seconds_of(r, "total") for r in done]
            for key in ("level", "triangles", "fallback_until", "failed_full_run"):
                if key in rec:
                    merged[key] = rec[key]
            rec = merged
        elif done:
            rec["round_totals"] = [seconds_of(done[0], "total")]
        out["sizes"].append(rec)
    return out


def growth_exponent(t0, t1, n0, n1):
    """k in t ~ n^k between two sizes (None where a time is missing or not positive)."""
    if not (_num(t0) and _num(t1)) or t0 <= 0 or t1 <= 0 or n1 == n0:
        return None
    return math.log(t1 / t0) / math.log(n1 / n0)


# ---------------------------------------------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------------------------------------------


def paper_variant_of(rec):
    """Paper column group that matches our run: aligned if it aligned pairs, else unaligned."""
    pairs = rec.get("stats", {}).get("aligned_pairs")
    return "ar" if _num(pairs) and pairs > 0 else "unaligned"


def _report_header(lines, args, info, date, elapsed):
    """The title and the run's date, commit, machine and settings."""
    lines.append("# Benchmarks")
    lines.append("")
    lines.append("Generated by `scripts/benchmark.sh` (`blender_scripts/benchmark.py`); docs/benchmark.md explains "
                 "how to run it and what every column means. Do not edit by hand.")
    lines.append("")
    lines.append("- Date: %s; commit %s (working tree as of the run; native module built %s)" % (
        date, info.get("commit") or "unknown", _NATIVE_SNAPSHOT.get("built", "?")))
    lines.append("- Machine: %s cores (`nproc`), CPU %s, %.1f GiB RAM, %s" % (
        info["nproc"], info["cpu"], info["memory_gib"] or 0, info["os"]))
    lines.append("- Load average at start / end: %s / %s (the machine is shared: wall times are noisy, CPU "
                 "times are given too)" % (info["load_start"], info["load_end"]))
    lines.append("- Every number is the **median of %d runs** (each pipeline run in a fresh process; peak RSS is "
                 "the largest of the runs)%s." % (args.repeat, ", --quick subset" if args.quick else ""))
    lines.append("- Native stages run: %s; the benchmark took %.0f s." % (info.get("stages") or DASH, elapsed))
    lines.append("- \"%s\": the native build does not produce this number yet. Times are seconds." % DASH)
    lines.append("")


def _report_ours(lines, add_csv, entries):
    """Table 1 on our pipeline, and its seconds per stage."""
    lines.append("## Table 1 on our pipeline")
    lines.append("")
    headers = ["model"] + [h for _, h, _ in OUR_COLUMNS] + ["notes"]
    rows = []
    for e in entries:
        rec = e["ours"]
        if "error" in rec:
            rows.append([e["name"], fmt(e["triangles"])] + ["error"] * (len(OUR_COLUMNS) - 1) + [rec["error"]])
            add_csv("ours", e["name"], "default", "error", rec["error"])
            continue
        notes = []
        if "fallback_until" in rec:
            notes.append("full run failed (%s); numbers up to stage %s" % (rec["failed_full_run"],
                                                                          rec["fallback_until"]))
        if rec.get("varying"):
            notes.append("counts differ between runs: " + ", ".join(rec["varying"]))
        if time_per_iteration(rec)[1]:
            notes.append("s/iter = param time / niter")
        if rec.get("warnings"):
            notes.append("%d warning(s)" % len(rec["warnings"]))
        row = [e["name"]]
        for cid, _, getter in OUR_COLUMNS:
            v = getter(rec)
            row.append(fmt(v))
            add_csv("ours", e["name"], "default", cid, v)
        for stage, sec in rec.get("stats", {}).get("seconds", {}).items():
            add_csv("ours", e["name"], "default", "seconds_" + stage, sec)
        row.append("; ".join(notes))
        rows.append(row)
    lines.append(md_table(headers, rows))
    lines.append("")
    lines.append("Seconds per stage (median):")
    lines.append("")
    stages_seen = []
    for e in entries:
        for s in e["ours"].get("stats", {}).get("seconds", {}):
            if s not in stages_seen:
                stages_seen.append(s)
    rows = [[e["name"]] + [fmt(seconds_of(e["ours"], s)) for s in stages_seen] for e in entries]
    lines.append(md_table(["model"] + stages_seen, rows))
    lines.append("")


def _report_other_stats(lines, add_csv, entries):
    """Every other key of res.stats, in a table of its own if there is any."""
    shown = {"triangles", "singularities", "stiffening_iterations", "fine_quads", "patches", "tmesh_vertices",
             "t_joints", "aligned_pairs", "flipped_triangles", "fit_l2", "fit_linf", "peak_rss_mb",
             "seconds_per_iteration", "seconds"}
    extra = []
    for e in entries:
        for k, v in e["ours"].get("stats", {}).items():
            if k not in shown and k not in extra and (_num(v) or isinstance(v, (str, bool))):
                extra.append(k)
    if extra:
        lines.append("All other keys of `res.stats` (median):")
        lines.append("")
        rows = []
        for e in entries:
            st = e["ours"].get("stats", {})
            rows.append([e["name"]] + [fmt(st.get(k)) for k in extra])
            for k in extra:
                if _num(st.get(k)):
                    add_csv("stats", e["name"], "default", k, st.get(k))
        lines.append(md_table(["model"] + extra, rows))
        lines.append("")


def _report_paper(lines, add_csv, entries):
    """Ours next to the paper's Table 1, and the fit errors next to its Section 7."""
    lines.append("## Side by side with the paper's Table 1")
    lines.append("")
    lines.append("Our runs at the paper's aspect bound 2.5 with alignment on (variant `%s`; the default bound is 4, "
                 "as in the first table). Each cell: ours / paper (ratio ours ÷ paper). N_Q, N_P, N_V and T-joints "
                 "are compared with the paper's *unaligned* columns while our run aligns no singularity pairs, else "
                 "with its *aligned with a.r. constraint* columns; T-mesh time is compared with time_P of the "
                 "aligned a.r. column. The paper's times are from 2010 hardware. Our joint.obj has 41808 triangles "
                 "(paper 8766), casting.obj 36852 (paper 36828)." % PAPER_RUN)
    lines.append("")
    headers = ["model", "paper cols"] + [h for cid, h, _ in OUR_COLUMNS if cid in dict(PAPER_COMPARE)]
    rows = []
    for e in entries:
        paper = PAPER_TABLE1.get(e["name"])
        if paper is None:
            continue
        rec = e["variants"].get(PAPER_RUN, {"error": NOT_IMPLEMENTED})
        v = paper_variant_of(rec)
        row = [e["name"], "unaligned" if v == "unaligned" else "aligned a.r."]
        for cid, pkey in PAPER_COMPARE:
            pkey = pkey.format(v=v)
            ours = column_value(rec, cid) if "error" not in rec else None
            pv = paper.get(pkey)
            row.append("%s / %s (%s)" % (fmt(ours), fmt(pv), fmt_ratio(ours, pv)))
            add_csv("paper_compare", e["name"], v, cid, ours, pv)
        rows.append(row)
    if rows:
        lines.append(md_table(headers, rows))
    else:
        lines.append("(no mesh of the paper among the inputs)")
    lines.append("")
    fit_rows = []
    for e in entries:
        if e["name"] not in PAPER_FIT:
            continue
        l2, linf = PAPER_FIT[e["name"]]
        paper_patches = PAPER_TABLE1.get(e["name"], {}).get("geom_N_P")
        for run, rec in (("default", e["ours"]), ("fit_paper_patches", e["variants"].get("fit_paper_patches", {}))):
            if "error" in rec or "stats" not in rec:
                continue
            st = rec["stats"]
            fit_rows.append([e["name"], "defaults" if run == "default" else "Target Patches %s" % paper_patches,
                             "%s / %s" % (fmt(st.get("patches")), fmt(paper_patches)),
                             "%s / %s" % (fmt(st.get("fit_l2")), fmt(l2)),
                             "%s / %s" % (fmt(st.get("fit_linf")), fmt(linf)),
                             fmt(seconds_of(rec, "total"))])
            add_csv("paper_fit", e["name"], run, "fit_l2", st.get("fit_l2"), l2)
            add_csv("paper_fit", e["name"], run, "fit_linf", st.get("fit_linf"), linf)
            add_csv("paper_fit", e["name"], run, "patches", st.get("patches"), paper_patches)
    if fit_rows:
        lines.append("Fitted surface, ours / paper: patches (the paper's are those of its geometric-constraint "
                     "column, Table 1), relative L2 / Linf errors (Section 7's T-splines, geometric error 0.02 of the "
                     "diameter; ours: distance of the samples to the Catmull-Clark limit surface over the bounding "
                     "diagonal), our seconds end to end. The second run asks for the paper's patch count:")
        lines.append("")
        lines.append(md_table(["model", "run", "patches", "L2", "Linf", "seconds"], fit_rows))
        lines.append("")


def _report_variants(lines, add_csv, entries, variants_available):
    """One table per variant the native build offers (a line for each it does not)."""
    lines.append("## Variants (unaligned / aligned with a.r. constraint / aligned with geometric constraint)")
    lines.append("")
    for vname, title in VARIANT_TITLES.items():
        settings = variants_available.get(vname)
        if settings is None:
            lines.append("- **%s**: %s (this native build has none of the options %s)." % (
                title, NOT_IMPLEMENTED, "; ".join(", ".join(alt) for alt in VARIANTS[vname])))
            add_csv("variant", "", vname, "status", NOT_IMPLEMENTED)
            continue
        lines.append("")
        lines.append("### %s (options %s)" % (title, ", ".join("%s=%s" % kv for kv in settings.items())))
        lines.append("")
        cols = VARIANT_PAPER[vname]
        headers = ["model"] + list(cols) + ["total s"]
        rows = []
        for e in entries:
            rec = e["variants"].get(vname, {})
            paper = PAPER_TABLE1.get(e["name"], {})
            if "error" in rec:
                rows.append([e["name"]] + ["error: " + rec["error"]] + [""] * len(cols))
                continue
            row = [e["name"]]
            for cid, pkey in cols.items():
                ours = column_value(rec, cid)
                pv = paper.get(pkey)
                row.append("%s / %s (%s)" % (fmt(ours), fmt(pv), fmt_ratio(ours, pv)) if pv is not None
                           else fmt(ours))
                add_csv("variant", e["name"], vname, cid, ours, pv)
            row.append(fmt(seconds_of(rec, "total")))
            rows.append(row)
        lines.append(md_table(headers, rows))
        lines.append("")
    lines.append("")


def _report_quadriflow(lines, add_csv, args, entries):
    """QuadriFlow's runs next to ours (unless skipped)."""
    lines.append("## QuadriFlow side by side")
    lines.append("")
    if args.skip_quadriflow:
        lines.append("(skipped with --skip-quadriflow)")
    else:
        lines.append("Blender's `bpy.ops.object.quadriflow_remesh(target_faces=N, seed=0, use_preserve_sharp=%s, "
                     "use_preserve_boundary=True)` on a copy of the mesh, median of %d runs. Ratio = QuadriFlow "
                     "time ÷ our total pipeline time (a partial pipeline where ours fell back to an earlier stage). "
                     "\"changed\" = the result differs from the input (QuadriFlow silently does nothing on input it "
                     "considers non-manifold, and when the target is too small for the topology)." % (args.quadriflow_sharp, args.repeat))
        lines.append("")
        rows = []
        for e in entries:
            ours_t = seconds_of(e["ours"], "total")
            ours_s = fmt(ours_t)
            if "fallback_until" in e["ours"]:
                ours_s += " (until %s only)" % e["ours"]["fallback_until"]
            for qf in e["quadriflow"]:
                if "error" in qf:
                    rows.append([e["name"], qf["label"], qf["target"], qf["error"], "", "", "", ours_s, ""])
                    continue
                rows.append([e["name"], qf["label"], qf["target"], qf["faces"], fmt(qf["seconds"]),
                             fmt(qf["cpu_seconds"]), "yes" if qf["changed"] else "NO (unchanged)", ours_s,
                             fmt_ratio(qf["seconds"], ours_t)])
                cfg = qf["label"].split(" ")[0]
                add_csv("quadriflow", e["name"], cfg, "target_faces", qf["target"])
                add_csv("quadriflow", e["name"], cfg, "faces", qf["faces"])
                add_csv("quadriflow", e["name"], cfg, "seconds", qf["seconds"])
                add_csv("quadriflow", e["name"], cfg, "cpu_seconds", qf["cpu_seconds"])
                add_csv("quadriflow", e["name"], cfg, "changed", int(qf["changed"]))
                add_csv("quadriflow", e["name"], cfg, "time_ratio_vs_ours", qf["seconds"], ours_t)
        lines.append(md_table(["model", "target", "N", "QuadriFlow faces", "QuadriFlow s", "QuadriFlow CPU s",
                               "changed", "ours total s", "ratio"], rows))
    lines.append("")


def _report_uv(lines, add_csv, args, entries):
    """The UV layouts' metrics (unless skipped)."""
    lines.append("## UV layouts for texturing")
    lines.append("")
    if args.skip_uv:
        lines.append("(skipped with --skip-uv)")
    else:
        lines.append("Seam length ÷ bounding diagonal; charts = UV islands (connected across non-seam edges); "
                     "packing = UV area used in the unit square (layout scaled to fit, aspect kept); area "
                     "distortion = std ÷ mean of the per-triangle texel density sqrt(UV area ÷ 3D area), "
                     "area-weighted (0 = uniform); angle distortion = mean |3D angle − UV angle| over corners; "
                     "flipped = UV triangles with the minority orientation. Time: Blender operator, or our whole "
                     "pipeline.")
        lines.append("")
        rows = []
        for e in entries:
            for m in e["uv"]:
                if "error" in m:
                    rows.append([e["name"], m["method"], m["error"], "", "", "", "", "", "", ""])
                    add_csv("uv", e["name"], m["method"], "status", m["error"])
                    continue
                rows.append([e["name"], m["method"], fmt(m["seam_length_rel"]), m["charts"],
                             "%.1f%%" % (100 * m["packing"]), fmt(m["area_distortion"]),
                             "%.2f°" % m["angle_distortion_deg"], m["flipped"], fmt(m["seconds"])])
                for k in ("seam_length_rel", "seam_edges", "charts", "packing", "area_distortion",
                          "angle_distortion_deg", "flipped", "seconds"):
                    add_csv("uv", e["name"], m["method"], k, m.get(k))
        lines.append(md_table(["model", "method", "seam length ÷ diag", "charts", "packing", "area distortion",
                               "angle distortion", "flipped", "s"], rows))
    lines.append("")


def _scaling_stages(scaling):
    """The pipeline stages and the progress stages of the scaling runs, in the order they first appear."""
    stages = []
    pstages = []
    for s in scaling["sizes"]:
        for k in s.get("stats", {}).get("seconds", {}):
            if k not in stages:
                stages.append(k)
        for name, _, _ in s.get("stage_peaks", []):
            if name not in pstages:
                pstages.append(name)
    return stages, pstages


def _scaling_seconds(lines, add_csv, scaling, stages):
    """Seconds per stage, CPU and peak RSS per size."""
    rows = []
    for s in scaling["sizes"]:
        if "error" in s:
            rows.append([s["level"], s["triangles"], s["error"]] + [""] * (len(stages) + 3))
            continue
        row = [s["level"], s["triangles"]] + [fmt(seconds_of(s, k)) for k in stages]
        row += [fmt(s.get("cpu_seconds")), fmt(s.get("peak_rss_mb"))]
        row.append("full run failed (%s); numbers up to stage %s" % (s["failed_full_run"], s["fallback_until"])
                   if "fallback_until" in s else "")
        rows.append(row)
        for k in stages:
            add_csv("scaling", scaling["mesh"], "level%d" % s["level"], "seconds_" + k, seconds_of(s, k))
        add_csv("scaling", scaling["mesh"], "level%d" % s["level"], "triangles", s["triangles"])
        add_csv("scaling", scaling["mesh"], "level%d" % s["level"], "cpu_seconds", s.get("cpu_seconds"))
        add_csv("scaling", scaling["mesh"], "level%d" % s["level"], "peak_rss_mb", s.get("peak_rss_mb"))
    lines.append(md_table(["level", "triangles"] + ["%s s" % k for k in stages] + ["CPU s", "peak RSS MiB",
                                                                                  "notes"], rows))
    lines.append("")


def _scaling_peaks(lines, add_csv, scaling, pstages):
    """Peak RSS per progress stage and size (if any size ran)."""
    rows = []
    for s in scaling["sizes"]:
        if "error" in s:
            continue
        peaks = {n: m for n, m, _ in s.get("stage_peaks", [])}
        rows.append([s["level"], s["triangles"], fmt(s.get("baseline_rss_mb"))] +
                    [fmt(peaks.get(n)) for n in pstages])
        for n in pstages:
            add_csv("scaling", scaling["mesh"], "level%d" % s["level"], "peak_rss_mb_" + n, peaks.get(n))
    if rows:
        lines.append("Peak RSS (MiB) during each progress stage (baseline = Python, numpy, the module and the "
                     "mesh before the run):")
        lines.append("")
        lines.append(md_table(["level", "triangles", "baseline"] + pstages, rows))
        lines.append("")


def _scaling_param(lines, add_csv, scaling):
    """The parametrization's solves and stiffening iterations per size (if any size ran)."""
    # what the parametrization did per size: its cost is one sparse factorization per stiffening iteration
    rows = []
    for s in scaling["sizes"]:
        if "error" in s:
            continue
        st = s.get("stats", {})
        attempts = st.get("param_attempts") or []
        iters = " + ".join(str(a.get("stiffening_iterations")) for a in attempts)
        rows.append([s["level"], s["triangles"], fmt(st.get("fine_quads")), len(attempts),
                     " / ".join(str(a.get("name")) for a in attempts), iters or DASH,
                     fmt(st.get("seconds_per_iteration")),
                     fmt(seconds_of(s, "param")), fmt(seconds_of(s, "align"))])
        add_csv("scaling", scaling["mesh"], "level%d" % s["level"], "param_solves", len(attempts))
        add_csv("scaling", scaling["mesh"], "level%d" % s["level"], "stiffening_iterations_all",
                sum(a.get("stiffening_iterations") or 0 for a in attempts))
    if rows:
        lines.append("Parametrization work per size (the first run's): the solves run (attempts of the fallback "
                     "chain, then the alignment's constrained solve), the stiffening iterations of each (one "
                     "sparse Cholesky factorization per iteration, plus one for the continuous solve), and the "
                     "kept solve's mean seconds per solve of the linear system (the continuous one includes the "
                     "symbolic analysis):")
        lines.append("")
        lines.append(md_table(["level", "triangles", "fine quads", "solves", "which", "stiffening iterations",
                               "s per solve", "param s", "align s"], rows))
        lines.append("")


def _scaling_tmesh(lines, add_csv, scaling):
    """The T-mesh stages' patches and operations per size (if the optimizer counted any)."""
    # what the T-mesh stages did per size: the optimizer's cost is its operations times the size of the patches
    # each one walks, so its growth follows the initial T-mesh's patch count as well as the mesh size
    rows = []
    for s in scaling["sizes"]:
        if "error" in s:
            continue
        st = s.get("stats", {})
        opt = st.get("optimization") if isinstance(st.get("optimization"), dict) else {}
        ops = sum(opt.get(k) or 0 for k in ("refinements", "extensions", "relocations")) if opt else None
        rows.append([s["level"], s["triangles"], fmt(st.get("fine_quads")), fmt(st.get("initial_patches")),
                     fmt(st.get("patches")), fmt(st.get("t_joints")), fmt(ops), fmt(opt.get("evaluated")),
                     fmt(seconds_of(s, "tmesh")), fmt(seconds_of(s, "optimize"))])
        add_csv("scaling", scaling["mesh"], "level%d" % s["level"], "optimize_operations", ops)
        add_csv("scaling", scaling["mesh"], "level%d" % s["level"], "optimize_evaluations", opt.get("evaluated"))
    if rows and any(r[6] != DASH for r in rows):
        lines.append("T-mesh work per size (the first run's): initial patches (Section 5.1's construction on the "
                     "fine quads), patches after the optimization, the optimization's operations applied and the "
                     "patch energies it evaluated (each evaluation walks a patch, so the cost per evaluation grows "
                     "with the patches' size):")
        lines.append("")
        lines.append(md_table(["level", "triangles", "fine quads", "initial patches", "patches", "T-joints",
                               "operations", "evaluations", "tmesh s", "optimize s"], rows))
        lines.append("")


def _scaling_growth(lines, add_csv, scaling, stages):
    """Growth exponents of the times, and the largest size end to end (with two sizes or more run in full)."""
    # growth exponents: per stage between consecutive sizes, and of the total within each round
    done = [s for s in scaling["sizes"] if "error" not in s and "fallback_until" not in s and
            _num(seconds_of(s, "total"))]
    if len(done) >= 2:
        a, b = done[0], done[-1]
        rows = []
        pairs = list(zip(done, done[1:])) + ([(a, b)] if len(done) > 2 else [])
        for s0, s1 in pairs:
            n0, n1 = s0["triangles"], s1["triangles"]
            row = ["%d -> %d" % (n0, n1)]
            for k in stages:
                row.append(fmt2(growth_exponent(seconds_of(s0, k), seconds_of(s1, k), n0, n1)))
            row.append(fmt2(growth_exponent(s0.get("cpu_seconds"), s1.get("cpu_seconds"), n0, n1)))
            rounds = [growth_exponent(t0, t1, n0, n1)
                      for t0, t1 in zip(s0.get("round_totals", []), s1.get("round_totals", []))]
            rounds = [r for r in rounds if r is not None]
            row.append(", ".join("%.2f" % r for r in rounds) or DASH)
            rows.append(row)
            add_csv("scaling", scaling["mesh"], "%d-%d" % (n0, n1), "growth_total",
                    growth_exponent(seconds_of(s0, "total"), seconds_of(s1, "total"), n0, n1))
        lines.append("Growth exponent k (time ~ F^k, F = triangles) of every stage's median seconds between "
                     "consecutive sizes and from the smallest to the largest; \"total per round\": the total's "
                     "exponent within each round of runs (the rounds go over all sizes in turn, so a slow stretch "
                     "of the machine falls on every size of a round alike):")
        lines.append("")
        lines.append(md_table(["sizes"] + ["%s" % k for k in stages] + ["CPU", "total per round"], rows))
        lines.append("")
        k = growth_exponent(seconds_of(a, "total"), seconds_of(b, "total"), a["triangles"], b["triangles"])
        if k is not None:
            lines.append("Total time grows like F^%.2f from %d to %d triangles." % (k, a["triangles"],
                                                                                   b["triangles"]))
            lines.append("")
        lines.append("Largest size: %d triangles end to end in %.1f s with a peak RSS of %.0f MiB (target: about "
                     "640k triangles in under 120 s with under 4 GiB)." % (b["triangles"], seconds_of(b, "total"),
                                                                            b["peak_rss_mb"]))
        lines.append("")


def _report_scaling_runs(lines, add_csv, scaling):
    """The scaling section of a scaling run that ran: its tables one after the other."""
    runs = sorted(set(s.get("runs", 1) for s in scaling["sizes"] if "error" not in s))
    lines.append("`%s` with 1-to-4 midpoint subdivisions, one fresh process per run, %s per size (medians; peak "
                 "RSS the largest). Seconds per pipeline stage (native timer); peak RSS per progress stage (the "
                 "native progress callback's stage names; VmHWM reset when the stage changes); CPU = process CPU "
                 "time of the run." % (scaling["mesh"], "/".join(str(r) for r in runs) + " run(s)"))
    lines.append("")
    stages, pstages = _scaling_stages(scaling)
    _scaling_seconds(lines, add_csv, scaling, stages)
    _scaling_peaks(lines, add_csv, scaling, pstages)
    _scaling_param(lines, add_csv, scaling)
    _scaling_tmesh(lines, add_csv, scaling)
    _scaling_growth(lines, add_csv, scaling, stages)


def _report_scaling(lines, add_csv, scaling):
    """The scaling section: its tables, or why there are none."""
    lines.append("## Scaling")
    lines.append("")
    if scaling is None:
        lines.append("(not run: pass --scaling)")
    elif "error" in scaling:
        lines.append("error: " + scaling["error"])
    else:
        _report_scaling_runs(lines, add_csv, scaling)
    lines.append("")


def _report_paper_table(lines, options_probe):
    """The paper's Table 1 as transcribed, and the native options of this build."""
    lines.append("## The paper's Table 1 (transcribed)")
    lines.append("")
    keys = list(PAPER_COLUMNS)
    rows = [[m] + [fmt(PAPER_TABLE1[m][k], 4) for k in keys] for m in PAPER_TABLE1]
    lines.append(md_table(["model"] + keys, rows))
    lines.append("")
    lines.append("Columns: " + "; ".join("`%s` %s" % (k, v) for k, v in PAPER_COLUMNS.items()) + ".")
    lines.append("")
    lines.append("## Native options of this build")
    lines.append("")
    lines.append(", ".join("`%s`=%s" % (k, v) for k, v in sorted(options_probe.items())) or DASH)
    lines.append("")


def _write_report_files(args, info, date, lines, csv_rows):
    """Writes BENCHMARKS.md (keeping its corpus section) and benchmarks/results.csv; returns their paths."""
    os.makedirs(os.path.join(args.out, "benchmarks"), exist_ok=True)
    md_path = os.path.join(args.out, "BENCHMARKS.md")
    # keep the "## Corpus" section that scripts/corpus.py maintains between its markers
    corpus = ""
    if os.path.exists(md_path):
        old = open(md_path).read()
        b, e = old.find("<!-- corpus:begin -->"), old.find("<!-- corpus:end -->")
        if b >= 0 and e > b:
            corpus = "\n" + old[b:e + len("<!-- corpus:end -->")] + "\n"
    with open(md_path, "w") as f:
        f.write("\n".join(lines).rstrip() + "\n" + corpus)
    csv_path = os.path.join(args.out, "benchmarks", "results.csv")
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["section", "model", "config", "metric", "value", "paper", "ratio"])
        w.writerow(["meta", "", "", "date", date, "", ""])
        w.writerow(["meta", "", "", "nproc", info["nproc"], "", ""])
        w.writerow(["meta", "", "", "cpu", info["cpu"], "", ""])
        w.writerow(["meta", "", "", "repeat", args.repeat, "", ""])
        w.writerow(["meta", "", "", "commit", info.get("commit") or "", "", ""])
        w.writerows(csv_rows)
    return md_path, csv_path


def write_report(args, info, entries, scaling, options_probe, variants_available, elapsed):
    lines = []
    csv_rows = []

    def add_csv(section, model, config, metric, value, paper=None):
        ratio = value / paper if _num(value) and _num(paper) and paper else None
        csv_rows.append([section, model, config, metric, "" if value is None else value,
                         "" if paper is None else paper, "" if ratio is None else "%.4g" % ratio])

    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    _report_header(lines, args, info, date, elapsed)

    # --- ours
    _report_ours(lines, add_csv, entries)

    # --- every other key of res.stats (new keys of later stages show up here without code changes)
    _report_other_stats(lines, add_csv, entries)

    # --- vs paper
    _report_paper(lines, add_csv, entries)

    # --- variants
    _report_variants(lines, add_csv, entries, variants_available)

    # --- QuadriFlow
    _report_quadriflow(lines, add_csv, args, entries)

    # --- UV
    _report_uv(lines, add_csv, args, entries)

    # --- scaling
    _report_scaling(lines, add_csv, scaling)

    # --- paper reference
    _report_paper_table(lines, options_probe)

    return _write_report_files(args, info, date, lines, csv_rows)



def blender_main(argv):
    import bpy

    args = parse_args(argv)
    _NATIVE_SNAPSHOT["memory_limit_gb"] = args.memory_limit_gb
    start = time.perf_counter()
    info = machine_info()
    info["load_start"] = "%.2f" % os.getloadavg()[0]
    meshes = list_meshes(args)
    if not meshes:
        raise SystemExit("no OBJ files to benchmark in %s" % args.meshes)
    if not os.path.exists(WORKER_PYTHON):
        raise SystemExit("%s not found (the native module is built for the system Python)" % WORKER_PYTHON)

    bpy.ops.wm.read_homefile(use_empty=True)
    entries = []
    with tempfile.TemporaryDirectory(prefix="tmesh_bench_") as tmpdir:
        _native = snapshot_native(tmpdir)  # in Blender only to probe the options; the runs happen in workers
        probe = _native.Options()
        options_probe = option_tree(probe)
        variants_available = {v: variant_settings(probe, v) for v in VARIANTS}
        packing = _load_packing()
        log("%d mesh(es), repeat %d; variants: %s" % (len(meshes), args.repeat, ", ".join(
            "%s=%s" % (k, "yes" if v is not None else "no") for k, v in variants_available.items())))
        for mesh in meshes:
            entries.append(benchmark_mesh(bpy, args, mesh, tmpdir, variants_available, packing))
        scaling = run_scaling(args, tmpdir) if args.scaling else None
        runs = [e["ours"]["stages"] for e in entries if "stages" in e["ours"]]
        stages = ",".join(max(runs, key=len)) if runs else None
        info["stages"] = stages
        info["load_end"] = "%.2f" % os.getloadavg()[0]
        md, csv_path = write_report(args, info, entries, scaling, options_probe, variants_available,
                                    time.perf_counter() - start)
    log("wrote %s and %s in %.0f s" % (md, csv_path, time.perf_counter() - start))


def main():
    if "--worker" in sys.argv[1:]:
        return worker_main(sys.argv[1:])
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if "--quadriflow-worker" in argv:
        import bpy

        quadriflow_worker_main(bpy, argv)
        return 0
    blender_main(argv)
    return 0


if __name__ == "__main__":
    if "--worker" in sys.argv[1:]:
        sys.exit(main())
    main()
