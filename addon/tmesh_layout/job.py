"""One T-mesh layout job in three steps, shared by the operator (modal and synchronous), the headless scripts
and the tests:

1. ``prepare_job`` (main thread): reads the evaluated mesh of the source object into numpy arrays, the marked
   edges and the native options. The source object and its mesh are only read.
2. ``Job.run`` (any thread): calls ``_native.run``; touches no Blender data, so it may run on a worker thread.
3. ``Job.write_result`` (main thread): creates the result object "<source>_tmesh" in the source's collection
   (by default a triangulated copy of the evaluated mesh, one polygon per triangle; with result_topology
   "POLYGONS" a copy keeping the source polygons), writes every array the native stages produced, and then
   replaces an older result of the same source.
"""

import json
import threading

import hashlib

import bpy
import numpy as np

from . import mesh_io, options_map, packing, uv_pack

RESULT_SUFFIX = "_tmesh"
QUADS_SUFFIX = "_tmesh_quads"
FIT_SUFFIX = "_tmesh_fit"
PROP_FIT_OF = "tmesh_fit_of"
PROP_SOURCE = "tmesh_source"
PROP_QUADS_OF = "tmesh_quads_of"
PROP_STATS = "tmesh_stats"
# Last native result per source object name, with the keys of what its early stages depend on (Job.early_key,
# Job.align_key): a rerun with only later settings changed (Align Aspect, Max Aspect, Max Error, ...) reuses its
# parametrization.
_RESULT_CACHE = {}
# Runs started so far: only the latest started run stores its result (a run finishing after a newer one started,
# e.g. on a worker thread, must not replace the newer one's entry).
_RUNS_STARTED = [0]
PROP_STAGES = "tmesh_stages"
PROP_WARNINGS = "tmesh_warnings"
PROP_OPTIONS = "tmesh_options"


class NativeModuleMissing(RuntimeError):
    """The compiled module _native is not next to the add-on (it is built by CMake, see docs/addon.md)."""


def native_module():
    """The compiled module, imported on first use so the add-on registers (and explains) without it."""
    try:
        from . import _native  # noqa: PLC0415 (deliberately lazy)
    except ImportError as exc:
        raise NativeModuleMissing(
            "tmesh_layout: the native module _native is not built (%s); build it with "
            "'cmake -S . -B build && cmake --build build --target _native'" % exc
        ) from exc
    return _native


PROP_PROBLEM = "tmesh_problem"  # on the window manager: the elements the last failed run named (JSON)


def problem_of(context):
    """The elements the last failed run named ({"object", "polygons", "vertices", "message"}), or None."""
    text = context.window_manager.get(PROP_PROBLEM)
    return json.loads(text) if isinstance(text, str) else None


class InputProblem(ValueError):
    """The native module's input error for an object, with its triangles named as Blender polygons
    (mesh_io.name_blender_elements). ``polygons`` and ``vertices`` are the elements it names, as indices of the
    object's own mesh, or empty when its modifiers change the topology (the indices are then of the evaluated
    mesh, and the message says so)."""

    def __init__(self, message, object_name, polygons, vertices):
        super().__init__(message)
        self.object_name = object_name
        self.polygons = polygons
        self.vertices = vertices


def job_errors():
    """Exception types a job raises for a user-facing failure (the operator reports them as errors)."""
    native = native_module()
    return (native.InvalidInputError, native.AlgorithmError, native.CancelledError, ValueError, KeyError, RuntimeError)


class Job:
    """State of one run. ``progress`` (stage, fraction) and ``cancel_requested`` are shared with the worker."""

    def __init__(self, source_name, arrays, features, options, settings, unsupported, material_index, smooth,
                 own_topology=True, corner_normals=None):
        self.source_name = source_name
        # The evaluated mesh has the object's own vertices and polygons (no modifier changed them): indices in
        # messages are the object's.
        self.own_topology = own_topology
        self.arrays = arrays  # mesh_io.MeshArrays of the evaluated source mesh
        self.features = features  # int32 (K, 2) user-marked vertex pairs, or None
        self.options = options
        self.settings = settings
        self.unsupported = unsupported
        self.material_index = material_index  # int32 per source polygon
        self.smooth = smooth  # bool per source polygon: shade smooth
        self.corner_normals = corner_normals  # #T*3 by 3 custom split normals of the triangle corners, or None
        self.result = None
        self.reused = False  # True when run() reused the parametrization of the previous run (see run)
        self.error = None
        self.cancel_requested = False
        self.stage = ""
        self.fraction = 0.0
        self.done = threading.Event()
        self._lock = threading.Lock()

    # -- step 2 --
    def progress(self, stage, fraction):
        """Native progress callback: records the state for the main thread; returns False to cancel."""
        with self._lock:
            self.stage = str(stage)
            self.fraction = float(fraction)
        return not self.cancel_requested

    def progress_state(self):
        with self._lock:
            return self.stage, self.fraction

    def early_key(self):
        """What the stages up to the first fine quads depend on: the mesh, the marked features and their options."""
        h = hashlib.sha1()
        for a in (self.arrays.vertices, self.arrays.triangles, self.features):
            h.update(b"-" if a is None else np.ascontiguousarray(a).tobytes())
        for key in options_map.EARLY_KEYS:
            h.update(repr((key, self.settings[key])).encode())
        return h.hexdigest()

    def align_key(self):
        """The settings of the align stage (with early_key: what the final fine quads depend on)."""
        return repr(tuple((key, self.settings[key]) for key in options_map.ALIGN_KEYS))

    def run(self, progress=None):
        """Runs the native pipeline; ``progress`` replaces the default callback (tests, scripts). Returns the
        native result and raises the native exceptions. When the same mesh ran before with the same early
        settings, only the T-mesh, optimization and fit stages run again, or, when only the alignment settings
        changed too, the alignment and those (``self.reused`` is then True)."""
        native = native_module()
        callback = self.progress if progress is None else progress
        _RUNS_STARTED[0] += 1
        run_number = _RUNS_STARTED[0]
        key = (self.early_key(), self.align_key())
        cached = _RESULT_CACHE.get(self.source_name)
        until = self.settings["until"]
        reached = len(options_map.STAGES) if until == options_map.UNTIL_ALL else options_map.STAGES.index(until)
        from_stage = None
        if cached is not None and cached[0][0] == key[0] and hasattr(native, "rerun"):
            # The cached result may have stopped before the alignment (until = param): then it runs from there.
            aligned_as_asked = "align" in cached[1].stages or not self.settings["align_singularities"]
            if cached[0][1] == key[1] and aligned_as_asked and reached >= options_map.STAGES.index("tmesh"):
                from_stage = "tmesh"
            elif reached >= options_map.STAGES.index("align"):
                from_stage = "align"
        self.reused = False
        if from_stage is not None:
            self.result = native.rerun(cached[1], options=self.options, from_stage=from_stage, progress=callback)
            self.reused = True
        else:
            try:
                self.result = native.run(
                    self.arrays.vertices,
                    self.arrays.triangles,
                    options=self.options,
                    feature_edges=self.features,
                    progress=callback,
                )
            except native.InvalidInputError as exc:
                raise self.input_problem(exc) from exc
        if "fine_quads" in self.result.stats and run_number == _RUNS_STARTED[0]:
            _RESULT_CACHE.clear()  # one entry: the result holds the mesh, the parametrization and the quads
            _RESULT_CACHE[self.source_name] = (key, self.result)
        return self.result

    def input_problem(self, exc):
        """InputProblem for a native input error: its triangles named as polygons of the object."""
        message, polygons, vertices = mesh_io.name_blender_elements(str(exc), self.arrays.tri_poly)
        if not self.own_topology:
            if polygons or vertices:
                message += " (indices of the mesh with its modifiers applied)"
            polygons, vertices = [], []
        return InputProblem(message, self.source_name, polygons, vertices)

    def run_in_thread(self):
        """Starts ``run`` on a worker thread; ``done`` is set when it ends, with ``result`` or ``error``."""

        def work():
            try:
                self.run()
            except Exception as exc:  # handed to the main thread, which re-raises it in take_result()
                self.error = exc
            finally:
                self.done.set()

        thread = threading.Thread(target=work, name="tmesh_layout", daemon=True)
        thread.start()
        return thread

    def take_result(self):
        """After the worker ended: the result, or the worker's exception re-raised on this thread."""
        if self.error is not None:
            raise self.error
        return self.result

    # -- step 3 --
    def write_result(self, context, source):
        """Creates the result object from ``self.result`` and returns it (main thread only)."""
        if self.result is None:
            raise RuntimeError("tmesh_layout: the job has no result to write")
        return write_result_object(context, source, self)


def prepare_job(context, obj, values):
    """Step 1: reads ``obj`` (evaluated, modifiers applied) and maps the settings. Raises ValueError for an
    object that cannot be processed and KeyError/ValueError for bad settings."""
    if obj is None or obj.type != "MESH":
        raise ValueError("tmesh_layout: the active object must be a mesh")
    native = native_module()
    options, settings, unsupported = options_map.to_options(values, native)
    depsgraph = context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        arrays = mesh_io.read_mesh(mesh)
        if arrays.triangles.shape[0] == 0:
            raise ValueError("tmesh_layout: mesh '%s' has no faces" % obj.name)
        features = mesh_io.marked_edges(
            mesh,
            use_sharp=settings["use_marked_sharp"],
            use_seams=settings["use_marked_seams"],
            use_creases=settings["use_marked_creases"],
            crease_threshold=settings["crease_threshold"],
        )
        material_index = np.empty(len(mesh.polygons), dtype=np.int32)
        mesh.polygons.foreach_get("material_index", material_index)
        smooth = np.empty(len(mesh.polygons), dtype=bool)
        mesh.polygons.foreach_get("use_smooth", smooth)
        own_topology = (len(mesh.vertices), len(mesh.polygons)) == (len(obj.data.vertices), len(obj.data.polygons))
        loop_normals = mesh_io.custom_loop_normals(mesh)
        corner_normals = None if loop_normals is None else loop_normals[arrays.tri_loops.reshape(-1)]
    finally:
        evaluated.to_mesh_clear()
    if features.shape[0] == 0:
        features = None
    return Job(obj.name, arrays, features, options, settings, unsupported, material_index, smooth, own_topology,
               corner_normals)


def run_sync(context, obj, values, progress=None):
    """The synchronous path (headless scripts, tests, operator.execute): prepare, run, write.
    Returns (result_object, native_result). Nothing is created when it raises."""
    job = prepare_job(context, obj, values)
    job.run(progress)
    return job.write_result(context, obj), job.result


def clear_cache():
    """Forgets the cached native result (the next run computes every stage)."""
    _RESULT_CACHE.clear()


def _objects_of(prop, source_name):
    return [o for o in bpy.data.objects if o.get(prop) == source_name]


def find_result_objects(source_name):
    """Result objects created from the object named ``source_name``."""
    return _objects_of(PROP_SOURCE, source_name)


def find_quad_objects(source_name):
    """Fine quad mesh objects created from the object named ``source_name``."""
    return _objects_of(PROP_QUADS_OF, source_name)


def _new_object(name, mesh, source, collection):
    """A new object for ``mesh`` in ``collection``, placed like ``source``."""
    obj = bpy.data.objects.new(name, mesh)
    collection.objects.link(obj)
    obj.matrix_world = source.matrix_world.copy()
    return obj


def _quad_object(res, source, collection, triangle_smooth=None, islands=None, colors=False):
    """The fine quad mesh (param stage) as an object, with the patch of each quad (tmesh stage) as INT face
    attribute tmesh_patch and seams between patches, each quad shaded as the source polygon under its centre
    (``triangle_smooth``: per triangle of the result), and the result's packed patch UVs (``islands``) as its active
    TMesh Patches UV map, and with ``colors`` the patch colours; None when the native result has no quads."""
    vertices = getattr(res, "quad_vertices", None)
    faces = getattr(res, "quads", None)
    if vertices is None or faces is None or len(faces) == 0:
        return None
    name = source.name + QUADS_SUFFIX
    mesh = mesh_io.mesh_from_faces(name, vertices, faces)
    quad_patch = getattr(res, "quad_patch", None)
    if quad_patch is not None and len(quad_patch) == len(mesh.polygons):
        mesh_io.write_int_face_attribute(mesh, mesh_io.ATTR_PATCH, quad_patch)
        mesh_io.write_seams_between(mesh, quad_patch)
        if colors:
            mesh_io.write_patch_colors(mesh, quad_patch)
        quad_st = getattr(res, "quad_patch_st", None)
        if islands is not None and quad_st is not None and len(quad_st) == 4 * len(quad_patch):
            uv = islands.place(quad_st, np.repeat(quad_patch, 4))
            mesh_io.make_active_uv(mesh, mesh_io.write_loop_uv(mesh, mesh_io.UV_PATCHES, uv))
    quad_triangle = getattr(res, "quad_triangle", None)
    if triangle_smooth is not None and quad_triangle is not None and len(quad_triangle) == len(mesh.polygons):
        mesh.polygons.foreach_set("use_smooth", np.asarray(triangle_smooth)[quad_triangle])
    return _new_object(name, mesh, source, collection)


def find_fit_objects(source_name):
    """Fitted surface objects created from the object named ``source_name``."""
    return _objects_of(PROP_FIT_OF, source_name)


def _fit_object(res, source, collection, preview_levels=2):
    """The fitted surface (fit stage): the fitted control mesh (the patch of each polygon as attribute
    tmesh_patch), feature edges creased, under a Subdivision Surface modifier (Catmull-Clark, creases on) that shows the limit
    surface the fit was made for; None when the native result has no fit."""
    points = getattr(res, "fit_control_points", None)
    faces = getattr(res, "fit_faces", None)
    if points is None or faces is None or len(faces) == 0:
        return None
    name = source.name + FIT_SUFFIX
    mesh = mesh_io.mesh_from_polygons(name, points, faces)
    face_patch = getattr(res, "fit_face_patch", None)
    if face_patch is None or len(face_patch) != len(faces):
        face_patch = np.arange(len(faces), dtype=np.int32)
    mesh_io.write_int_face_attribute(mesh, mesh_io.ATTR_PATCH, np.asarray(face_patch, dtype=np.int32))
    creases = getattr(res, "fit_creases", None)
    if creases is not None and len(creases):
        mesh_io.write_edge_creases(mesh, creases, 1.0)
    obj = _new_object(name, mesh, source, collection)
    mod = obj.modifiers.new("TMesh Fit", "SUBSURF")
    mod.subdivision_type = "CATMULL_CLARK"
    mod.levels = preview_levels
    mod.render_levels = preview_levels + 1
    if hasattr(mod, "use_creases"):
        mod.use_creases = True
    if hasattr(mod, "use_limit_surface"):
        mod.use_limit_surface = True
    if hasattr(mod, "boundary_smooth"):
        mod.boundary_smooth = "PRESERVE_CORNERS"
    # It lies on top of the result: hidden (eye icon) and out of renders until the user shows it.
    obj.hide_render = True
    try:
        obj.hide_set(True)
    except RuntimeError:  # not in the active view layer
        pass
    return obj


def remove_object(obj):
    mesh = obj.data if obj.type == "MESH" else None
    bpy.data.objects.remove(obj, do_unlink=True)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)


def _source_vertices_first(res):
    """The refined mesh with the source's vertices first, in the source's order, then the new ones (the native mesh is
    in an order of its geometry). Triangles keep their order, so every per-triangle and per-corner array still fits."""
    origin = np.asarray(res.refined_vertex_origin)
    kept = origin >= 0
    order = np.concatenate([np.flatnonzero(kept)[np.argsort(origin[kept], kind="stable")], np.flatnonzero(~kept)])
    new_index = np.empty_like(order)
    new_index[order] = np.arange(len(order))
    return np.asarray(res.refined_vertices)[order], new_index[np.asarray(res.refined_triangles)]


def write_result_object(context, source, job):
    """Builds the result completely, then replaces the older result(s) of ``source`` with it, so a failure
    while writing leaves the scene as it was."""
    res = job.result
    arrays = job.arrays
    settings = job.settings
    name = source.name + RESULT_SUFFIX

    refined = getattr(res, "refined_triangles", None)
    # The source polygon of every triangle the native result refers to (the refined ones where it refined a copy).
    triangle_source = arrays.tri_poly if refined is None else arrays.tri_poly[res.refined_triangle_origin]
    if settings["result_topology"] == "POLYGONS" and refined is None:
        mesh, tri_loops, tri_poly = _polygon_copy(context, source, arrays, name)
    else:
        # One polygon per triangle: per-triangle data maps 1:1; the source polygon is kept as an attribute. A coarse
        # source was refined (or a part of it): the result is the refined mesh, each triangle inside a source one.
        vertices, triangles = arrays.vertices, arrays.triangles
        if refined is not None:
            vertices, triangles = _source_vertices_first(res)
        mesh = mesh_io.mesh_from_triangles(name, vertices, triangles)
        n_tri = triangles.shape[0]
        tri_loops = np.arange(3 * n_tri, dtype=np.int32).reshape(-1, 3)
        tri_poly = np.arange(n_tri, dtype=np.int32)
        mesh_io.write_int_face_attribute(mesh, mesh_io.ATTR_SOURCE_POLYGON, triangle_source)
        for material in source.data.materials:
            mesh.materials.append(material)
        if len(source.data.materials):
            mesh.polygons.foreach_set("material_index", job.material_index[triangle_source])
        mesh.polygons.foreach_set("use_smooth", job.smooth[triangle_source])
        if job.corner_normals is not None and refined is None:
            mesh_io.set_custom_loop_normals(mesh, job.corner_normals)  # result loop 3 t + k = corner k of t

    result = bpy.data.objects.new(name, mesh)
    collections = source.users_collection or (context.scene.collection,)
    collections[0].objects.link(result)
    result.matrix_world = source.matrix_world.copy()
    quads = None
    fit = None
    try:
        islands, texels = _write_arrays(result, mesh, res, settings, tri_loops, tri_poly)
        mesh.update()
        if settings["write_quads"]:
            quads = _quad_object(res, source, collections[0], job.smooth[triangle_source], islands,
                                 settings["write_patch_colors"])
        if settings["write_fit"]:
            fit = _fit_object(res, source, collections[0])
    except Exception:  # do not leave a half-written result behind; the caller reports the error
        for obj in (result, quads, fit):
            if obj is not None:
                remove_object(obj)
        raise

    for old in find_result_objects(source.name) + find_quad_objects(source.name) + find_fit_objects(source.name):
        remove_object(old)
    result.name = name  # free now (unless a user object has it)
    mesh.name = name
    if quads is not None:
        quads.name = quads.data.name = source.name + QUADS_SUFFIX
        quads[PROP_QUADS_OF] = source.name
    if fit is not None:
        fit.name = fit.data.name = source.name + FIT_SUFFIX
        fit[PROP_FIT_OF] = source.name

    stats = dict(res.stats)
    if texels is not None:
        stats["texel_density"] = texels  # pixels per object unit of the patches on the packed texture
    result[PROP_SOURCE] = source.name
    result[PROP_STATS] = json.dumps(stats)
    result[PROP_STAGES] = ",".join(res.stages)
    warnings = list(res.warnings)
    if settings["result_topology"] == "POLYGONS" and refined is not None:
        warnings.append("the result has one polygon per triangle of the refined mesh: a refined mesh cannot keep "
                        "the source polygons (set Min Triangles to 0 to keep them)")
    if job.corner_normals is not None and refined is not None:
        warnings.append("the source's custom normals are not carried over to the refined mesh of the result")
    if job.unsupported:
        warnings.append("options not supported by this native build (ignored): " + ", ".join(job.unsupported))
    scale_warning = non_uniform_scale_warning(source)
    if scale_warning:
        warnings.append(scale_warning)
    result[PROP_WARNINGS] = "\n".join(warnings)
    result[PROP_OPTIONS] = json.dumps(options_map.options_summary(job.options))
    scene_settings = getattr(context.scene, "tmesh_layout", None)
    if scene_settings is not None:
        scene_settings.last_stats = json.dumps(stats)
        scene_settings.last_object = source.name
    return result


def non_uniform_scale_warning(obj, tolerance=1e-4):
    """A warning when the object's world scale differs between axes, else None: the layout is of the mesh in its own
    coordinates (so its patches keep their aspect in object space, not in the scene)."""
    scale = obj.matrix_world.to_scale()
    size = [abs(c) for c in scale]
    if min(size) > 0 and max(size) <= (1 + tolerance) * min(size):
        return None
    return ("the object's scale (%s) is not uniform: the layout is of the mesh in its own coordinates, so the patches' "
            "aspect in the scene differs (apply the scale, Ctrl+A > Scale, to lay out what the scene shows)"
            % ", ".join("%.3g" % c for c in scale))


def _polygon_copy(context, source, arrays, name):
    """A copy of the evaluated source mesh keeping its polygons; checks that its loop triangles are the ones
    the job ran on (the source may have been edited during a modal run)."""
    evaluated = source.evaluated_get(context.evaluated_depsgraph_get())
    mesh = bpy.data.meshes.new_from_object(evaluated)
    mesh.name = name
    copy = mesh_io.read_mesh(mesh)
    if copy.triangles.shape != arrays.triangles.shape or not np.array_equal(copy.triangles, arrays.triangles):
        bpy.data.meshes.remove(mesh)
        raise ValueError("the source mesh '%s' changed during the run; run again" % source.name)
    return mesh, copy.tri_loops, copy.tri_poly


def _write_arrays(obj, mesh, res, settings, tri_loops, tri_poly):
    """Writes the native arrays onto the result; returns the packed patch islands (packing.PatchIslands) of its
    TMesh Patches UVs and their texel density summary (packing.texel_density), or (None, None)."""
    islands = texels = None
    if settings["write_features"] and res.feature_edges is not None:
        mesh_io.write_sharp_edges(mesh, res.feature_edges)
    if settings["write_singularities"] and res.singular_vertices is not None:
        mesh_io.write_singularities(obj, mesh, res.singular_vertices, res.singular_indices)
    triangle_patch = getattr(res, "triangle_patch", None)
    patch_sizes = getattr(res, "patch_sizes", None)
    if triangle_patch is not None:
        n_patches = patch_sizes.shape[0] if patch_sizes is not None else int(np.max(triangle_patch, initial=-1)) + 1
        if settings["write_patches"]:
            mesh_io.write_patches(obj, mesh, triangle_patch, tri_poly, n_patches,
                                  colors=settings["write_patch_colors"])
        corner_patch_uv = getattr(res, "corner_patch_uv", None)
        if settings["write_uvs"] and corner_patch_uv is not None and patch_sizes is not None:
            # The native (s, t) are in parametric units: [0, L] x [0, W] of the patch (tmesh.h).
            padding = settings["uv_margin"] / settings["texture_size"]
            packer = uv_pack.pack_rectangles_blender if settings["uv_packer"] == "BLENDER" else None
            islands = packing.patch_islands(corner_patch_uv, triangle_patch, patch_sizes, padding=padding,
                                            normalized_st=False, packer=packer)
            uv = islands.place(corner_patch_uv, np.repeat(triangle_patch, 3))
            mesh_io.make_active_uv(mesh, mesh_io.write_corner_uv(mesh, mesh_io.UV_PATCHES, uv, tri_loops))
            corner_xyz = mesh_io.vertex_positions(mesh)[mesh_io.loop_vertices(mesh)[tri_loops.reshape(-1)]]
            texels = packing.texel_density(uv, corner_xyz, triangle_patch, settings["texture_size"])
    # After the patch UVs: glTF and FBX number UV maps in their order (TEXCOORD_0 = the packed patches).
    corner_uv = getattr(res, "corner_uv", None)
    if settings["write_uvs"] and corner_uv is not None:
        mesh_io.write_corner_uv(mesh, mesh_io.UV_PARAM, corner_uv, tri_loops)
    return islands, texels


def result_stats(obj):
    """Stats dict of the last run shown for ``obj``: its own (a result object) or its result's; None if none."""
    if obj is None:
        return None
    holder = obj if PROP_STATS in obj else None
    if holder is None:
        results = find_result_objects(obj.name)
        holder = results[0] if results else None
    if holder is None:
        return None
    try:
        return json.loads(holder[PROP_STATS])
    except (TypeError, ValueError):
        return None
