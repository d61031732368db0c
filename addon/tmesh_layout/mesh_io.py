"""Blender mesh <-> numpy arrays, with foreach_get / foreach_set only (no per-element Python loops).

Conventions shared with the native module:
- triangles come from ``mesh.loop_triangles`` (Blender's own triangulation, which keeps the surface
  manifold); triangle t has corners (loops) ``tri_loops[t]`` and comes from polygon ``tri_poly[t]``;
- per-corner arrays of the native result have row ``3 * t + k`` for corner k of triangle t;
- vertex ids are the mesh's vertex indices.
"""

import re

import bpy
import numpy as np

# Names written on the result object (docs/addon.md lists them).
ATTR_SINGULARITY = "tmesh_singularity"
GROUP_SINGULARITIES = "tmesh_singularities"
ATTR_PATCH = "tmesh_patch"
# Colour per patch (face corners; FBX's vertex colours keep it; see write_patch_colors).
ATTR_PATCH_COLOR = "tmesh_patch_color"
ATTR_SOURCE_POLYGON = "tmesh_source_polygon"
ATTR_COLOR = "tmesh_color"
UV_PARAM = "TMesh Param"
UV_PATCHES = "TMesh Patches"


class MeshArrays:
    """Triangulated view of a Blender mesh.

    vertices  #V by 3 float64 (object space), C-contiguous
    triangles #T by 3 int32 vertex ids (orientation of the source polygons)
    tri_loops #T by 3 int32 loop ids of the triangle corners
    tri_poly  #T int32 source polygon of each triangle
    """

    __slots__ = ("vertices", "triangles", "tri_loops", "tri_poly")

    def __init__(self, vertices, triangles, tri_loops, tri_poly):
        self.vertices = vertices
        self.triangles = triangles
        self.tri_loops = tri_loops
        self.tri_poly = tri_poly


def vertex_positions(mesh):
    """#V by 3 float64 vertex positions (Blender stores float32, so the conversion is exact)."""
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return np.ascontiguousarray(co.reshape(-1, 3), dtype=np.float64)


def read_mesh(mesh):
    """Triangulates through ``mesh.loop_triangles`` and returns MeshArrays."""
    mesh.calc_loop_triangles()
    m = len(mesh.loop_triangles)
    tris = np.empty(m * 3, dtype=np.int32)
    loops = np.empty(m * 3, dtype=np.int32)
    poly = np.empty(m, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tris)
    mesh.loop_triangles.foreach_get("loops", loops)
    mesh.loop_triangles.foreach_get("polygon_index", poly)
    return MeshArrays(vertex_positions(mesh), tris.reshape(-1, 3), loops.reshape(-1, 3), poly)


def custom_loop_normals(mesh):
    """#L by 3 split normals of the loops when the mesh has custom normals (set by the user or a modifier such as
    Weighted Normal), else None."""
    if not mesh.has_custom_normals:
        return None
    mesh.calc_normals_split()
    normals = np.empty(3 * len(mesh.loops), dtype=np.float32)
    mesh.loops.foreach_get("normal", normals)
    return normals.reshape(-1, 3)


def set_custom_loop_normals(mesh, normals):
    """Custom split normals of the loops (#L by 3), with Auto Smooth on as Blender 3.x needs for them."""
    mesh.use_auto_smooth = True
    mesh.normals_split_custom_set(np.asarray(normals, dtype=np.float32).reshape(-1, 3).tolist())


def edge_vertices(mesh):
    """#E by 2 int32 vertex ids of the mesh edges."""
    ev = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", ev)
    return ev.reshape(-1, 2)


def marked_edges(mesh, use_sharp=True, use_seams=False, use_creases=False, crease_threshold=0.5):
    """Vertex pairs (#K by 2 int32) of the edges the user marked sharp / seam / creased (selected kinds)."""
    n = len(mesh.edges)
    marked = np.zeros(n, dtype=bool)
    if use_sharp:
        flags = np.empty(n, dtype=bool)
        mesh.edges.foreach_get("use_edge_sharp", flags)
        marked |= flags
    if use_seams:
        flags = np.empty(n, dtype=bool)
        mesh.edges.foreach_get("use_seam", flags)
        marked |= flags
    if use_creases:
        crease = np.empty(n, dtype=np.float32)
        mesh.edges.foreach_get("crease", crease)
        marked |= crease >= max(float(crease_threshold), 1e-6)
    return np.ascontiguousarray(edge_vertices(mesh)[marked], dtype=np.int32)


def mesh_from_triangles(name, vertices, triangles):
    """A new Blender mesh with one triangle polygon per row of ``triangles`` (polygon t == triangle t,
    loop 3 t + k == corner k), so every per-triangle and per-corner native array maps 1:1 onto it."""
    return mesh_from_faces(name, vertices, triangles)


def _mesh_from_loops(name, vertices, loops, sizes):
    """A new Blender mesh from #V by 3 vertices, the polygons' corners one after the other and their sizes."""
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    me = bpy.data.meshes.new(name)
    me.vertices.add(vertices.shape[0])
    me.loops.add(len(loops))
    me.polygons.add(len(sizes))
    me.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    me.loops.foreach_set("vertex_index", np.asarray(loops, dtype=np.int32))
    starts = np.zeros(len(sizes), dtype=np.int32)
    if len(sizes) > 1:
        starts[1:] = np.cumsum(sizes)[:-1]
    me.polygons.foreach_set("loop_start", starts)
    me.polygons.foreach_set("loop_total", np.asarray(sizes, dtype=np.int32))
    me.update(calc_edges=True)
    return me


def mesh_from_faces(name, vertices, faces):
    """A new Blender mesh from #V by 3 vertices and #F by k faces of k corners each (polygon f == row f,
    loop k f + j == corner j)."""
    faces = np.asarray(faces, dtype=np.int32)
    k = faces.shape[1] if faces.ndim == 2 and faces.size else 3
    faces = faces.reshape(-1, k)
    return _mesh_from_loops(name, vertices, faces.ravel(), np.full(faces.shape[0], k, dtype=np.int32))


def mesh_from_polygons(name, vertices, polygons):
    """A new Blender mesh from #V by 3 vertices and a list of polygons (lists of vertex ids, any sizes)."""
    sizes = np.array([len(p) for p in polygons], dtype=np.int32)
    loops = np.array([v for p in polygons for v in p], dtype=np.int32)
    return _mesh_from_loops(name, vertices, loops, sizes)


def write_edge_creases(mesh, pairs, value=1.0):
    """Sets the subdivision crease of the edges given as vertex pairs (Blender 3.x: MeshEdge.crease; 4.x: the FLOAT
    edge attribute crease_edge). Returns how many were found."""
    idx = EdgeLookup(mesh).find(pairs)
    idx = idx[idx >= 0]
    creases = np.zeros(len(mesh.edges), dtype=np.float32)
    creases[idx] = value
    if bpy.app.version >= (4, 0, 0):
        attr = mesh.attributes.get("crease_edge") or mesh.attributes.new("crease_edge", "FLOAT", "EDGE")
        attr.data.foreach_set("value", creases)
    else:
        mesh.edges.foreach_set("crease", creases)
    return int(idx.shape[0])


def read_edge_creases(mesh):
    """Per-edge subdivision crease (the counterpart of write_edge_creases)."""
    creases = np.zeros(len(mesh.edges), dtype=np.float32)
    if bpy.app.version >= (4, 0, 0):
        attr = mesh.attributes.get("crease_edge")
        if attr is not None:
            attr.data.foreach_get("value", creases)
    else:
        mesh.edges.foreach_get("crease", creases)
    return creases


class EdgeLookup:
    """Maps vertex pairs to edge indices of a mesh (sorted 64-bit keys + binary search)."""

    def __init__(self, mesh):
        ev = edge_vertices(mesh).astype(np.int64)
        self.n = max(len(mesh.vertices), 1)
        keys = np.minimum(ev[:, 0], ev[:, 1]) * self.n + np.maximum(ev[:, 0], ev[:, 1])
        self.order = np.argsort(keys, kind="stable")
        self.keys = keys[self.order]

    def find(self, pairs):
        """Edge index per pair (#K int64), -1 where the mesh has no such edge."""
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        if pairs.shape[0] == 0 or self.keys.shape[0] == 0:
            return np.full(pairs.shape[0], -1, dtype=np.int64)
        q = np.minimum(pairs[:, 0], pairs[:, 1]) * self.n + np.maximum(pairs[:, 0], pairs[:, 1])
        pos = np.searchsorted(self.keys, q)
        pos_c = np.minimum(pos, self.keys.shape[0] - 1)
        found = self.keys[pos_c] == q
        return np.where(found, self.order[pos_c], -1)


def write_sharp_edges(mesh, pairs):
    """Marks the edges given as vertex pairs sharp (others keep their flag). Returns how many were found."""
    idx = EdgeLookup(mesh).find(pairs)
    idx = idx[idx >= 0]
    flags = np.empty(len(mesh.edges), dtype=bool)
    mesh.edges.foreach_get("use_edge_sharp", flags)
    flags[idx] = True
    mesh.edges.foreach_set("use_edge_sharp", flags)
    return int(np.unique(idx).size)


def write_singularities(obj, mesh, vertex_ids, indices):
    """FLOAT point attribute tmesh_singularity (the index, 0 elsewhere) and vertex group tmesh_singularities
    (weight 1 on singular vertices)."""
    vertex_ids = np.asarray(vertex_ids, dtype=np.int64).reshape(-1)
    indices = np.asarray(indices, dtype=np.float64).reshape(-1)
    values = np.zeros(len(mesh.vertices), dtype=np.float32)
    values[vertex_ids] = indices
    attr = _fresh_attribute(mesh, ATTR_SINGULARITY, "FLOAT", "POINT")
    attr.data.foreach_set("value", values)
    old = obj.vertex_groups.get(GROUP_SINGULARITIES)
    if old is not None:
        obj.vertex_groups.remove(old)
    group = obj.vertex_groups.new(name=GROUP_SINGULARITIES)
    if vertex_ids.size:
        group.add(vertex_ids.tolist(), 1.0, "REPLACE")


def write_corner_uv(mesh, name, corner_uv, tri_loops):
    """UV layer ``name`` from per-triangle-corner UVs (row 3 t + k -> loop tri_loops[t, k])."""
    corner_uv = np.asarray(corner_uv, dtype=np.float64).reshape(-1, 2)
    loops = np.asarray(tri_loops).reshape(-1)
    if corner_uv.shape[0] != loops.shape[0]:
        raise ValueError("%s: %d corner UVs for %d triangle corners" % (name, corner_uv.shape[0], loops.shape[0]))
    uv = np.zeros((len(mesh.loops), 2), dtype=np.float32)
    # NaN marks triangles the native repair dropped: they get (0, 0). A loop shared by several triangles of a
    # polygon gets the last one's value.
    uv[loops] = np.where(np.isfinite(corner_uv), corner_uv, 0.0)
    return write_loop_uv(mesh, name, uv)


def write_loop_uv(mesh, name, loop_uv):
    """UV layer ``name`` from one UV per loop (row l -> loop l)."""
    loop_uv = np.asarray(loop_uv, dtype=np.float32).reshape(-1, 2)
    if loop_uv.shape[0] != len(mesh.loops):
        raise ValueError("%s: %d UVs for %d loops" % (name, loop_uv.shape[0], len(mesh.loops)))
    layer = mesh.uv_layers.get(name)
    if layer is None:
        layer = mesh.uv_layers.new(name=name, do_init=False)
    layer.data.foreach_set("uv", loop_uv.ravel())
    return layer


def make_active_uv(mesh, layer):
    """``layer`` becomes the active UV map (painting, the UV editor) and the one used for rendering (bakes, the
    render engines' default UV map; glTF numbers the maps in their order instead, TEXCOORD_0 the first)."""
    mesh.uv_layers.active = layer
    layer.active_render = True


_TRIANGLE_REF = re.compile(r"\btriangles? (\d+)(?: and (\d+))?")
_VERTEX_REF = re.compile(r"\b(?:vertex|vertices) (\d+)(?: and (\d+))?")


def name_blender_elements(message, tri_poly):
    """The elements a native input error names, in Blender's terms: returns (message, polygons, vertices), where
    every "triangle N" / "triangles N and M" of the message (indices into the triangles passed in, i.e.
    ``loop_triangles``) is followed by the polygons they come from, and polygons / vertices list the indices named
    (vertex ids are the mesh's own)."""
    polygons, vertices = [], []

    def polygon_of(match):
        ids = [int(g) for g in match.groups() if g is not None]
        if not all(0 <= t < len(tri_poly) for t in ids):
            return match.group(0)
        polys = [int(tri_poly[t]) for t in ids]
        polygons.extend(polys)
        return "%s (polygon%s %s)" % (match.group(0), "s" if len(polys) > 1 else "", " and ".join(map(str, polys)))

    message = _TRIANGLE_REF.sub(polygon_of, message)
    for match in _VERTEX_REF.finditer(message):
        vertices.extend(int(g) for g in match.groups() if g is not None)
    return message, sorted(set(polygons)), sorted(set(vertices))


def select_elements(mesh, polygons, vertices):
    """Selects exactly the given polygons (with their edges and vertices) and vertices of ``mesh`` (Object Mode);
    indices outside the mesh are ignored. Returns (polygons, vertices) selected."""
    n_v, n_e, n_p = len(mesh.vertices), len(mesh.edges), len(mesh.polygons)
    poly_sel = np.zeros(n_p, dtype=bool)
    poly_sel[[p for p in polygons if 0 <= p < n_p]] = True
    vert_sel = np.zeros(n_v, dtype=bool)
    vert_sel[[v for v in vertices if 0 <= v < n_v]] = True
    loop_vert = loop_vertices(mesh)
    loop_edge = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("edge_index", loop_edge)
    in_poly = poly_sel[loop_faces(mesh)]
    vert_sel[loop_vert[in_poly]] = True
    edge_sel = np.zeros(n_e, dtype=bool)
    edge_sel[loop_edge[in_poly]] = True
    edge_verts = np.empty(2 * n_e, dtype=np.int32)
    mesh.edges.foreach_get("vertices", edge_verts)
    edge_sel |= vert_sel[edge_verts[0::2]] & vert_sel[edge_verts[1::2]]
    mesh.vertices.foreach_set("select", vert_sel)
    mesh.edges.foreach_set("select", edge_sel)
    mesh.polygons.foreach_set("select", poly_sel)
    return int(poly_sel.sum()), int(vert_sel.sum())


def polygon_values(triangle_values, tri_poly, n_polygons):
    """Per-polygon value from per-triangle values: the majority over the polygon's triangles (ties: smallest
    value). For a triangulated result (one triangle per polygon) this is the identity."""
    triangle_values = np.asarray(triangle_values, dtype=np.int64).reshape(-1)
    tri_poly = np.asarray(tri_poly, dtype=np.int64).reshape(-1)
    out = np.full(n_polygons, -1, dtype=np.int64)
    if tri_poly.size == 0:
        return out
    if np.array_equal(tri_poly, np.arange(n_polygons)):
        return triangle_values.copy()
    shift = int(triangle_values.min()) if triangle_values.size else 0
    span = int(triangle_values.max()) - shift + 1
    keys = tri_poly * span + (triangle_values - shift)
    uniq, counts = np.unique(keys, return_counts=True)
    poly = uniq // span
    val = uniq % span + shift
    order = np.lexsort((val, -counts, poly))  # per polygon: highest count first, then smallest value
    poly_sorted = poly[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = poly_sorted[1:] != poly_sorted[:-1]
    out[poly_sorted[first]] = val[order][first]
    return out


def write_patches(obj, mesh, triangle_patch, tri_poly, n_patches, face_maps=True, colors=False):
    """INT face attribute tmesh_patch (-1 = none), one face map patch_N per patch (Blender 3.x), UV seams on edges
    between faces of different patches and, with ``colors``, the colour attribute tmesh_patch_color. Returns the
    per-polygon patch ids."""
    n_poly = len(mesh.polygons)
    poly_patch = polygon_values(triangle_patch, tri_poly, n_poly).astype(np.int32)
    attr = _fresh_attribute(mesh, ATTR_PATCH, "INT", "FACE")
    attr.data.foreach_set("value", poly_patch)

    if face_maps and hasattr(obj, "face_maps"):
        while len(obj.face_maps):
            obj.face_maps.remove(obj.face_maps[0])
        for p in range(n_patches):  # one name per patch, not per mesh element
            obj.face_maps.new(name="patch_%d" % p)
        if n_patches:
            if len(mesh.face_maps) == 0:
                mesh.face_maps.new()
            mesh.face_maps[0].data.foreach_set("value", poly_patch)

    write_seams_between(mesh, poly_patch)
    if colors:
        write_patch_colors(mesh, poly_patch)
    return poly_patch


def patch_colors(patch):
    """RGBA (linear floats) of patch ids: hues by the golden ratio, so that neighbouring ids differ, alternating
    in saturation and value; -1 (no patch) is grey."""
    p = np.asarray(patch, dtype=np.int64)
    h = np.mod(np.maximum(p, 0) * 0.6180339887498949, 1.0) * 6.0
    s = np.where(p % 2 == 0, 0.75, 0.5)
    v = np.where(p % 3 == 0, 0.95, 0.8)
    k = np.floor(h).astype(np.int64) % 6
    f = h - np.floor(h)
    a, b, c = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    r = np.choose(k, [v, b, a, a, c, v])
    g = np.choose(k, [c, v, v, b, a, a])
    bl = np.choose(k, [a, a, c, v, v, b])
    rgb = np.stack([r, g, bl], axis=1)
    rgb[p < 0] = 0.5
    return np.hstack([rgb, np.ones((len(p), 1))])


def write_patch_colors(mesh, poly_patch):
    """BYTE_COLOR face-corner attribute tmesh_patch_color, each corner the colour of its polygon's patch, made the
    active and the render colour (the viewport's Attribute colour; FBX writes every colour attribute). Blender 3.4's
    glTF exporter reads the render colour of face corners by vertex index (COLOR_0 comes out scrambled): export glTF
    with Colors off; its Attributes option writes tmesh_patch itself as _TMESH_PATCH."""
    old = mesh.color_attributes.get(ATTR_PATCH_COLOR)
    if old is not None:
        mesh.color_attributes.remove(old)
    attr = mesh.color_attributes.new(ATTR_PATCH_COLOR, "BYTE_COLOR", "CORNER")
    colors = patch_colors(np.asarray(poly_patch)[loop_faces(mesh)])
    attr.data.foreach_set("color", colors.astype(np.float32).reshape(-1))
    mesh.color_attributes.active_color = attr
    mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
    return attr


def loop_vertices(mesh):
    """Vertex index of every loop (#L int32)."""
    out = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", out)
    return out


def loop_faces(mesh):
    """Polygon index of every loop (#L int64), from loop_start/loop_total."""
    n_poly = len(mesh.polygons)
    totals = np.empty(n_poly, dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", totals)
    starts = np.empty(n_poly, dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", starts)
    out = np.full(len(mesh.loops), -1, dtype=np.int64)
    out[np.repeat(starts, totals) + _ranks(totals)] = np.repeat(np.arange(n_poly), totals)
    return out


def write_seams_between(mesh, poly_values):
    """Sets use_seam exactly on edges whose incident faces carry different values. Returns the seam count."""
    loop_edge = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("edge_index", loop_edge)
    vals = np.asarray(poly_values, dtype=np.int64)[loop_faces(mesh)]
    n_edges = len(mesh.edges)
    big = np.iinfo(np.int64).max
    emin = np.full(n_edges, big, dtype=np.int64)
    emax = np.full(n_edges, -big, dtype=np.int64)
    np.minimum.at(emin, loop_edge, vals)
    np.maximum.at(emax, loop_edge, vals)
    seams = (emin != emax) & (emin != big)
    mesh.edges.foreach_set("use_seam", seams)
    return int(seams.sum())


def _ranks(totals):
    """0, 1, ..., total-1 for each polygon, concatenated."""
    n = int(np.sum(totals))
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(np.cumsum(totals) - totals, totals)
    return np.arange(n) - offsets


def write_face_colors(mesh, face_rgba):
    """BYTE_COLOR corner attribute tmesh_color (each face's colour on its corners), set active for display
    and rendering (Workbench 'VERTEX' colour type)."""
    face_rgba = np.asarray(face_rgba, dtype=np.float32).reshape(-1, 4)
    loop_rgba = face_rgba[loop_faces(mesh)]
    old = mesh.color_attributes.get(ATTR_COLOR)
    if old is not None:
        mesh.color_attributes.remove(old)
    attr = mesh.color_attributes.new(ATTR_COLOR, "BYTE_COLOR", "CORNER")
    attr.data.foreach_set("color", loop_rgba.ravel())
    mesh.color_attributes.active_color = attr
    mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
    return attr


def write_int_face_attribute(mesh, name, values):
    attr = _fresh_attribute(mesh, name, "INT", "FACE")
    attr.data.foreach_set("value", np.asarray(values, dtype=np.int32).reshape(-1))
    return attr


def _fresh_attribute(mesh, name, type_, domain):
    old = mesh.attributes.get(name)
    if old is not None:
        mesh.attributes.remove(old)
    return mesh.attributes.new(name, type_, domain)
