"""Blender-side test helpers: independent topology counts computed straight from a Blender mesh
(not through the add-on's code), mesh builders, an operator-report recorder, the headless script's command."""

import os
import signal
import subprocess

import bpy
import numpy as np
from conftest import SCRIPTS_DIR


class Reports:
    """Stands in for Operator.report: records (types, message)."""

    def __init__(self):
        self.items = []

    def __call__(self, kinds, message):
        self.items.append((set(kinds), message))

    def of(self, kind):
        return [m for k, m in self.items if kind in k]


def topology(mesh):
    """V, E, F (triangles of loop_triangles), Euler characteristic V - E + F and boundary loops of ``mesh``,
    counted from its loops and edges. Euler characteristic uses the polygon count, which equals the
    triangulation's V - E + F because each added diagonal adds one edge and one face."""
    mesh.calc_loop_triangles()
    v, e, f = len(mesh.vertices), len(mesh.edges), len(mesh.polygons)
    loop_edge = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("edge_index", loop_edge)
    per_edge = np.bincount(loop_edge, minlength=e)
    ev = np.empty(2 * e, dtype=np.int32)
    mesh.edges.foreach_get("vertices", ev)
    ev = ev.reshape(-1, 2)
    boundary = ev[per_edge == 1]
    return {
        "vertices": v,
        "edges": e,
        "faces": f,
        "triangles": len(mesh.loop_triangles),
        "euler_characteristic": v - e + f,
        "boundary_loops": count_loops(boundary),
        "nonmanifold_edges": int(np.sum(per_edge > 2)),
    }


def count_loops(edges):
    """Connected components of a set of edges (boundary edges of a manifold mesh form disjoint loops)."""
    if len(edges) == 0:
        return 0
    parent = {}

    def find(a):
        while parent.setdefault(a, a) != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in edges.tolist():
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
    return len({find(a) for a in parent})


def vertex_array(mesh):
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def object_from_pydata(name, verts, faces):
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    make_active(obj)
    return obj


def icosphere(name, levels):
    """A unit icosphere built from arrays (1-to-4 splits, midpoints pushed onto the sphere), as a new active object.
    Unlike bpy.ops.mesh.primitive_uv_sphere_add, whose face numbering changes between Blender sessions, the same
    arrays every time, so the layout of it is reproducible across processes."""
    t = (1.0 + 5.0 ** 0.5) / 2.0
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
             (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    verts = [tuple(c / np.linalg.norm(v) for c in v) for v in verts]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
             (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11),
             (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(levels):
        mid = {}

        def midpoint(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                m = np.add(verts[a], verts[b])
                verts.append(tuple(m / np.linalg.norm(m)))
                mid[key] = len(verts) - 1
            return mid[key]

        new_faces = []
        for a, b, c in faces:
            ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
            new_faces += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new_faces
    return object_from_pydata(name, verts, faces)


def non_manifold_fin(name):
    """Three triangles sharing the edge (0, 1): the smallest non-manifold input, as a new active object."""
    verts = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1)]
    faces = [(0, 1, 2), (1, 0, 3), (0, 1, 4)]
    obj = object_from_pydata(name, verts, faces)
    assert topology(obj.data)["nonmanifold_edges"] == 1
    return obj


def moebius_strip(name, n=24):
    """A Moebius strip of 2 n triangles (no orientation exists, so no repair helps), as a new active object."""
    import math

    verts, faces = [], []
    for i in range(n):
        t = 2 * math.pi * i / n
        for s in (-0.3, 0.3):
            r = 1 + s * math.cos(t / 2)
            verts.append((r * math.cos(t), r * math.sin(t), s * math.sin(t / 2)))
    for i in range(n):
        a, b = 2 * i, 2 * i + 1
        if i + 1 < n:
            c, d = 2 * i + 2, 2 * i + 3
        else:  # the half twist: the last rung joins the first one turned over
            c, d = 1, 0
        faces += [(a, c, b), (b, c, d)]
    return object_from_pydata(name, verts, faces)


def make_active(obj):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)


def import_obj(path):
    before = set(bpy.data.objects)
    bpy.ops.wm.obj_import(filepath=path, forward_axis="Y", up_axis="Z")
    new = [o for o in bpy.data.objects if o not in before]
    assert len(new) == 1, "the OBJ importer made %d objects" % len(new)
    make_active(new[0])
    return new[0]


def scene_state():
    """What a failed run must leave untouched: objects, meshes and their sizes."""
    return (
        sorted(o.name for o in bpy.data.objects),
        sorted((m.name, len(m.vertices), len(m.polygons)) for m in bpy.data.meshes),
    )


def run_layout_command(args):
    """The command that runs blender_scripts/run_layout.py in a background Blender with ``args``."""
    return [bpy.app.binary_path, "--background", "--factory-startup", "--python-exit-code", "1", "--python",
            os.path.join(SCRIPTS_DIR, "run_layout.py"), "--"] + list(args)


def kill_group(proc):
    """SIGKILL to the process group of a running ``proc`` (started with start_new_session=True: it and what it
    started that stayed in its group), then reaps it."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.wait()


def run_captured(cmd, cwd, timeout):
    """Runs ``cmd`` in its own session; returns the CompletedProcess (text). On timeout everything in the session
    is killed and subprocess.TimeoutExpired raised."""
    proc = subprocess.Popen(cmd, cwd=str(cwd), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        kill_group(proc)
        proc.communicate()
        raise
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)
