#!/usr/bin/env bash
# Regenerates data_manifest/ from a RobotCar SDK tags directory with
# `bipm manifest select`, so the tables are the project's own output.
#
#   scripts/make_data_manifest.sh TAGS_DIR [BIPM_EXE] [OUT_DIR]
#   e.g. scripts/make_data_manifest.sh ../shared/robotcar-sdk-reference/tags build/apps/bipm
#
# The command recorded in each file names the tags directory by its base name
# (`tags`), so the bytes do not depend on where the SDK lives.
set -euo pipefail

if [[ $# -lt 1 || $# -gt 3 ]]; then
  echo "usage: $0 TAGS_DIR [BIPM_EXE] [OUT_DIR]" >&2
  exit 2
fi
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
tags_dir="$(cd "$1" && pwd)"
bipm="${2:-$repo/build/apps/bipm}"
out_dir="${3:-$repo/data_manifest}"
[[ -x "$bipm" ]] || { echo "$0: bipm executable not found: $bipm" >&2; exit 2; }
bipm="$(cd "$(dirname "$bipm")" && pwd)/$(basename "$bipm")"
mkdir -p "$out_dir"
out_dir="$(cd "$out_dir" && pwd)"

cd "$(dirname "$tags_dir")"
tags="$(basename "$tags_dir")"
run_select() { "$bipm" --log-level warning manifest select --tags-dir "$tags" "$@"; }

run_select --table --name traversals --out "$out_dir/traversals.csv"
run_select --include overcast --exclude rain,partial,'alternate-route*' --name overcast \
  --out "$out_dir/overcast.csv"
run_select --include night --exclude partial --name night --out "$out_dir/night.csv"

for table in traversals overcast night; do
  echo "$out_dir/$table.csv: $(grep -vc -e '^#' -e '^traversal,' "$out_dir/$table.csv") traversals"
done
