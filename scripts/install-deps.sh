#!/usr/bin/env bash
# Installs the Debian 12 packages forcefield needs (only those missing). Safe to rerun.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libvulkan-dev mesa-vulkan-drivers vulkan-validationlayers vulkan-tools glslang-tools
  libeigen3-dev libglm-dev libspdlog-dev libfmt-dev nlohmann-json3-dev libcli11-dev zlib1g-dev libzmq3-dev cppzmq-dev
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
  libgtest-dev libbenchmark-dev python3-numpy python3-open3d python3-zmq
  python3-pytest libatomic1  # the Python client's tests; libatomic: its atomic doorbell (ctypes)
  pybind11-dev python3-pybind11 python3-matplotlib python3-venv python3-pip  # the Python module (python/module)
  clang libclang-rt-14-dev  # the fuzz targets (libFuzzer): fuzz/run.sh
)
# Optional peers for bench_fusion (issue 5); the suite builds without them and says which it
# skipped. libopencv-contrib-dev: opencv2/rgbd + libopencv_rgbd (the kinfu TSDF volume);
# libopen3d-dev: Open3D 0.16's headers + libOpen3D (UniformTSDFVolume, ScalableTSDFVolume). The
# OpenMP runtime that sets Open3D's thread count is gcc's libgomp (build-essential already has it).
if [[ "${FORCEFIELD_WITH_PEERS:-0}" == "1" ]]; then
  packages+=(libopencv-contrib-dev libopen3d-dev)
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi
echo "install-deps: installing ${missing[*]}"
SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
