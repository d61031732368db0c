"""Blender's own UV packer for the patch islands (the *UV Packer* setting *Blender*).

bpy.ops.uv.pack_islands on the result mesh itself would break the patches: it finds islands by UV-connected faces,
and the corners of one vertex within a patch do not always share a UV (patch-local (s, t) of triangles that straddle
a patch border or a cut), so a patch falls apart into many islands that are packed one by one (docs/addon.md). Here
it packs what packing.pack_rectangles packs: one rectangle per patch island, on a temporary mesh of one quad each;
PatchIslands.place then moves every patch rigidly, so the patches keep all the shelf packer's guarantees.
"""

import bpy
import numpy as np

from . import packing

_TEMP_NAME = "tmesh_layout_pack"
_UV_NAME = "pack"


def pack_rectangles_blender(sizes, padding=0.01):
    """packing.pack_rectangles' contract (offsets, scale: the rectangles disjoint, ``padding`` apart and from the
    border of the unit square, one common scale, unrotated), packed by ``bpy.ops.uv.pack_islands(rotate=False,
    margin=0)``.

    Blender 3.4's margin is relative to the islands' area and puts half of it at the border; instead each quad is its
    rectangle grown by a gap g (in the rectangles' units) and packed with margin 0, g iterated until it is
    padding / (1 - padding) of the packed square, and the packing is then shrunk into [padding / 2, 1 - padding / 2]:
    the rectangles end up at least ``padding`` apart and from the border. Runs operators: needs Object Mode and a
    scene in ``bpy.context``; the active object and the selection are restored, the temporary mesh removed."""
    sizes = packing.checked_sizes(sizes, padding)
    n = sizes.shape[0]
    if n == 0:
        return np.zeros((0, 2)), 1.0
    # Wanted gap in the packed square (a hair above, for the float32 UVs of the packed quads).
    want = padding / (1.0 - padding) * (1.0 + 1e-4) + 1e-6 if padding > 0 else 0.0

    context = bpy.context
    view_layer = context.view_layer
    mesh = bpy.data.meshes.new(_TEMP_NAME)
    corners = ((0, 0), (1, 0), (1, 1), (0, 1))
    mesh.from_pydata([(2.0 * i + dx, dy, 0.0) for i in range(n) for dx, dy in corners], [],
                     [tuple(range(4 * i, 4 * i + 4)) for i in range(n)])
    mesh.uv_layers.new(name=_UV_NAME)
    obj = bpy.data.objects.new(_TEMP_NAME, mesh)
    context.scene.collection.objects.link(obj)
    active = view_layer.objects.active
    selected = [o for o in view_layer.objects if o.select_get()]
    try:
        for o in selected:
            o.select_set(False)
        view_layer.objects.active = obj
        obj.select_set(True)
        gap = want * float(np.sqrt(np.sum(sizes[:, 0] * sizes[:, 1])))
        for _ in range(12):
            lo, scale = _pack_once(mesh, obj, sizes + gap)
            got = gap * scale  # the gap in the packed square
            if want == 0.0 or want <= got <= want * 1.001:
                break
            gap *= want / got * 1.0002
        else:
            if got < want:
                raise RuntimeError("Blender's UV packer did not reach the margin (gap %.3g of %.3g)" % (got, want))
    finally:
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(mesh)
        for o in selected:
            o.select_set(True)
        view_layer.objects.active = active
    inset = padding / 2.0
    offsets = inset + (lo + 0.5 * gap * scale) * (1.0 - padding)
    return offsets, scale * (1.0 - padding)


def _pack_once(mesh, obj, boxes):
    """Packs quads of sizes ``boxes``; returns their packed lower-left corners and the common scale."""
    n = boxes.shape[0]
    # Every quad starts at the origin (islands are connected faces, overlapping ones too), in units of the largest
    # side: small coordinates keep the float32 UVs' sizes exact to about 1e-7.
    unit = float(boxes.max())
    uv = np.zeros((n, 4, 2))
    uv[:, :, 0] = boxes[:, 0, None] / unit * np.array([0, 1, 1, 0])
    uv[:, :, 1] = boxes[:, 1, None] / unit * np.array([0, 0, 1, 1])
    # Look the layer up after each mode switch: leaving Edit Mode rebuilds the mesh's layers.
    mesh.uv_layers[_UV_NAME].data.foreach_set("uv", uv.ravel())
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.uv.select_all(action="SELECT")
        bpy.ops.uv.pack_islands(rotate=False, margin=0.0)
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    out = np.empty(8 * n, dtype=np.float32)
    mesh.uv_layers[_UV_NAME].data.foreach_get("uv", out)
    out = out.reshape(n, 4, 2).astype(np.float64)
    lo, hi = out.min(axis=1), out.max(axis=1)
    scale = float(np.median((hi - lo).ravel() / boxes.ravel()))
    return lo, scale
