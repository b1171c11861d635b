#!/usr/bin/env bash
# The door data-mix study of docs/RESULTS.md ("Doors: why the prior is side-blind"): the paper
# protocol's five models at one L, each trained on its own GP-UCB data *and* Random data of the
# same mechanisms (model k: training seeds k*100000 + i, as `experiment`), with the shipped door
# recipe; every model evaluated (CPP, CPP-T, NN-only; CPP also with tests as GP data) on 50 novel
# doors.
#
#   scripts/mixed_data_study.sh L SEED_START [MODELS]
#   RECIPE=optimum0.1 TRAIN_FLAGS="--optimum-weight 0.1" scripts/mixed_data_study.sh 100 900000
#   EPOCHS=10 RECIPE=optimum0.1 TRAIN_FLAGS="--optimum-weight 0.1" scripts/mixed_data_study.sh 1000 900000 2
#
# EPOCHS (default 100) sets the training budget: at L = 1,000, 10 epochs take the optimiser
# steps of 100 epochs at L = 100.
#
# Output under runs/mixed/door-L/ (with RECIPE: the same data, models and evaluations under
# runs/mixed/door-L/RECIPE/, trained with TRAIN_FLAGS added); data and priors are reused when
# present. Trains two models at a time with one libtorch thread each.
set -euo pipefail
cd "$(dirname "$0")/.."
l=$1 seeds=$2 models=${3:-5}
bin=${ARTICULATE_BIN:-${CARGO_TARGET_DIR:-target}/debug/articulate}
root=runs/mixed/door-$l
models_dir=$root${RECIPE:+/$RECIPE}
mkdir -p "$models_dir"
model() {
    local k=$1 start=$(($1 * 100000))
    for s in gp-ucb random; do
        [[ -f $root/data-$s-$k/dataset.json ]] || "$bin" collect --domain door --strategy "$s" --mechanisms "$l" \
            --interactions 100 --seed-start "$start" --out "$root/data-$s-$k"
    done
    # shellcheck disable=SC2086 # TRAIN_FLAGS is a list of flags
    [[ -f $models_dir/model$k.safetensors ]] || "$bin" train --data "$root/data-gp-ucb-$k" --data "$root/data-random-$k" \
        --out "$models_dir/model$k.safetensors" --epochs "${EPOCHS:-100}" --augment symmetry --schedule cosine --normalise-actions \
        --seed "$k" --threads 1 ${TRAIN_FLAGS:-}
}
for ((k = 0; k < models; k += 2)); do
    model "$k" &
    ((k + 1 < models)) && model $((k + 1)) &
    wait
done
out=$models_dir/eval-$seeds
mkdir -p "$out"
for ((k = 0; k < models; k++)); do
    p=$models_dir/model$k.safetensors
    for a in cpp cpp-t nn-only; do
        "$bin" evaluate --domain door --agent $a --t 10 --prior "$p" --seed-start "$seeds" --count 50 --json "$out/m$k-$a.json"
    done
    "$bin" evaluate --config experiments/recipes/tests-become-data.toml --domain door --agent cpp --prior "$p" \
        --seed-start "$seeds" --count 50 --json "$out/m$k-cpp-tests-as-data.json"
    "$bin" diagnose --domain door --prior "$p" --seed-start "$seeds" --count 50 --json "$out/m$k-diagnose.diag"
done
# The models as one ensemble file, evaluated like a single prior.
ens=$models_dir/ensemble.safetensors
[[ -f $ens ]] || "$bin" ensemble $(for ((k = 0; k < models; k++)); do echo --prior "$models_dir/model$k.safetensors"; done) --out "$ens"
for a in cpp cpp-t nn-only; do
    "$bin" evaluate --domain door --agent $a --t 10 --prior "$ens" --seed-start "$seeds" --count 50 --json "$out/ens-$a.json"
done
