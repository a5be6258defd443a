#!/usr/bin/env bash
# The Python packages scripts/bench/ needs beyond scripts/install_deps.sh:
# OpenCV and SciPy for the independent references and the SDK-style peer,
# Matplotlib for plots. The build and the tests do not need them.
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
missing=()
for p in python3-opencv python3-scipy python3-matplotlib; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi
