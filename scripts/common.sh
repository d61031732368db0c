# Shared by scripts/setup.sh and scripts/test.sh: install missing Debian packages, configure and build.
# Every step is idempotent.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${TMESH_BUILD_DIR:-$REPO/build}"
JOBS="${TMESH_JOBS:-$(nproc)}"
PACKAGES=(build-essential cmake blender pybind11-dev libeigen3-dev libopenmesh-dev libosd-dev python3-dev
          python3-numpy python3-pytest libsuitesparse-dev libopenblas0-pthread nlohmann-json3-dev libcli11-dev
          libgtest-dev libcgal-dev xvfb xauth python3-distributed python3-markdown)

install_packages() {
  local missing=()
  for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -eq 0 ]; then
    echo "[tmesh] all Debian packages present"
    return
  fi
  echo "[tmesh] installing: ${missing[*]}"
  local SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

build_all() {
  # The pyenv Python on PATH is not Blender's: build the module against the system Python 3.11.
  cmake -S "$REPO" -B "$BUILD" -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE=/usr/bin/python3 >/dev/null
  cmake --build "$BUILD" -j"$JOBS"
}

blender_run() {
  # --python-exit-code must come before --python, or an uncaught exception exits 0.
  blender --background --factory-startup --python-exit-code 1 "$@"
}
