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
)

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

# Where node is, the Khronos glTF validator the glTF tests run (tests/node, pinned by its lock file).
root="$(cd "$(dirname "$0")/.." && pwd)"
if command -v npm > /dev/null && [ ! -d "$root/tests/node/node_modules/gltf-validator" ]; then
  echo "install-deps: installing the glTF validator from npm into tests/node" >&2
  npm ci --prefix "$root/tests/node" --no-audit --no-fund --loglevel=error
fi
