#!/usr/bin/env bash
# Installs the Debian packages meshmosaic needs. A no-op when all of them are present.
set -euo pipefail

packages=(
  build-essential cmake make pkg-config
  libopenmesh-dev libeigen3-dev nlohmann-json3-dev libcli11-dev libdraco-dev libnanoflann-dev
  libtinygltf-dev
  libgtest-dev libgmock-dev
  # Sanitizer and fuzz build (fuzz preset): clang, its libFuzzer/sanitizer runtimes, its OpenMP.
  clang-14 libclang-rt-14-dev libomp-14-dev
  # Python side: checkpoint converter and the PyTorch reference used by the parity tests.
  python3 python3-numpy python3-torch libopenblas0-openmp
  # Seeing results: PNG encoding (meshmosaic-render), the browser that tests the dataset report page,
  # and Blender for the add-on's test (integrations/blender), with a virtual display for the
  # add-on's interactive part (progress, cancel).
  libpng-dev chromium blender xvfb
)
# node and npm (the report's viewer, the validator): Debian's unless some other node is installed.
command -v node > /dev/null || packages+=(nodejs)
command -v npm > /dev/null || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -gt 0 ]; then
  echo "install-deps: installing ${missing[*]}" >&2
  if [ "$(id -u)" -ne 0 ]; then
    SUDO=sudo
  else
    SUDO=
  fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# The npm packages of the project, each folder pinned by its lock file: the Khronos glTF validator,
# glTF Transform with Draco (the independent triangle count) and the browser driver of the tests
# (tests/node), three.js for the report page (examples/report).
root="$(cd "$(dirname "$0")/.." && pwd)"
for folder in tests/node examples/report; do
  [ -f "$root/$folder/package-lock.json" ] || continue
  stamp="$root/$folder/node_modules/.package-lock.json"
  if [ ! -f "$stamp" ] || [ "$root/$folder/package-lock.json" -nt "$stamp" ]; then
    echo "install-deps: installing the npm packages of $folder" >&2
    npm ci --prefix "$root/$folder" --no-audit --no-fund --loglevel=error
  fi
done
