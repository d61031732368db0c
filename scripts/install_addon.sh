#!/usr/bin/env bash
# Installs the add-on (with its compiled module) into Blender's user add-on folder as a link to this checkout,
# and enables it in the user preferences. Honours BLENDER_USER_SCRIPTS / BLENDER_USER_CONFIG.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
ls "$REPO"/addon/tmesh_layout/_native*.so >/dev/null 2>&1 || { echo "build first (scripts/setup.sh)"; exit 1; }
VERSION="$(blender --version 2>/dev/null | awk '/^Blender/ {split($2, v, "."); print v[1] "." v[2]; exit}')"
SCRIPTS="${BLENDER_USER_SCRIPTS:-$HOME/.config/blender/$VERSION/scripts}"
mkdir -p "$SCRIPTS/addons"
ln -sfn "$REPO/addon/tmesh_layout" "$SCRIPTS/addons/tmesh_layout"
blender --background --python-exit-code 1 --python-expr \
  "import bpy; bpy.ops.preferences.addon_enable(module='tmesh_layout'); bpy.ops.wm.save_userpref()" >/dev/null
echo "[tmesh] add-on installed and enabled: $SCRIPTS/addons/tmesh_layout"
