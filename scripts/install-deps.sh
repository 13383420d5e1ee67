#!/usr/bin/env bash
# Installs imbue's build and test dependencies from Debian's archive.
# Idempotent: does nothing when everything is already installed.
set -euo pipefail

packages=(
  build-essential cmake
  libeigen3-dev libcli11-dev libtomlplusplus-dev nlohmann-json3-dev libfmt-dev libspdlog-dev
  libxxhash-dev
  libgtest-dev libbenchmark-dev
  clang libclang-rt-14-dev libtsan2
  python3-matplotlib python3-numpy
  pybind11-dev python3-dev python3-pytest python3-venv
  libopenmpi-dev openmpi-bin
)

missing=()
for package in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" || missing+=("$package")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi

sudo=""
[ "$(id -u)" -ne 0 ] && sudo="sudo"
echo "installing: ${missing[*]}"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
