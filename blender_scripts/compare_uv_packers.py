"""Compares the UV packers of the TMesh Patches UVs: the add-on's shelf packer (UV Packer Shelf, packing.py), UV Packer
Blender (uv_pack.py: Blender's pack_islands on one rectangle per patch island) and pack_islands run on the result's
TMesh Patches itself.

    blender --background --factory-startup --python-exit-code 1 --python blender_scripts/compare_uv_packers.py -- \
        [--meshes DIR] [--texture-size 1024] [--uv-margin 4] [--json OUT]

Lays out the default cube, a torus and Suzanne under Subdivision Surface 2, and fandisk (DIR/fandisk.obj, default
../shared/meshes) with the default settings and each UV Packer, then repacks the shelf result's TMesh Patches with
pack_islands(rotate=False, margin=m): at its default margin 0.001 and, when the patches stay whole, at the smallest m
(bisection) that keeps the islands UV Margin pixels apart and from the border, and apart only (Blender 3.4's margin
is relative to the islands' area and puts half of the gap at the border). Per packing: the fill (sum of the patch
islands' bounding-box areas over the square they use, and over the unit square), the smallest gap between two
islands and to the border in pixels, and how far each patch is from its shelf-packed island moved and scaled by one
common factor (0: axis-aligned, unrotated, one island per patch); exact_uv_islands counts the islands pack_islands
sees (faces joined where their UVs are equal).
"""

import argparse
import json
import os
import sys

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(REPO, "addon"))


def _args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser()
    p.add_argument("--meshes", default=os.path.join(REPO, "..", "shared", "meshes"))
    p.add_argument("--texture-size", type=int, default=1024)
    p.add_argument("--uv-margin", type=float, default=4.0)
    p.add_argument("--json")
    return p.parse_args(argv)


def _source(name, meshes):
    bpy.ops.wm.read_homefile(use_empty=True)
    if name == "cube":
        bpy.ops.mesh.primitive_cube_add()
    elif name == "torus_subsurf2":
        bpy.ops.mesh.primitive_torus_add()
        bpy.context.active_object.modifiers.new("Subdivision", "SUBSURF").levels = 2
    elif name == "suzanne_subsurf2":
        bpy.ops.mesh.primitive_monkey_add()
        bpy.context.active_object.modifiers.new("Subdivision", "SUBSURF").levels = 2
    elif name == "fandisk":
        path = os.path.join(meshes, "fandisk.obj")
        if not os.path.isfile(path):
            return None
        bpy.ops.wm.obj_import(filepath=path, forward_axis="Y", up_axis="Z")
    obj = bpy.context.selected_objects[0]
    bpy.context.view_layer.objects.active = obj
    return obj


def _uvs_and_patch(me):
    uv = np.empty(2 * len(me.loops))
    me.uv_layers["TMesh Patches"].data.foreach_get("uv", uv)
    patch = np.empty(len(me.polygons), dtype=np.int32)
    me.attributes["tmesh_patch"].data.foreach_get("value", patch)
    loop_poly = np.repeat(np.arange(len(me.polygons)), [p.loop_total for p in me.polygons])
    return uv.reshape(-1, 2), patch[loop_poly]


def _boxes(uv, loop_patch):
    n = int(loop_patch.max()) + 1
    lo = np.full((n, 2), np.inf)
    hi = np.full((n, 2), -np.inf)
    np.minimum.at(lo, loop_patch, uv)
    np.maximum.at(hi, loop_patch, uv)
    return lo, hi


def _metrics(uv, loop_patch, size):
    lo, hi = _boxes(uv, loop_patch)
    areas = np.prod(hi - lo, axis=1)
    extent = float(max(hi[:, 0].max() - lo[:, 0].min(), hi[:, 1].max() - lo[:, 1].min()))
    n = lo.shape[0]
    gap = np.inf
    for i in range(n):
        dx = np.maximum(lo[i + 1:, 0] - hi[i, 0], lo[i, 0] - hi[i + 1:, 0])
        dy = np.maximum(lo[i + 1:, 1] - hi[i, 1], lo[i, 1] - hi[i + 1:, 1])
        sep = np.maximum(dx, dy)  # < 0: the boxes overlap
        if sep.size:
            gap = min(gap, float(sep.min()))
    border = float(min(lo.min(), 1.0 - hi.max()))
    return {
        "islands": n,
        "fill_used_square": float(areas.sum()) / extent ** 2,
        "fill_unit_square": float(areas.sum()),
        "min_gap_px": gap * size,
        "min_border_px": border * size,
    }


def _rigid(uv_shelf, uv_new, loop_patch):
    """Every island of uv_new is its island of uv_shelf scaled by one common factor and translated (no rotation)."""
    lo_s, hi_s = _boxes(uv_shelf, loop_patch)
    lo_n, _ = _boxes(uv_new, loop_patch)
    big = np.argmax(np.prod(hi_s - lo_s, axis=1))
    k = loop_patch == big
    scale = float(np.ptp(uv_new[k, 0]) / np.ptp(uv_shelf[k, 0]))
    pred = lo_n[loop_patch] + (uv_shelf - lo_s[loop_patch]) * scale
    return float(np.abs(pred - uv_new).max()), scale


def _exact_islands(me):
    """UV islands as Blender 3.4's pack_islands finds them: faces joined across an edge whose two ends have exactly
    the same UVs (float32) in both faces."""
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(me)
    layer = bm.loops.layers.uv["TMesh Patches"]
    bm.faces.ensure_lookup_table()
    parent = list(range(len(bm.faces)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for edge in bm.edges:
        loops = list(edge.link_loops)
        if len(loops) != 2:
            continue
        a, b = loops
        # a runs v0 -> v1, b (opposite winding) v1 -> v0.
        if (tuple(a[layer].uv) == tuple(b.link_loop_next[layer].uv)
                and tuple(a.link_loop_next[layer].uv) == tuple(b[layer].uv)):
            parent[find(a.face.index)] = find(b.face.index)
    count = len({find(i) for i in range(len(bm.faces))})
    bm.free()
    return count


def _pack_blender(obj, margin):
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.select_all(action="SELECT")
    bpy.ops.uv.pack_islands(rotate=False, margin=margin)
    bpy.ops.object.mode_set(mode="OBJECT")


def measure(name, meshes, size, margin_px):
    src = _source(name, meshes)
    if src is None:
        return None
    row = {"mesh": name}
    for packer in ("BLENDER", "SHELF"):  # SHELF last: its result is the one repacked below
        bpy.context.view_layer.objects.active = src
        assert bpy.ops.object.tmesh_layout(texture_size=size, uv_margin=margin_px, uv_packer=packer) == {"FINISHED"}
        result = bpy.data.objects[src.name + "_tmesh"]
        uv, loop_patch = _uvs_and_patch(result.data)
        row[packer.lower()] = _metrics(uv, loop_patch, size)
        row[packer.lower() + "_uv"] = uv
    row["patches"] = int(loop_patch.max()) + 1
    uv_shelf = row.pop("shelf_uv")
    err, scale = _rigid(uv_shelf, row.pop("blender_uv"), loop_patch)
    row["blender"].update(max_rigid_error_px=err * size, scale_vs_shelf=scale)

    # pack_islands on the result's TMesh Patches itself.
    me = result.data
    me.uv_layers.active = me.uv_layers["TMesh Patches"]
    row["exact_uv_islands"] = _exact_islands(me)

    def trial(m):
        me.uv_layers["TMesh Patches"].data.foreach_set("uv", uv_shelf.ravel())
        _pack_blender(result, m)
        uv_new, _ = _uvs_and_patch(me)
        met = _metrics(uv_new, loop_patch, size)
        err, scale = _rigid(uv_shelf, uv_new, loop_patch)
        met.update(margin_param=m, max_rigid_error_px=err * size, scale_vs_shelf=scale)
        return met

    def smallest_margin(need_border):
        """Bisection on pack_islands' margin: the smallest that keeps the islands margin_px apart (and from the
        border)."""
        lo_m, hi_m, best = 0.0, 0.5, None
        for _ in range(20):
            mid = 0.5 * (lo_m + hi_m)
            met = trial(mid)
            worst = min(met["min_gap_px"], met["min_border_px"]) if need_border else met["min_gap_px"]
            if worst >= margin_px * 0.999 and met["max_rigid_error_px"] < 0.01:
                best, hi_m = met, mid
            else:
                lo_m = mid
        return best

    row["pack_islands_default_margin"] = trial(0.001)
    if row["pack_islands_default_margin"]["max_rigid_error_px"] > 1.0:
        row["pack_islands_margin_kept"] = row["pack_islands_gap_kept"] = "patches split into islands"
    else:
        row["pack_islands_margin_kept"] = smallest_margin(True)
        row["pack_islands_gap_kept"] = smallest_margin(False)
    return row


def main():
    args = _args()
    import tmesh_layout

    tmesh_layout.register()
    rows = []
    for name in ("cube", "torus_subsurf2", "suzanne_subsurf2", "fandisk"):
        row = measure(name, args.meshes, args.texture_size, args.uv_margin)
        if row is None:
            print("skipped %s (no mesh)" % name)
            continue
        rows.append(row)
        print(json.dumps(row, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


main()
