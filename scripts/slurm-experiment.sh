#!/usr/bin/env bash
# One shard of a protocol run as a Slurm job-array task. The protocol's jobs (each baseline and
# each model: its data, trainings and evaluations) are independent; task i of n runs jobs
# k ≡ i (mod n) into the shared output folder, then one merge writes the results, equal to a
# one-process run (tested with three shard processes in tests/spec.rs).
#
#   jid=$(sbatch --parsable --array=0-7 scripts/slurm-experiment.sh experiments/paper-plus.toml runs/pp)
#   sbatch --dependency=afterok:$jid --wrap "target/release/articulate experiment \
#          --config experiments/paper-plus.toml --out runs/pp --merge"
#
# The output folder must be on a file system every node sees. Shards resume like one process
# (finished units are skipped), so a failed task can simply be resubmitted. Build once first
# (`cargo build --release`); ARTICULATE_BIN overrides the binary.
#SBATCH --job-name=articulate
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=08:00:00
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
exp=${1:?experiment file}
out=${2:?output folder}
n=${SLURM_ARRAY_TASK_COUNT:?submit as a job array: sbatch --array=0-(n-1)}
i=${SLURM_ARRAY_TASK_ID:?}
bin=${ARTICULATE_BIN:-target/release/articulate}
exec "$bin" experiment --config "$exp" --out "$out" --shard "$i/$n"
