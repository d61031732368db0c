"""packing.py as plain Python (runs in Blender and with /usr/bin/python3 -m pytest)."""

import numpy as np
import pytest

from conftest import assert_disjoint_inside, load_plain_module, signed_areas

packing = load_plain_module("packing")


def _boxes(offsets, sizes, scale):
    lo = np.asarray(offsets)
    return lo, lo + np.asarray(sizes) * scale


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_rectangles_disjoint_inside_unit_square(seed):
    rng = np.random.default_rng(seed)
    sizes = np.column_stack([rng.uniform(0.1, 5.0, 300), rng.uniform(0.1, 5.0, 300)])
    offsets, scale = packing.pack_rectangles(sizes, padding=0.005)
    lo, hi = _boxes(offsets, sizes, scale)
    assert_disjoint_inside(lo, hi, 0.0)
    # Reasonable density: the squarest of the tried shelf layouts covers a good part of the square.
    covered = float(np.sum(sizes[:, 0] * sizes[:, 1])) * scale**2
    assert covered > 0.45, "packing too sparse: %.2f of the square covered" % covered


def test_padding_separates_rectangles():
    sizes = np.ones((16, 2))
    offsets, scale = packing.pack_rectangles(sizes, padding=0.02)
    lo, hi = _boxes(offsets, sizes, scale)
    assert_disjoint_inside(lo, hi, 0.02 * 0.99)
    # 16 unit squares with gaps: 4 x 4 grid, each gap about 0.02 of the square.
    xs = np.unique(np.round(lo[:, 0], 9))
    assert len(xs) == 4
    gaps = np.diff(xs) - scale
    assert np.allclose(gaps, 0.02, rtol=0.02)


def test_single_rectangle_keeps_aspect_and_fills():
    offsets, scale = packing.pack_rectangles([[4.0, 1.0]], padding=0.0)
    assert offsets.shape == (1, 2)
    assert scale == pytest.approx(0.25)
    assert np.allclose(offsets, 0.0)


def test_common_scale_keeps_relative_sizes():
    sizes = np.array([[1.0, 1.0], [2.0, 3.0], [0.5, 0.25]])
    offsets, scale = packing.pack_rectangles(sizes)
    lo, hi = _boxes(offsets, sizes, scale)
    assert np.allclose((hi - lo) / sizes, scale)


def test_empty_and_degenerate_sizes():
    offsets, scale = packing.pack_rectangles(np.zeros((0, 2)))
    assert offsets.shape == (0, 2) and scale == 1.0
    sizes = np.array([[1.0, 1.0], [0.0, 2.0], [np.nan, 1.0], [-1.0, 1.0]])
    offsets, scale = packing.pack_rectangles(sizes)
    assert np.all(np.isfinite(offsets)) and np.isfinite(scale) and scale > 0
    sane = packing._sanitized(sizes)
    assert_disjoint_inside(*_boxes(offsets, sane, scale), 0.0)
    with pytest.raises(ValueError):
        packing.pack_rectangles(sizes, padding=0.5)


def test_deterministic():
    rng = np.random.default_rng(7)
    sizes = rng.uniform(0.2, 3.0, (50, 2))
    a = packing.pack_rectangles(sizes)
    b = packing.pack_rectangles(sizes.copy())
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]


def test_patch_uvs_map_corners_into_their_rectangle():
    sizes = np.array([[2.0, 1.0], [1.0, 1.0], [1.0, 3.0]])
    tri_patch = np.array([0, 0, 1, 2, -1], dtype=np.int32)
    st = np.tile(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), (5, 1))
    uv = packing.patch_uvs(st, tri_patch, sizes, normalized_st=True)
    offsets, scale = packing.pack_rectangles(sizes)
    assert uv.shape == (15, 2)
    for t, p in enumerate(tri_patch):
        corners = uv[3 * t : 3 * t + 3]
        if p < 0:
            assert np.allclose(corners, 0.0)
            continue
        assert np.allclose(corners[0], offsets[p])
        assert np.allclose(corners[2], offsets[p] + sizes[p] * scale)
    assert np.all(uv >= 0.0) and np.all(uv <= 1.0)
    # Native convention: (s, t) in parametric units [0, L] x [0, W]; NaN (dropped triangles) -> the origin.
    st_units = st * np.repeat(np.maximum(sizes[np.maximum(tri_patch, 0)], 0), 3, axis=0)
    st_units[0] = np.nan
    uv2 = packing.patch_uvs(st_units, tri_patch, sizes)
    assert np.allclose(uv2[1:], uv[1:]) and np.allclose(uv2[0], offsets[0])
    # A corner outside the rectangle (a triangle straddling a patch border) is not clamped: the patch's island grows
    # to hold it, and the other patches keep their exact (s, t) offsets within their islands.
    st_out = st_units.copy()
    st_out[3] = (-0.4, 1.3)
    uv3 = packing.patch_uvs(st_out, tri_patch, sizes)
    islands = sizes.copy()
    islands[0] = (2.4, 1.3)
    offsets3, scale3 = packing.pack_rectangles(islands)
    assert np.allclose(uv3[3], offsets3[0] + np.array([0.0, 1.3]) * scale3)
    assert np.allclose(uv3[5], offsets3[0] + (np.array([2.0, 1.0]) + [0.4, 0.0]) * scale3)
    with pytest.raises(ValueError):
        packing.patch_uvs(st[:-1], tri_patch, sizes)
    with pytest.raises(ValueError):
        packing.patch_uvs(st, np.array([0, 0, 1, 3, -1]), sizes)


@pytest.mark.parametrize("seed", [0, 1])
def test_patch_uvs_straddling_triangles_keep_orientation_and_islands_stay_disjoint(seed):
    # A grid of patches cut by random positive triangles that overhang their patch by up to one unit, the way input
    # triangles straddle fine-quad patch borders: no UV triangle may flip or collapse, no two islands may overlap.
    rng = np.random.default_rng(seed)
    sizes = np.column_stack([rng.integers(1, 8, 40), rng.integers(1, 8, 40)]).astype(float)
    n_tri = 2000
    tri_patch = rng.integers(0, 40, n_tri)
    base = rng.uniform(0.0, 1.0, (n_tri, 2)) * sizes[tri_patch]
    edges = rng.uniform(-0.9, 0.9, (n_tri, 2, 2))
    st = np.empty((3 * n_tri, 2))
    st[0::3] = base
    st[1::3] = base + edges[:, 0]
    st[2::3] = base + edges[:, 1]
    area = signed_areas(st)
    st[1::3][area < 0], st[2::3][area < 0] = st[2::3][area < 0].copy(), st[1::3][area < 0].copy()
    keep = np.abs(signed_areas(st)) > 1e-3
    assert keep.sum() > 1000
    st = st.reshape(n_tri, 3, 2)[keep].reshape(-1, 2)
    tri_patch = tri_patch[keep]
    uv = packing.patch_uvs(st, tri_patch, sizes, padding=0.005)
    assert np.all(uv >= 0.0) and np.all(uv <= 1.0)
    src, dst = signed_areas(st), signed_areas(uv)
    assert np.all(dst > 0), "%d UV triangles flipped or collapsed" % int(np.sum(dst <= 0))
    # Uniform scale: every triangle's UV area is the same multiple of its patch-space area.
    ratio = dst / src
    assert np.allclose(ratio, ratio[0], rtol=1e-9)
    # Islands: bounding boxes of each patch's corners (and its rectangle) are disjoint.
    corner_patch = np.repeat(tri_patch, 3)
    lo = np.full((40, 2), np.inf)
    hi = np.full((40, 2), -np.inf)
    np.minimum.at(lo, corner_patch, uv)
    np.maximum.at(hi, corner_patch, uv)
    used = np.isfinite(lo[:, 0])
    assert_disjoint_inside(lo[used], hi[used], 0.004)  # the packer meets its padding to 1e-3 relative
