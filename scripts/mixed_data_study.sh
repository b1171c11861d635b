#!/usr/bin/env bash
# The door data-mix study of docs/RESULTS.md ("Doors: why the prior is side-blind"): the paper
# protocol's five models at one L, each trained on its own GP-UCB data *and* Random data of the
# same mechanisms (model k: training seeds k*100000 + i, as `experiment`), with the shipped door
# recipe; every model evaluated (CPP, CPP-T, NN-only; CPP also with tests as GP data) on 50 novel
# doors.
#
#   scripts/mixed_data_study.sh L SEED_START [MODELS]
#
# Output under runs/mixed/door-L/; data and priors are reused when present. Trains two models at
# a time with one libtorch thread each.
set -euo pipefail
cd "$(dirname "$0")/.."
l=$1 seeds=$2 models=${3:-5}
bin=${ARTICULATE_BIN:-${CARGO_TARGET_DIR:-target}/debug/articulate}
root=runs/mixed/door-$l
mkdir -p "$root"
model() {
    local k=$1 start=$(($1 * 100000))
    for s in gp-ucb random; do
        [[ -f $root/data-$s-$k/dataset.json ]] || "$bin" collect --domain door --strategy "$s" --mechanisms "$l" \
            --interactions 100 --seed-start "$start" --out "$root/data-$s-$k"
    done
    [[ -f $root/model$k.safetensors ]] || "$bin" train --data "$root/data-gp-ucb-$k" --data "$root/data-random-$k" \
        --out "$root/model$k.safetensors" --epochs 100 --augment symmetry --schedule cosine --normalise-actions \
        --seed "$k" --threads 1
}
for ((k = 0; k < models; k += 2)); do
    model "$k" &
    ((k + 1 < models)) && model $((k + 1)) &
    wait
done
out=$root/eval-$seeds
mkdir -p "$out"
for ((k = 0; k < models; k++)); do
    p=$root/model$k.safetensors
    for a in cpp cpp-t nn-only; do
        "$bin" evaluate --domain door --agent $a --t 10 --prior "$p" --seed-start "$seeds" --count 50 --json "$out/m$k-$a.json"
    done
    "$bin" evaluate --config experiments/recipes/tests-become-data.toml --domain door --agent cpp --prior "$p" \
        --seed-start "$seeds" --count 50 --json "$out/m$k-cpp-tests-as-data.json"
    "$bin" diagnose --domain door --prior "$p" --seed-start "$seeds" --count 50 --json "$out/m$k-diagnose.diag"
done
