#!/usr/bin/env bash
# Installs the Debian 12 packages bipm needs. Works as root, or as a user with sudo.
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libopencv-dev zlib1g-dev libeigen3-dev libceres-dev libgeographiclib-dev libtbb-dev
  libgtest-dev libgmock-dev libcli11-dev libyaml-cpp-dev
  python3 python3-numpy python3-yaml python3-torch python3-onnx python3-pil
  # the eval report's real-browser test (Eval.ReportRendersInHeadlessChromium;
  # about 20 s to install, 3 s to run)
  chromium
  # the single-node Slurm cluster of the slurm test
  slurm-wlm munge
  # scripts/test.sh's sanitizer and fuzz stages: clang, its sanitizer and
  # libFuzzer runtimes, llvm-symbolizer for readable reports
  clang libclang-rt-14-dev llvm
)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install_deps: installing ${missing[*]}"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi
