#!/usr/bin/env bash
# Builds the add-on (unless --no-build) and packs it with its compiled module into an installable zip:
# dist/tmesh_layout-<version>.zip (Blender: Edit > Preferences > Add-ons > Install...), with the user guide rendered as
# HTML (scripts/render_guide.py) in tmesh_layout/guide/, which the add-on's Documentation button opens. The module links Debian's
# shared libraries (OpenMesh, OpenSubdiv, SuiteSparse, OpenBLAS): the zip installs on a Blender 3.4 of a machine
# with the packages of scripts/common.sh.
#   bash scripts/package_addon.sh [--no-build] [--out DIR]
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
OUT="$REPO/dist"
BUILD_FIRST=1
while [ $# -gt 0 ]; do
  case "$1" in
    --no-build) BUILD_FIRST=0 ;;
    --out) OUT="$2"; shift ;;
    *) echo "usage: package_addon.sh [--no-build] [--out DIR]" >&2; exit 2 ;;
  esac
  shift
done
if [ "$BUILD_FIRST" = 1 ]; then
  install_packages
  build_all
fi
ls "$REPO"/addon/tmesh_layout/_native*.so >/dev/null 2>&1 || { echo "the module is not built (run without --no-build)" >&2; exit 1; }
VERSION="$(/usr/bin/python3 - "$REPO/addon/tmesh_layout/__init__.py" <<'PY'
import ast, sys
tree = ast.parse(open(sys.argv[1]).read())
for node in tree.body:
    if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "bl_info":
        print(".".join(str(v) for v in ast.literal_eval(node.value)["version"]))
PY
)"
mkdir -p "$OUT"
ZIP="$(cd "$OUT" && pwd)/tmesh_layout-$VERSION.zip"
rm -f "$ZIP"
GUIDE="$(mktemp -d)"
trap 'rm -rf "$GUIDE"' EXIT
/usr/bin/python3 "$REPO/scripts/render_guide.py" "$GUIDE"
(cd "$REPO/addon" && /usr/bin/python3 - "$ZIP" "$GUIDE" <<'PY'
import os, sys, zipfile
with zipfile.ZipFile(sys.argv[1], "w", zipfile.ZIP_DEFLATED) as z:
    for root, dirs, files in os.walk("tmesh_layout"):
        dirs[:] = sorted(d for d in dirs if d not in ("__pycache__", "guide"))
        for name in sorted(files):
            if not name.endswith(".pyc"):
                z.write(os.path.join(root, name))
    # The user guide (bl_info["doc_url"] of the installed add-on: tmesh_layout/guide/docs/addon.html).
    for root, dirs, files in os.walk(sys.argv[2]):
        dirs.sort()
        for name in sorted(files):
            path = os.path.join(root, name)
            z.write(path, os.path.join("tmesh_layout", "guide", os.path.relpath(path, sys.argv[2])))
PY
)
echo "[tmesh] add-on package: $ZIP"
