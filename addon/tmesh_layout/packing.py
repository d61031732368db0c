"""Shelf packing of the patch rectangles into the unit square (no bpy: testable with plain Python).

Each T-mesh patch is a rectangle of parametric size (length, width) = (w, h). The rectangles keep their
orientation and their relative scale (one global scale factor for all), so the "TMesh Patches" UV layer
shows every patch with the same texel density.

Algorithm: "next fit decreasing height" shelves. Rectangles sorted by decreasing height fill shelves
left to right; a new shelf opens when the next one does not fit the shelf width. A handful of shelf widths
is tried and the one giving the squarest (smallest max(width, height)) bounding box wins. Patches number
in the hundreds or thousands, so the Python loop over patches is cheap.
"""

import math

import numpy as np


def pack_rectangles(sizes, padding=0.01):
    """Packs rectangles into [0, 1]^2.

    @param sizes    #P by 2 array-like of (width, height); non-finite or non-positive entries are treated as a
                    tiny square so they still get their own spot.
    @param padding  gap between rectangles and around the border, as a fraction of the unit square.
    @return (offsets, scale): offsets #P by 2 float64 lower-left corners in [0, 1]^2 and the common scale,
            so rectangle p occupies offsets[p] + [0, sizes[p] * scale]. All rectangles are disjoint and inside
            the unit square (including the padding).
    """
    sizes = checked_sizes(sizes, padding)
    if sizes.shape[0] == 0:
        return np.zeros((0, 2)), 1.0

    order = np.lexsort((-sizes[:, 0], -sizes[:, 1]))  # decreasing height, then width
    area = float(np.sum(sizes[:, 0] * sizes[:, 1]))
    max_w = float(np.max(sizes[:, 0]))
    total_w = float(np.sum(sizes[:, 0]))
    # The gap is given relative to the final square, i.e. gap = padding * extent in the rectangles' own units;
    # extent depends on the gap, so iterate a few times (converges fast: the gap is a small part of extent).
    gap = padding * math.sqrt(area)
    for _ in range(6):
        extent, pos = _best_layout(sizes, order, gap, area, max_w, total_w)
        new_gap = padding * extent
        converged = abs(new_gap - gap) <= 1e-3 * max(new_gap, 1e-300)
        gap = new_gap
        if converged:
            break
    extent, pos = _best_layout(sizes, order, gap, area, max_w, total_w)
    scale = 1.0 / extent
    return pos * scale, scale


def _best_layout(sizes, order, gap, area, max_w, total_w):
    """Tries several shelf widths and returns (extent, positions) of the squarest layout."""
    base = max(max_w, math.sqrt(area))
    widths = {max(max_w, base * f) + 2 * gap for f in (1.0, 1.1, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0)}
    widths.add(total_w + gap * (len(order) + 1))  # everything on one shelf
    best = None
    for shelf_width in sorted(widths):
        pos, used_w, used_h = _shelves(sizes, order, shelf_width, gap)
        extent = max(used_w, used_h) + gap  # leading gap is in pos, add the trailing one
        if best is None or extent < best[0] - 1e-12:
            best = (extent, pos)
    return best


def checked_sizes(sizes, padding):
    """The packers' arguments: sizes as a #P by 2 float64 array with every non-finite or non-positive entry a tiny
    square (_sanitized); ValueError on a padding outside [0, 0.25) unless there is nothing to pack."""
    sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
    if sizes.shape[0] == 0:
        return sizes
    if not 0.0 <= padding < 0.25:
        raise ValueError("padding must be in [0, 0.25), got %r" % padding)
    return _sanitized(sizes)


def _sanitized(sizes):
    s = sizes.copy()
    ok = np.isfinite(s) & (s > 0)
    positive = s[ok]
    tiny = (float(np.min(positive)) if positive.size else 1.0) * 0.5
    s[~ok] = tiny
    return s


def _shelves(sizes, order, shelf_width, gap):
    pos = np.zeros_like(sizes)
    x = gap
    y = gap
    shelf_h = 0.0
    used_w = 0.0
    for p in order:
        w, h = sizes[p]
        if x > gap and x + w > shelf_width:
            y += shelf_h + gap
            x = gap
            shelf_h = 0.0
        pos[p] = (x, y)
        x += w + gap
        used_w = max(used_w, x - gap)
        shelf_h = max(shelf_h, h)
    return pos, used_w, y + shelf_h


class PatchIslands:
    """Where every patch's UV island lies in [0, 1]^2: its lower-left (s, t) ``lo``, its packed ``offsets`` and the
    common ``scale`` (``place`` maps patch-local (s, t) through it)."""

    def __init__(self, lo, offsets, scale, sizes, normalized_st):
        self.lo, self.offsets, self.scale, self.sizes, self.normalized_st = lo, offsets, scale, sizes, normalized_st

    def place(self, st, corner_patch):
        """UVs of patch-local (s, t) rows ``st`` with patch ids ``corner_patch`` (-1: none, UV (0, 0)); non-finite
        (s, t) are put at the patch's (0, 0)."""
        st = np.asarray(st, dtype=np.float64).reshape(-1, 2)
        corner_patch = np.asarray(corner_patch).reshape(-1)
        out = np.zeros_like(st)
        valid = corner_patch >= 0
        pid = corner_patch[valid]
        local = _patch_local(st[valid], pid, self.sizes, self.normalized_st)
        out[valid] = self.offsets[pid] + (local - self.lo[pid]) * self.scale
        return out


def _patch_local(st, pid, sizes, normalized_st):
    """(s, t) rows of patches ``pid`` in parametric units (scaled by the patch size if ``normalized_st``); non-finite
    ones become (0, 0)."""
    local = np.where(np.isfinite(st), st, 0.0)
    return local * sizes[pid] if normalized_st else local


def patch_islands(corner_patch_uv, triangle_patch, patch_sizes, padding=0.01, normalized_st=False, packer=None):
    """The packed islands of the patches (PatchIslands); the arguments as for patch_uvs. ``packer(sizes, padding)``
    packs the islands' rectangles with pack_rectangles' contract (default: pack_rectangles; in Blender also
    uv_pack.pack_rectangles_blender)."""
    corner_patch_uv = np.asarray(corner_patch_uv, dtype=np.float64).reshape(-1, 2)
    triangle_patch = np.asarray(triangle_patch).reshape(-1)
    patch_sizes = np.asarray(patch_sizes, dtype=np.float64).reshape(-1, 2)
    if corner_patch_uv.shape[0] != 3 * triangle_patch.shape[0]:
        raise ValueError(
            "corner_patch_uv has %d rows, expected 3 * %d triangles" % (corner_patch_uv.shape[0], triangle_patch.shape[0])
        )
    if triangle_patch.size and int(triangle_patch.max(initial=-1)) >= patch_sizes.shape[0]:
        raise ValueError("triangle_patch refers to patch %d but there are %d patches" % (triangle_patch.max(), patch_sizes.shape[0]))
    sizes = _sanitized(patch_sizes) if patch_sizes.shape[0] else patch_sizes
    corner_patch = np.repeat(triangle_patch, 3)
    valid = corner_patch >= 0
    pid = corner_patch[valid]
    st = _patch_local(corner_patch_uv[valid], pid, sizes, normalized_st)
    # Island of each patch: its rectangle united with the bounding box of its corners.
    lo = np.zeros_like(sizes)
    hi = sizes.copy()
    if pid.size:
        np.minimum.at(lo, pid, st)
        np.maximum.at(hi, pid, st)
    offsets, scale = (packer or pack_rectangles)(hi - lo, padding)
    return PatchIslands(lo, offsets, scale, sizes, normalized_st)


def texel_density(corner_uv, corner_xyz, triangle_patch, texture_size):
    """Texture pixels per model unit of every patch on a square texture of ``texture_size`` pixels: the square
    root of its triangles' UV area over their surface area, times the size (#T*3 by 2 UVs and by 3 positions,
    row 3 t + k). Returns a summary dict: texture_size and the min / median / max over the patches that have
    area."""
    uv = np.asarray(corner_uv, dtype=np.float64).reshape(-1, 3, 2)
    xyz = np.asarray(corner_xyz, dtype=np.float64).reshape(-1, 3, 3)
    triangle_patch = np.asarray(triangle_patch).reshape(-1)
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    uv_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    area = 0.5 * np.linalg.norm(np.cross(xyz[:, 1] - xyz[:, 0], xyz[:, 2] - xyz[:, 0]), axis=1)
    n = int(triangle_patch.max(initial=-1)) + 1
    inside = triangle_patch >= 0
    uv_sum = np.bincount(triangle_patch[inside], uv_area[inside], minlength=n)
    area_sum = np.bincount(triangle_patch[inside], area[inside], minlength=n)
    with np.errstate(divide="ignore", invalid="ignore"):
        density = np.where(area_sum > 0, np.sqrt(uv_sum / area_sum) * texture_size, np.nan)
    finite = density[np.isfinite(density)]
    summary = {"texture_size": int(texture_size)}
    if finite.size:
        summary.update(min=float(finite.min()), median=float(np.median(finite)), max=float(finite.max()))
    return summary


def patch_uvs(corner_patch_uv, triangle_patch, patch_sizes, padding=0.01, normalized_st=False):
    """Per-corner UVs of the packed patch layout.

    The patches are unions of fine quads, not of input triangles, so a triangle that straddles a patch border has
    corners a little outside its patch's rectangle [0, L] x [0, W]. Each patch's UV island is therefore its rectangle
    grown to the bounding box of its triangles' corners, and the islands (not the bare rectangles) are packed: every
    corner keeps its exact patch-local (s, t), so every UV triangle is the parametrization's triangle moved by a
    translation, a quarter rotation and the common scale, and keeps its positive orientation (no flipped or
    collapsed UV triangles), and the islands stay disjoint. The fine quads of a patch lie inside its rectangle, so
    ``patch_islands(...).place`` gives them UVs on the same islands.

    @param corner_patch_uv  #T*3 by 2 patch-local (s, t) per triangle corner (row 3*t + k).
    @param triangle_patch   #T patch id per triangle, -1 for none (those corners get UV (0, 0)).
    @param patch_sizes      #P by 2 parametric (length, width) of each patch.
    @param normalized_st    False (the native convention) if (s, t) are in parametric units, [0, L] x [0, W];
                            True if they are in [0, 1] and still need scaling by the patch size.
    @return #T*3 by 2 float64 UVs in [0, 1]^2; non-finite (s, t) (dropped triangles) are put at the patch's (0, 0).
    """
    islands = patch_islands(corner_patch_uv, triangle_patch, patch_sizes, padding, normalized_st)
    return islands.place(corner_patch_uv, np.repeat(np.asarray(triangle_patch).reshape(-1), 3))
