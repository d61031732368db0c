"""Headless T-mesh layout job (the operator's code path, without a UI).

    blender --background --factory-startup --python-exit-code 1 --python blender_scripts/run_layout.py -- \\
        [--input FILE.obj [FILE.obj ...] | --input-list TXT | --sample] --out DIR [--until STAGE] [options]

For each input it imports the mesh (or builds the embedded sample part, see make_sample.py), sets the Scene's
T-mesh settings from the options, runs ``operators.execute_layout`` (what the operator's execute runs) and
writes into DIR (one sub-folder per input in a batch: several inputs, or --input-list):
  result.blend  the scene with the source and the result object "<name>_tmesh"
  result.png    Workbench render, flat colours per patch (tmesh_patch) on the fine quad mesh object when it
                exists, or, before the tmesh stage, grey with feature-edge faces orange and faces at
                singularities red (index > 0) / blue (< 0)
  layout.json   res.to_json()
  report.txt    res.report (also printed)
A batch runs each input as a Dask task in a child Blender process (batch.py; an embedded LocalCluster, or the
cluster of --scheduler), so a crash in native code fails that input only, unless --in-process runs them one after
the other in this process; DIR/batch.json sums up the status, stages and statistics of all (docs/batch.md).
Exits with 1 (and the message on stderr) if any input fails.
"""

import argparse
import os
import sys
import time

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ADDON_PARENT = os.path.join(os.path.dirname(HERE), "addon")
for _path in (HERE, ADDON_PARENT):
    if _path not in sys.path:
        sys.path.insert(0, _path)

import batch  # noqa: E402  (needs the path set above)
import make_sample  # noqa: E402
import tmesh_layout  # noqa: E402
from tmesh_layout import job, mesh_io, operators, options_map  # noqa: E402


def _preset(argv):
    """(--preset's value or None, the settings the options default to: the preset's or the defaults)."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--preset", choices=tuple(options_map.PRESET_IDS))
    known, _ = pre.parse_known_args(argv)
    return known.preset, options_map.preset_values(known.preset) if known.preset else options_map.normalized({})


def parse_args(argv):
    preset, d = _preset(argv)
    p = argparse.ArgumentParser(prog="run_layout.py", description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--input", nargs="+", metavar="FILE", help="OBJ file(s); several = batch")
    src.add_argument("--input-list", metavar="TXT",
                     help="text file with one OBJ path per line, # comments (a batch, even of one input)")
    src.add_argument("--sample", action="store_true", help="use the embedded sample part (make_sample.py)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--preset", choices=tuple(options_map.PRESET_IDS),
                   help="the add-on's built-in preset the options below start from (default: the defaults)")
    p.add_argument("--until", default=d["until"], choices=("ALL",) + options_map.STAGES, help="last stage to run")

    def valid(key, text=""):  # the help of a numeric setting, with its range from the native module
        return (text + "; " if text else "") + "valid: " + options_map.NATIVE_RANGES[key]["text"]

    p.add_argument("--no-repair", dest="repair", action="store_false", help="reject meshes needing repair")
    p.add_argument("--sharp-angle", type=float, default=d["sharp_angle_degrees"],
                   help=valid("sharp_angle_degrees", "degrees"))
    p.add_argument("--sharp-contrast", type=float, default=d["sharp_contrast"], help=valid("sharp_contrast"))
    p.add_argument("--ridge-threshold", type=float, default=d["ridge_threshold"], help=valid("ridge_threshold"))
    p.add_argument("--salient-weight", type=float, default=d["salient_weight"], help=valid("salient_weight"))
    p.add_argument("--param-unit", type=float, default=d["param_unit"],
                   help=valid("param_unit", "in mean edge lengths"))
    p.add_argument("--min-triangles", type=int, default=d["min_triangles"],
                   help=valid("min_triangles", "refine a copy of a coarser mesh (or part) to this many triangles"))
    p.add_argument("--remesh", default=d["remesh"], choices=options_map.REMESH_POLICIES,
                   help="isotropic remeshing of a copy, feature curves kept: auto (a mesh of slivers, or a "
                   "layout that fails or leaves holes on the given triangles), always, never")
    p.add_argument("--max-stiffening", type=int, default=d["max_stiffening"], help=valid("max_stiffening"))
    p.add_argument("--no-feature-curves", dest="feature_curves", action="store_false",
                   help="sharp and marked edges are no curves the patches follow")
    p.add_argument("--no-align", dest="align_singularities", action="store_false",
                   help="no singularity alignment (one parametrization solve)")
    p.add_argument("--align-aspect", type=float, default=d["align_aspect"],
                   help=valid("align_aspect", "alignment: smallest ratio distance / mismatch of an aligned pair"))
    p.add_argument("--max-aspect", type=float, default=d["max_aspect"],
                   help=valid("max_aspect", "optimization: patch aspect bound"))
    p.add_argument("--max-error", type=float, default=d["max_error"],
                   help=valid("max_error", "optimization: patch error bound, fraction of the diagonal"))
    p.add_argument("--target-patches", type=int, default=d["target_patches"],
                   help=valid("target_patches", "optimization: at most this many patches"))
    p.add_argument("--max-patch-area", type=float, default=d["max_patch_area"],
                   help=valid("max_patch_area", "optimization: bound on the patch area, model units squared"))
    p.add_argument("--fit-level", type=int, default=d["fit_level"],
                   help=valid("fit_level", "surface fit control mesh: 0 = the T-mesh, 1 = its first Catmull-Clark "
                              "refinement"))
    p.add_argument("--no-marked-sharp", dest="use_marked_sharp", action="store_false")
    p.add_argument("--marked-seams", dest="use_marked_seams", action="store_true")
    p.add_argument("--marked-creases", dest="use_marked_creases", action="store_true")
    p.add_argument("--texture-size", type=int, default=d["texture_size"],
                   help="pixels of the square texture the patch UVs are packed for")
    p.add_argument("--uv-margin", type=float, default=d["uv_margin"],
                   help="pixels of that texture between patch islands and from the border")
    p.add_argument("--polygons", action="store_true", help="result keeps the source polygons (default: triangles)")
    p.add_argument("--resolution", default="640x480", help="render size WxH")
    p.add_argument("--no-render", dest="render", action="store_false", help="skip result.png")
    p.add_argument("--sample-cell", type=float, default=0.05, help="edge length of the sample part")
    p.add_argument(
        "--in-process",
        action="store_true",
        help="batch: run all inputs one after the other in this Blender process (default: each in a child Blender "
        "process, a Dask task, so a crash in native code fails only that input)",
    )
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="batch: run the inputs on the workers of this Dask scheduler (its address, or the file of "
                   "dask-scheduler --scheduler-file; default: an embedded LocalCluster)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="batch: worker processes of the embedded LocalCluster (default: one per core)")
    p.add_argument("--resume", action="store_true",
                   help="batch: skip the inputs whose outputs in DIR/<input>/ are complete")
    # The on/off flags start from the preset's values too.
    p.set_defaults(**{key: d[key] for key in ("repair", "feature_curves", "align_singularities", "use_marked_sharp",
                                              "use_marked_seams", "use_marked_creases")},
                   polygons=d["result_topology"] == "POLYGONS")
    return p.parse_args(argv)


def child_argv(args, path, out_dir=None):
    """The command line of a child run for one input, with this run's options (no --out if out_dir is None)."""
    argv = ["--input", path, "--until", args.until, "--sharp-angle", repr(args.sharp_angle),
            "--sharp-contrast", repr(args.sharp_contrast),
            "--ridge-threshold", repr(args.ridge_threshold), "--salient-weight", repr(args.salient_weight),
            "--param-unit", repr(args.param_unit), "--min-triangles", str(args.min_triangles),
            "--remesh", args.remesh,
            "--max-stiffening", str(args.max_stiffening),
            "--align-aspect", repr(args.align_aspect),
            "--max-aspect", repr(args.max_aspect), "--max-error", repr(args.max_error),
            "--target-patches", str(args.target_patches), "--texture-size", str(args.texture_size),
            "--uv-margin", repr(args.uv_margin), "--max-patch-area", repr(args.max_patch_area),
            "--fit-level", str(args.fit_level),
            "--resolution", args.resolution] + (["--out", out_dir] if out_dir is not None else [])
    flags = ((not args.repair, "--no-repair"), (not args.use_marked_sharp, "--no-marked-sharp"),
             (args.use_marked_seams, "--marked-seams"), (args.use_marked_creases, "--marked-creases"),
             (args.polygons, "--polygons"), (not args.render, "--no-render"),
             (not args.align_singularities, "--no-align"), (not args.feature_curves, "--no-feature-curves"))
    return argv + [flag for on, flag in flags if on] + (["--preset", args.preset] if args.preset else [])


def child_command(args, path):
    """The command of a child Blender that runs one input with this run's options; batch.run_asset adds --out."""
    return [bpy.app.binary_path, "--background", "--factory-startup", "--python-exit-code", "1", "--python",
            os.path.abspath(__file__), "--"] + child_argv(args, path)


def settings_from_args(args):
    """The settings: the preset's (or the defaults) with the options' values."""
    base = options_map.preset_values(args.preset) if args.preset else {}
    return options_map.normalized(
        {
            **base,
            "until": args.until,
            "repair": args.repair,
            "sharp_angle_degrees": args.sharp_angle,
            "sharp_contrast": args.sharp_contrast,
            "feature_curves": args.feature_curves,
            "ridge_threshold": args.ridge_threshold,
            "salient_weight": args.salient_weight,
            "param_unit": args.param_unit,
            "min_triangles": args.min_triangles,
            "remesh": args.remesh,
            "max_stiffening": args.max_stiffening,
            "align_singularities": args.align_singularities,
            "align_aspect": args.align_aspect,
            "max_aspect": args.max_aspect,
            "max_error": args.max_error,
            "target_patches": args.target_patches,
            "texture_size": args.texture_size,
            "uv_margin": args.uv_margin,
            "max_patch_area": args.max_patch_area,
            "fit_level": args.fit_level,
            "use_marked_sharp": args.use_marked_sharp,
            "use_marked_seams": args.use_marked_seams,
            "use_marked_creases": args.use_marked_creases,
            "result_topology": "POLYGONS" if args.polygons else "TRIANGLES",
        }
    )


def ensure_registered():
    if not hasattr(bpy.types.Scene, "tmesh_layout"):
        tmesh_layout.register()


def load_input(path, sample_cell):
    """Empty scene + the input object, made active and selected. Returns the object."""
    bpy.ops.wm.read_homefile(use_empty=True)
    ensure_registered()
    if path is None:
        obj = make_sample.make_sample(cell=sample_cell)
    else:
        if not os.path.isfile(path):
            raise FileNotFoundError("input file not found: %s" % path)
        before = set(bpy.data.objects)
        # Identity axes: the vertex coordinates stay those of the file (layout.json refers to them).
        bpy.ops.wm.obj_import(filepath=path, forward_axis="Y", up_axis="Z")
        new = [o for o in bpy.data.objects if o not in before and o.type == "MESH"]
        if len(new) != 1:
            raise ValueError("%s: expected one mesh object, the importer made %d" % (path, len(new)))
        obj = new[0]
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj


def apply_settings(scene, settings):
    props = scene.tmesh_layout
    for key, value in settings.items():
        setattr(props, key, value)


class ProgressPrinter:
    """Prints each stage once with its start time (the job's progress callback)."""

    def __init__(self):
        self.stage = None
        self.start = time.time()

    def __call__(self, stage, fraction):
        if stage != self.stage:
            self.stage = stage
            print("  [%6.2fs] %s" % (time.time() - self.start, stage), flush=True)
        return True


def run_one(path, out_dir, settings, args):
    """Runs one input; returns the native result. Raises on failure."""
    os.makedirs(out_dir, exist_ok=True)
    source = load_input(path, args.sample_cell)
    scene = bpy.context.scene
    apply_settings(scene, settings)
    messages = []
    outcome = {}
    status = operators.execute_layout(
        bpy.context, lambda kind, msg: messages.append((set(kind), msg)), ProgressPrinter(), outcome
    )
    for kind, msg in messages:
        print("%s: %s" % ("/".join(sorted(kind)), msg))
    if status != {"FINISHED"}:
        raise RuntimeError(str(outcome.get("error", "the layout operator was cancelled")))
    result = outcome["result_object"]
    res = outcome["native_result"]
    with open(os.path.join(out_dir, "layout.json"), "w") as f:
        f.write(res.to_json())
    with open(os.path.join(out_dir, "report.txt"), "w") as f:
        f.write(res.report)
    print(res.report)
    colour_result(result)
    shown = result
    for quads in job.find_quad_objects(source.name):
        colour_result(quads)
        if quads.data.attributes.get(mesh_io.ATTR_PATCH) is not None:
            shown = quads  # the exact patch layout (the triangles only approximate patch borders)
    if args.render:
        render(scene, [o for o in (source, result) if o is not shown], shown, os.path.join(out_dir, "result.png"),
               args.resolution)
    # save_as_mainfile rejects a relative path ("--out out/x")
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(os.path.join(out_dir, "result.blend")), check_existing=False)
    return res


# ---- picture ----


def _palette(ids):
    """Distinct, deterministic colours per integer id (golden-ratio hues), grey for -1."""
    ids = np.asarray(ids, dtype=np.int64)
    h = (ids * 0.618033988749895) % 1.0
    s = 0.55 + 0.35 * ((ids * 7) % 3) / 2.0
    v = 0.95 - 0.25 * ((ids * 11) % 2)
    i = np.floor(h * 6.0).astype(np.int64) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    r = np.choose(i, [v, q, p, p, t, v])
    g = np.choose(i, [t, v, v, q, p, p])
    b = np.choose(i, [p, p, t, v, v, q])
    rgba = np.stack([r, g, b, np.ones_like(r)], axis=1)
    rgba[ids < 0] = (0.6, 0.6, 0.6, 1.0)
    return rgba


def colour_result(obj):
    """Face colours on the result (attribute tmesh_color, active for Workbench's 'VERTEX' colour type)."""
    me = obj.data
    n_poly = len(me.polygons)
    patch = me.attributes.get(mesh_io.ATTR_PATCH)
    if patch is not None:
        ids = np.empty(n_poly, dtype=np.int32)
        patch.data.foreach_get("value", ids)
        mesh_io.write_face_colors(me, _palette(ids))
        return
    rgba = np.tile(np.array([0.75, 0.75, 0.75, 1.0], dtype=np.float32), (n_poly, 1))
    loop_face = mesh_io.loop_faces(me)
    loop_edge = np.empty(len(me.loops), dtype=np.int32)
    me.loops.foreach_get("edge_index", loop_edge)
    sharp = np.empty(len(me.edges), dtype=bool)
    me.edges.foreach_get("use_edge_sharp", sharp)
    feature_face = np.zeros(n_poly, dtype=bool)
    feature_face[loop_face[sharp[loop_edge]]] = True
    rgba[feature_face] = (1.0, 0.55, 0.1, 1.0)
    sing = me.attributes.get(mesh_io.ATTR_SINGULARITY)
    if sing is not None:
        values = np.empty(len(me.vertices), dtype=np.float32)
        sing.data.foreach_get("value", values)
        loop_vert = np.empty(len(me.loops), dtype=np.int32)
        me.loops.foreach_get("vertex_index", loop_vert)
        v = values[loop_vert]
        rgba[loop_face[v > 0]] = (0.9, 0.1, 0.1, 1.0)
        rgba[loop_face[v < 0]] = (0.1, 0.3, 0.95, 1.0)
    mesh_io.write_face_colors(me, rgba)


def render(scene, hidden, result, path, resolution):
    """Workbench render of ``result`` (flat colours from its active colour attribute); ``hidden`` objects
    are left out of the picture (they occupy the same space)."""
    from mathutils import Vector

    width, height = (int(v) for v in resolution.lower().split("x"))
    for obj in hidden:
        obj.hide_render = True
    corners = [result.matrix_world @ Vector(c) for c in result.bound_box]
    lo = Vector([min(c[i] for c in corners) for i in range(3)])
    hi = Vector([max(c[i] for c in corners) for i in range(3)])
    centre = (lo + hi) * 0.5
    diag = max((hi - lo).length, 1e-6)

    cam_data = bpy.data.cameras.new("tmesh_camera")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = diag * 1.05
    cam_data.clip_end = diag * 10.0
    cam = bpy.data.objects.new("tmesh_camera", cam_data)
    scene.collection.objects.link(cam)
    direction = Vector((0.9, -1.3, 1.0)).normalized()
    cam.location = centre + direction * diag * 2.0
    cam.rotation_euler = (-direction).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam

    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x = width
    scene.render.resolution_y = height
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = path
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "VERTEX"
    shading.show_object_outline = True
    shading.show_cavity = False
    bpy.ops.render.render(write_still=True)


def read_inputs(args):
    """The inputs (None: the sample) and whether they are a batch; a usage error for options that need one."""
    if args.sample:
        inputs = [None]
    elif args.input_list:
        with open(args.input_list) as f:
            inputs = [line.strip() for line in f if line.strip() and not line.startswith("#")]
    else:
        inputs = list(args.input)
    is_batch = args.input_list is not None or len(inputs) > 1
    usage = None
    if not is_batch and (args.scheduler or args.workers or args.resume):
        usage = "--scheduler, --workers and --resume are for a batch (several inputs or --input-list)"
    elif args.in_process and (args.scheduler or args.workers):
        usage = "--scheduler and --workers run on Dask, --in-process in this process: not both"
    elif args.scheduler and args.workers:
        usage = "--workers is the size of the embedded cluster; the workers of --scheduler are started with it"
    elif args.workers is not None and args.workers < 1:
        usage = "--workers must be >= 1"
    labels = [batch.label_of(path) for path in inputs]
    clash = sorted({label for label in labels if labels.count(label) > 1})
    if is_batch and clash:
        usage = "inputs with the same file name would share DIR/<name>/: %s" % ", ".join(clash)
    if usage:
        raise SystemExit("run_layout.py: error: " + usage)
    return inputs, is_batch


def main(argv):
    args = parse_args(argv)
    try:
        settings = settings_from_args(args)
    except (ValueError, KeyError) as exc:  # a value outside its range: a usage error naming the setting
        raise SystemExit("run_layout.py: error: %s" % exc) from None
    inputs, is_batch = read_inputs(args)
    if not is_batch:
        label = batch.label_of(inputs[0])
        print("== tmesh layout: %s -> %s" % (label, args.out), flush=True)
        try:
            run_one(inputs[0], args.out, settings, args)
            return 0
        except (ValueError, RuntimeError, OSError, KeyError) as exc:  # the native errors derive from these
            print("ERROR: %s: %s" % (label, exc), file=sys.stderr, flush=True)
        except tmesh_layout.job.native_module().CancelledError as exc:
            print("ERROR: %s: cancelled: %s" % (label, exc), file=sys.stderr, flush=True)
        print("FAILED: %s" % label, file=sys.stderr, flush=True)
        return 1

    def in_process(path, out_dir):
        print("== tmesh layout: %s -> %s" % (batch.label_of(path), out_dir), flush=True)
        res = run_one(path, out_dir, settings, args)
        return {"stages": res.stages, "stats": res.stats, "warnings": list(res.warnings)}

    paths = [os.path.abspath(path) for path in inputs]  # the workers' current folders differ
    jobs = [(batch.label_of(path), path, child_command(args, path)) for path in paths]
    doc = batch.run_batch(jobs, args.out, args.render, resume=args.resume, scheduler=args.scheduler,
                          workers=args.workers, in_process=in_process if args.in_process else None)
    if doc["failures"]:
        print("FAILED: %s" % ", ".join(doc["failures"]), file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []))
