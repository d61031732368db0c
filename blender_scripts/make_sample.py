"""The embedded default input: a small mechanical part with sharp features, built from Blender primitives.

A 2 x 1.2 x 0.6 block tessellated as quad grids (about 0.05 spacing) with a cylindrical through hole, a
rectangular slot across its top and a 45 degree chamfer along one top edge: exact boolean modifiers with grid
cutters, applied. The cutters are placed and tessellated so that their cuts fall half-way between the block's
grid lines (near-misses are what make booleans leave slivers), then the n-gons are triangulated and only the
new diagonals flipped to the best triangles. The result is checked (closed, manifold, smallest angle >= 1
degree; otherwise rebuilt with a slightly different cell): a genus-1 triangle mesh of about 8.3k triangles at
the default cell, room for the cross field, with sharp feature curves (block edges, chamfer borders, hole
rims, slot edges).

Use from a Blender script:  ``import make_sample; obj = make_sample.make_sample()``
(the folder of this file on sys.path), or run it: ``blender -b --python make_sample.py -- OUT.blend``.
"""

import sys

import bmesh
import bpy
import numpy as np

SAMPLE_NAME = "TMeshSample"
MIN_ANGLE_DEGREES = 1.0  # smallest triangle angle accepted in the sample


def _grid_box_bmesh(bm, lo, hi, counts):
    """Adds a closed box [lo, hi] made of six quad grids with ``counts`` cells per axis (welded, outward
    normals)."""
    size = [hi[a] - lo[a] for a in range(3)]
    new_verts = []
    # (axis of the normal, side): each face is a grid in the plane of the two other axes.
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for side in (lo[axis], hi[axis]):
            res = bmesh.ops.create_grid(bm, x_segments=counts[u], y_segments=counts[v], size=0.5)
            verts = res["verts"]
            for vert in verts:
                p = [0.0, 0.0, 0.0]
                p[u] = lo[u] + (vert.co.x + 0.5) * size[u]
                p[v] = lo[v] + (vert.co.y + 0.5) * size[v]
                p[axis] = side
                vert.co = p
            new_verts.extend(verts)
    bmesh.ops.remove_doubles(bm, verts=new_verts, dist=1e-4 * min(size))
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces)


def _object_from_bmesh(name, bm, collection):
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    obj = bpy.data.objects.new(name, me)
    collection.objects.link(obj)
    return obj


def _box_object(name, lo, hi, counts, collection):
    bm = bmesh.new()
    _grid_box_bmesh(bm, lo, hi, counts)
    return _object_from_bmesh(name, bm, collection)


def _cylinder_object(name, radius, z_lo, z_hi, z_count, centre, cell, collection):
    bm = bmesh.new()
    segments = max(8, int(round(2.0 * np.pi * radius / cell)))
    depth = z_hi - z_lo
    bmesh.ops.create_cone(
        bm, cap_ends=True, cap_tris=False, segments=segments, radius1=radius, radius2=radius, depth=depth
    )
    side = [e for e in bm.edges if abs(e.verts[0].co.z - e.verts[1].co.z) > 0.5 * depth]
    if z_count > 1:
        bmesh.ops.subdivide_edges(bm, edges=side, cuts=z_count - 1, use_grid_fill=True)
    bmesh.ops.translate(bm, vec=(centre[0], centre[1], 0.5 * (z_lo + z_hi)), verts=bm.verts)
    return _object_from_bmesh(name, bm, collection)


class _Grid:
    """The block's grid along one axis: lines at lo + k h. ``mid`` snaps a coordinate to the nearest line
    half-way between two grid lines, so a cut there never runs close to (but not on) a grid line, which is
    what makes the exact boolean leave slivers."""

    def __init__(self, lo, length, count):
        self.lo, self.count, self.h = lo, count, length / count

    def mid(self, x):
        k = int(round((x - self.lo) / self.h - 0.5))
        return self.lo + (min(max(k, 0), self.count - 1) + 0.5) * self.h


def make_sample(collection=None, name=SAMPLE_NAME, cell=0.05):
    """Builds the sample part, links it to ``collection`` (default: the scene collection) and returns it.
    ``cell`` is the target edge length of the tessellation (the part is 2 x 1.2 x 0.6). The cutter objects
    are removed again; the returned object has no modifiers and only triangles, and is a closed manifold.

    The exact boolean occasionally leaves an open or non-manifold result, or a triangle with an angle below
    MIN_ANGLE_DEGREES, for an unlucky combination of grid sizes; the part is then rebuilt with a slightly different cell (a few percent), which is checked again."""
    if collection is None:
        collection = bpy.context.scene.collection
    errors = []
    for attempt in range(6):
        try:
            return _build(collection, name, cell * (1.0 + 0.037 * attempt))
        except _BadResult as exc:
            errors.append(str(exc))
    raise RuntimeError("make_sample: no closed manifold result: " + "; ".join(errors))


class _BadResult(RuntimeError):
    pass


def _build(collection, name, cell):
    """One attempt of make_sample.

    Every cutter is tessellated so that its cuts and its own grid lines fall half-way between the block's
    grid lines, and its grid lines cross the block's faces half-way between two of its own lines."""
    lx, ly, lz = 2.0, 1.2, 0.6
    nz = max(4, int(round(lz / cell)))
    ny = 2 * nz  # same spacing in y and z, so the 45 degree chamfer meets both grids half-way
    nx = max(4, int(round(lx / cell)))
    gx, gy, gz = _Grid(-lx / 2, lx, nx), _Grid(-ly / 2, ly, ny), _Grid(-lz / 2, lz, nz)
    hx, h = gx.h, gy.h
    block = _box_object(name, (-lx / 2, -ly / 2, -lz / 2), (lx / 2, ly / 2, lz / 2), (nx, ny, nz), collection)

    # Through hole: rings half-way across the top and bottom planes.
    # Centre on grid lines and radius of a whole number of cells plus one half: the rim's extreme points
    # (where it runs along a grid line) fall half-way between lines instead of touching one.
    cx, cy = gx.lo + round((-0.43 - gx.lo) / hx) * hx, gy.lo + round((0.02 - gy.lo) / h) * h
    radius = (round(0.28 / hx - 0.5) + 0.5) * hx
    hole = _cylinder_object(
        name + "_hole", radius, -lz / 2 - 1.5 * h, lz / 2 + 1.5 * h, nz + 3, (cx, cy), cell, collection
    )

    # Slot across the top (along y): walls and floor half-way between block grid lines.
    x0, x1, zf = gx.mid(0.37), gx.mid(0.69), gz.mid(0.1)
    z_cells = int(np.ceil((lz / 2 - zf) / h)) + 1
    slot = _box_object(
        name + "_slot",
        (x0, -ly / 2 - 1.5 * h, zf),
        (x1, ly / 2 + 1.5 * h, zf + z_cells * h),
        (max(1, int(round((x1 - x0) / hx))), ny + 3, z_cells),
        collection,
    )

    # 45 degree chamfer of the front top edge (y = -ly/2, z = lz/2), legs d on both faces, half-way lines.
    d = gy.mid(-ly / 2 + 0.125) + ly / 2
    s = d * np.sqrt(2.0)  # width of the chamfer face
    k = max(0, int(round(s / (2.0 * cell) - 0.5)))
    hu = s / (2 * k + 1)  # the chamfer face's borders fall half-way between the cutter's lines
    nu = 2 * (k + 2)
    thickness = 0.4
    chamfer = _box_object(
        name + "_chamfer",
        (-lx / 2 - 1.5 * hx, -0.5 * nu * hu, -0.5 * thickness),
        (lx / 2 + 1.5 * hx, 0.5 * nu * hu, 0.5 * thickness),
        (nx + 3, nu, 1),
        collection,
    )
    normal = np.array((0.0, -1.0, 1.0)) / np.sqrt(2.0)  # outward diagonal: the cutter's local +z
    face_mid = np.array((0.0, -ly / 2 + d / 2, lz / 2 - d / 2))
    chamfer.rotation_euler = (np.radians(45.0), 0.0, 0.0)
    chamfer.location = tuple(face_mid + normal * thickness / 2)
    cutters = (hole, slot, chamfer)
    for cutter in cutters:
        mod = block.modifiers.new("cut_" + cutter.name, "BOOLEAN")
        mod.operation = "DIFFERENCE"
        mod.solver = "EXACT"
        mod.object = cutter
        cutter.hide_render = True
        cutter.hide_viewport = True

    depsgraph = bpy.context.evaluated_depsgraph_get()
    depsgraph.update()
    evaluated = block.evaluated_get(depsgraph)
    applied = bpy.data.meshes.new_from_object(evaluated)
    for cutter in cutters:
        me = cutter.data
        bpy.data.objects.remove(cutter, do_unlink=True)
        bpy.data.meshes.remove(me)
    old = block.data
    block.modifiers.clear()
    block.name = name
    # Merging the near-coincident vertices the hole's rim leaves must not break manifoldness: check, and
    # fall back to a smaller merge distance if it would.
    for merge in (0.2, 0.1, 0.0):
        candidate = applied.copy()
        triangulate_clean(candidate, merge * cell)
        tri = triangulated(candidate, name)
        bpy.data.meshes.remove(candidate)
        _, _, _, boundary, nonmanifold, _ = topology(tri)
        if boundary == 0 and nonmanifold == 0 and min_angle_degrees(tri) >= MIN_ANGLE_DEGREES:
            break
        bpy.data.meshes.remove(tri)
    else:
        bpy.data.meshes.remove(applied)
        bpy.data.objects.remove(block, do_unlink=True)
        bpy.data.meshes.remove(old)
        raise _BadResult("cell %g: open, non-manifold or degenerate result" % cell)
    block.data = tri
    bpy.data.meshes.remove(applied)
    bpy.data.meshes.remove(old)
    return block


def triangulate_clean(mesh, merge_distance):
    """Merges the near-coincident vertices the booleans leave (the hole's rim passing close to grid vertices),
    triangulates the planar n-gons, flips only the new diagonals to the best triangles and then rotates the
    longest edge of any remaining zero-area triangle (collinear n-gon vertices along a cut) if it is such a
    diagonal. The n-gons' own edges, hence every sharp edge, stay as they are."""
    bm = bmesh.new()
    bm.from_mesh(mesh)
    if merge_distance > 0:
        bmesh.ops.remove_doubles(bm, verts=bm.verts[:], dist=merge_distance)
    bmesh.ops.dissolve_degenerate(bm, dist=1e-6, edges=bm.edges[:])
    res = bmesh.ops.triangulate(bm, faces=bm.faces[:], quad_method="FIXED", ngon_method="EAR_CLIP")
    diagonals = set(res["edges"])
    bmesh.ops.beautify_fill(bm, faces=res["faces"], edges=res["edges"])
    diagonals = {e for e in bm.edges if e.tag or e in diagonals}
    for _ in range(3):
        flips = []
        for face in bm.faces:
            if _min_angle(face) < np.radians(1.0):
                longest = max(face.edges, key=lambda e: e.calc_length())
                if longest in diagonals and longest.is_manifold:
                    flips.append(longest)
        if not flips:
            break
        bmesh.ops.rotate_edges(bm, edges=list(set(flips)), use_ccw=False)
        diagonals = {e for e in bm.edges if e.is_valid}  # rotated edges are new; all interior to n-gons
    bm.to_mesh(mesh)
    bm.free()
    mesh.update()


def _min_angle(face):
    return min(loop.calc_angle() for loop in face.loops)


def triangulated(mesh, name):
    """A triangle-only copy of ``mesh`` through loop_triangles (Blender's manifold-preserving triangulation)."""
    mesh.calc_loop_triangles()
    nv, nt = len(mesh.vertices), len(mesh.loop_triangles)
    co = np.empty(nv * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    tris = np.empty(nt * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tris)
    out = bpy.data.meshes.new(name)
    out.vertices.add(nv)
    out.loops.add(3 * nt)
    out.polygons.add(nt)
    out.vertices.foreach_set("co", co)
    out.loops.foreach_set("vertex_index", tris)
    out.polygons.foreach_set("loop_start", np.arange(0, 3 * nt, 3, dtype=np.int32))
    out.polygons.foreach_set("loop_total", np.full(nt, 3, dtype=np.int32))
    out.update(calc_edges=True)
    return out


def min_angle_degrees(mesh):
    """Smallest corner angle over the triangles of a triangle-only mesh, in degrees."""
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3).astype(np.float64)
    tri = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", tri)
    p = co[tri.reshape(-1, 3)]
    worst = 180.0
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        cos = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
        worst = min(worst, float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).min()))
    return worst


def topology(mesh):
    """(V, E, F, boundary_edges, nonmanifold_edges, euler) of a mesh, computed from its loops."""
    loop_edge = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("edge_index", loop_edge)
    per_edge = np.bincount(loop_edge, minlength=len(mesh.edges))
    v, e, f = len(mesh.vertices), len(mesh.edges), len(mesh.polygons)
    return v, e, f, int(np.sum(per_edge == 1)), int(np.sum(per_edge > 2)), v - e + f


def main(argv):
    bpy.ops.wm.read_homefile(use_empty=True)
    obj = make_sample()
    v, e, f, boundary, nonmanifold, euler = topology(obj.data)
    print("sample: V=%d E=%d F=%d boundary=%d nonmanifold=%d euler=%d" % (v, e, f, boundary, nonmanifold, euler))
    if argv:
        bpy.ops.wm.save_as_mainfile(filepath=argv[0])


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else [])
