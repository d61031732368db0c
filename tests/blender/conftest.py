"""Shared fixtures of the Blender-side tests.

Runs inside Blender (tests/run_blender_tests.py) and, for the bpy-free modules (test_packing.py,
test_options_map.py), with plain /usr/bin/python3 -m pytest too: nothing here imports bpy unless it exists.
"""

import importlib.util
import os
import sys

import numpy as np
import pytest

TESTS = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(TESTS))
ADDON_PARENT = os.path.join(REPO, "addon")
ADDON_DIR = os.path.join(ADDON_PARENT, "tmesh_layout")
SCRIPTS_DIR = os.path.join(REPO, "blender_scripts")
PLUMBING_UNTIL = "field"
SHARED_MESHES = os.path.normpath(os.path.join(REPO, "..", "shared", "meshes"))

try:
    import bpy  # noqa: F401

    IN_BLENDER = True
except ImportError:
    IN_BLENDER = False

if IN_BLENDER and ADDON_PARENT not in sys.path:
    sys.path.insert(0, ADDON_PARENT)


def load_plain_module(name):
    """Imports addon/tmesh_layout/<name>.py on its own (without the package __init__, which needs bpy)."""
    key = "tmesh_plain_" + name
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, os.path.join(ADDON_DIR, name + ".py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    spec.loader.exec_module(module)
    return module


def load_native():
    """The compiled module, imported from the add-on folder (works in and outside Blender); None if absent."""
    if IN_BLENDER:
        try:
            from tmesh_layout import _native
        except ImportError:
            return None
        return _native
    # options_map (loaded on its own) loads the module under this name; a second load under another name fails.
    name = "tmesh_layout._native"
    if name in sys.modules:
        return sys.modules[name]
    for entry in sorted(os.listdir(ADDON_DIR)):
        if entry.startswith("_native.") and entry.endswith(".so"):
            spec = importlib.util.spec_from_file_location(name, os.path.join(ADDON_DIR, entry))
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            spec.loader.exec_module(module)
            return module
    return None


def shared_mesh(name):
    path = os.path.join(SHARED_MESHES, name)
    if not os.path.isfile(path):
        pytest.skip("shared test mesh %s not found (expected the folder <repo>/../shared/meshes)" % path)
    return path


if IN_BLENDER:

    @pytest.fixture(scope="session")
    def addon():
        """The add-on package, registered for the session (tests that unregister it register it again)."""
        import tmesh_layout

        if load_native() is None:
            pytest.fail("the native module is not built: cmake --build build --target _native")
        if not hasattr(bpy.types.Scene, "tmesh_layout"):
            tmesh_layout.register()
        yield tmesh_layout
        if hasattr(bpy.types.Scene, "tmesh_layout"):
            tmesh_layout.unregister()

    @pytest.fixture
    def scene(addon):
        """An empty scene (no factory cube/camera/light) with default T-mesh settings, except that the job
        stops after the field stage (PLUMBING_UNTIL): the add-on's plumbing is tested on the quick, stable
        stages; test_full_pipeline.py runs every stage."""
        bpy.ops.wm.read_homefile(use_empty=True)
        if not hasattr(bpy.types.Scene, "tmesh_layout"):
            addon.register()
        bpy.context.scene.tmesh_layout.until = PLUMBING_UNTIL
        return bpy.context.scene


def signed_areas(uv):
    """Signed areas of the triangles of a #T*3 by 2 corner array (rows 3 t, 3 t + 1, 3 t + 2), doubled."""
    a, b, c = uv[0::3], uv[1::3], uv[2::3]
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def assert_disjoint_inside(lo, hi, padding):
    """Boxes [lo_i, hi_i] lie inside the square [padding, 1 - padding]^2 and no two overlap (O(n^2), for tests)."""
    eps = 1e-9
    assert np.all(lo >= padding - eps) and np.all(hi <= 1.0 - padding + eps), "rectangles leave the padded square"
    n = lo.shape[0]
    for i in range(n):
        overlap_x = np.minimum(hi[i, 0], hi[i + 1 :, 0]) - np.maximum(lo[i, 0], lo[i + 1 :, 0])
        overlap_y = np.minimum(hi[i, 1], hi[i + 1 :, 1]) - np.maximum(lo[i, 1], lo[i + 1 :, 1])
        bad = (overlap_x > eps) & (overlap_y > eps)
        assert not bad.any(), "rectangle %d overlaps %d" % (i, i + 1 + int(np.argmax(bad)))
