#!/usr/bin/env python3
"""Runs the Blender-side tests (tests/blender) with pytest inside Blender's Python; exits with pytest's code.

    /usr/bin/python3 tests/run_blender_tests.py [pytest args]            # launches Blender for you
    blender --background --factory-startup --python-exit-code 1 \\
        --python tests/run_blender_tests.py -- [pytest args]             # the same, started by hand

The launcher gives Blender private, temporary BLENDER_USER_CONFIG / BLENDER_USER_SCRIPTS folders so the
user's own Blender setup is neither read nor changed. Inside Blender the add-on folder (addon/) is put first
on sys.path. pytest's "no tests collected" (exit code 5) counts as a failure.
"""

import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
ADDON_PARENT = os.path.join(REPO, "addon")
TEST_DIR = os.path.join(HERE, "blender")
PRIVATE_FLAG = "TMESH_TEST_PRIVATE_USER_DIRS"


def _in_blender():
    try:
        import bpy  # noqa: F401
    except ImportError:
        return False
    return True


def _private_env(base):
    env = dict(os.environ)
    for name in ("BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_DATAFILES"):
        path = os.path.join(base, name.lower())
        os.makedirs(path, exist_ok=True)
        env[name] = path
    env[PRIVATE_FLAG] = base
    return env


def launch(args):
    """Outside Blender: start Blender in the background on this file with private user folders."""
    blender = os.environ.get("BLENDER", shutil.which("blender") or "/usr/bin/blender")
    base = tempfile.mkdtemp(prefix="tmesh_blender_tests_")
    try:
        cmd = [blender, "--background", "--factory-startup", "--python-exit-code", "1", "--python",
               os.path.abspath(__file__), "--"] + list(args)
        return subprocess.call(cmd, env=_private_env(base))
    finally:
        shutil.rmtree(base, ignore_errors=True)


def run_inside(args):
    """Inside Blender: run pytest on tests/blender and return its exit code (5 = nothing ran -> 1)."""
    base = None
    if PRIVATE_FLAG not in os.environ:
        # Started by hand: Blender already read its user folders, but subprocesses started by the tests
        # (the headless-script smoke test) still get private ones.
        base = tempfile.mkdtemp(prefix="tmesh_blender_tests_")
        os.environ.update({k: v for k, v in _private_env(base).items() if k.startswith(("BLENDER_USER", PRIVATE_FLAG))})
    sys.dont_write_bytecode = True
    if ADDON_PARENT not in sys.path:
        sys.path.insert(0, ADDON_PARENT)
    import pytest

    try:
        code = int(pytest.main([TEST_DIR, "-p", "no:cacheprovider", "-q"] + list(args)))
    finally:
        if base is not None:
            shutil.rmtree(base, ignore_errors=True)
    if code == 5:
        print("run_blender_tests: pytest collected no tests; treating as a failure", file=sys.stderr)
        code = 1
    return code


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if _in_blender():
        sys.stdout.flush()
        code = run_inside(argv)
        sys.stdout.flush()
        sys.stderr.flush()
        sys.exit(code)
    sys.exit(launch(sys.argv[1:]))


if __name__ == "__main__":
    main()
