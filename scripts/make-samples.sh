#!/usr/bin/env bash
# Rebuilds the sample scans in data/ (or in DIR) with the seeds data/README.md lists, then runs `eval` on them: the
# evaluation set and the numbers README.md quotes. The renderer is deterministic for a seed, so data/ comes back
# byte for byte. Usage: bash scripts/make-samples.sh [DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-data}"
mkdir -p "$out"
cargo build --release --quiet
bin=target/release/nozzle-grasp
"$bin" synth --target star24c --profile cone --distance 0.75 --tilt-deg 30 --background lab --seed 1 --png -o "$out/star24c-lab"
"$bin" synth --target star13b --distance 0.45 --tilt-deg 15 --seed 4 --png -o "$out/star13b-cone"
"$bin" synth --target star48b --profile bell --distance 2.2 --tilt-deg 20 --background wall --seed 3 --png -o "$out/star48b-bell-wall"
"$bin" synth --target star13b --closeup --distance 0.35 --tilt-deg 40 --seed 2 --png -o "$out/star13b-closeup"
"$bin" synth --target star48b --closeup --distance 0.4 --tilt-deg 35 --seed 5 --png -o "$out/star48b-closeup"
# Only star13b-closeup keeps its PLY (the binary-PLY sample); the others are read from their depth images.
for n in star24c-lab star13b-cone star48b-bell-wall star48b-closeup; do rm -f "$out/$n.ply"; done
"$bin" eval "$out"
