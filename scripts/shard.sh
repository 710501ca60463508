#!/usr/bin/env bash
# One share of a big `plan` (or `eval`) batch, for a batch system that runs many copies of a job with an index:
#   Slurm array job:         sbatch --array=1-16 scripts/shard.sh plan /data/recordings out/
#   Kubernetes indexed Job:  completionMode: Indexed, completions: 16, command: [scripts/shard.sh, plan, /data, /out/]
#                            (set SHARDS=16 in the pod's env; Kubernetes gives JOB_COMPLETION_INDEX, from 0)
#   by hand, or to test:     SHARDS=3 SHARD=2 scripts/shard.sh plan data out/
# Each copy writes OUT/part-KKKK-of-NNNN.jsonl (JSON lines, one per input file or recording frame; for eval, one
# per scene). The shares are contiguous and in input order, so concatenating the parts in K order gives exactly the
# lines of one run over everything:
#   cat out/part-*-of-0016.jsonl > all.jsonl      (the zero-padded names sort in K order)
# Usage: scripts/shard.sh plan|eval INPUT... OUT_DIR [-- extra flags for the command]
# NOZZLE_GRASP (default: nozzle-grasp on PATH, else target/release/nozzle-grasp) names the binary.
set -euo pipefail
cmd="$1"; shift
args=(); extra=()
while (($#)); do
  if [[ "$1" == "--" ]]; then shift; extra=("$@"); break; fi
  args+=("$1"); shift
done
out="${args[-1]}"; unset 'args[-1]'
if [[ -n "${SLURM_ARRAY_TASK_ID:-}" ]]; then
  # Slurm arrays may start at 0 or 1; shares count from 1.
  min="${SLURM_ARRAY_TASK_MIN:-1}"
  k=$((SLURM_ARRAY_TASK_ID - min + 1))
  n="${SLURM_ARRAY_TASK_COUNT:?Slurm did not set SLURM_ARRAY_TASK_COUNT}"
elif [[ -n "${JOB_COMPLETION_INDEX:-}" ]]; then
  k=$((JOB_COMPLETION_INDEX + 1))
  n="${SHARDS:?set SHARDS to the number of completions of the Job}"
else
  k="${SHARD:?set SHARD from 1 to N and SHARDS to N, or run under Slurm or a Kubernetes indexed Job}"
  n="${SHARDS:?set SHARDS}"
fi
bin="${NOZZLE_GRASP:-$(command -v nozzle-grasp || echo target/release/nozzle-grasp)}"
mkdir -p "$out"
part=$(printf '%s/part-%04d-of-%04d.jsonl' "$out" "$k" "$n")
case "$cmd" in
  plan) "$bin" plan "${args[@]}" --shard "$k/$n" --json "$part.tmp" -q "${extra[@]}" || rc=$? ;;
  eval) "$bin" eval "${args[@]}" --shard "$k/$n" --json-lines -q "${extra[@]}" > "$part.tmp" || rc=$? ;;
  *) echo "scripts/shard.sh: expected plan or eval, got '$cmd'" >&2; exit 2 ;;
esac
# plan exits 4/5 when some input has no rim/grasp: the part is still complete. 2 is a bad input: keep going too,
# the failure is in the part's lines. Anything else (a crash) leaves no part.
case "${rc:-0}" in 0|2|4|5) mv "$part.tmp" "$part" ;; *) echo "share $k/$n failed ($rc)" >&2; exit "$rc" ;; esac
