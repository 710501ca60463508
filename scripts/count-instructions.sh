#!/usr/bin/env bash
# Instructions per plan (all threads), full search and tracked, on one file: the difference between 6 and 2 runs
# of `examples/plan_loop` under valgrind's cachegrind, over 4. A speed change's effect without the host's noise
# (on the shared VMs here wall time varies by ±20 % or more, the count by < 0.1 %); it does not see memory stalls
# or how well the two cores are shared, so time the benches as well. Not part of CI (installs valgrind).
#
#   scripts/count-instructions.sh [FILE] [TARGET] [TARGET_DIR]
#
# Defaults: data/star24c-lab-depth.png, star24c, target. A TARGET_DIR of another checkout's build (a git
# worktree with its own CARGO_TARGET_DIR) counts that build on the same file, for a peer in the same run.
set -euo pipefail
cd "$(dirname "$0")/.."
file="${1:-data/star24c-lab-depth.png}"
target="${2:-star24c}"
dir="${3:-target}"
command -v valgrind >/dev/null || { apt-get update -qq && apt-get install -y -qq valgrind >/dev/null; }
[[ "$dir" == target ]] && cargo build --release --quiet --example plan_loop
bin="$dir/release/examples/plan_loop"
count() { valgrind --tool=cachegrind --cache-sim=no --cachegrind-out-file=/dev/null "$bin" "$file" "$target" "$@" 2>&1 |
  awk '/I *refs/ { gsub(",", "", $NF); print $NF }'; }
for mode in full tracked; do
  two=$(count 2 "$mode")
  six=$(count 6 "$mode")
  echo "$mode: $(( (six - two) / 4 )) instructions per plan ($bin, $file, $target)"
done
