#!/usr/bin/env bash
# The symmetry-augmentation study of docs/RESULTS.md ("Zero-shot CPP"): one domain, GP-UCB data
# from training seeds, priors trained with and without `training.augment = "symmetry"`, each
# evaluated (CPP, whose session also yields NN-only and CPP-T) on a set of novel seeds.
#
#   scripts/augment_study.sh DOMAIN L SEED_START [RECIPE...]
#
# DOMAIN slider|door; L training mechanisms (seeds 0..L-1, M = 100 GP-UCB interactions each);
# SEED_START the first of 50 evaluation seeds (validation: 900000; test: 1000000, 2000000).
# A RECIPE is NAME:EPOCHS:AUGMENT:NORMALISE[:SCHEDULE[:EXTRA-TRAIN-FLAGS]] (e.g. plus:100:symmetry:1:cosine). Output under
# runs/augment/DOMAIN-L/; data and trained priors are reused when present.
set -euo pipefail
cd "$(dirname "$0")/.."
domain=$1 l=$2 seeds=$3
shift 3
recipes=("$@")
((${#recipes[@]})) || recipes=(faithful:10:none:0 plus:30:symmetry:1)
bin=${ARTICULATE_BIN:-${CARGO_TARGET_DIR:-target}/debug/articulate}
root=runs/augment/$domain-$l
data=runs/augment/data-$domain-$l
[[ -f $data/dataset.json ]] || "$bin" collect --domain "$domain" --mechanisms "$l" --interactions 100 --out "$data"
for recipe in "${recipes[@]}"; do
    IFS=: read -r name epochs augment normalise schedule extra <<<"$recipe"
    prior=$root/$name.safetensors
    flags=(--epochs "$epochs" --augment "$augment" --schedule "${schedule:-constant}")
    # shellcheck disable=SC2206
    [[ -n ${extra:-} ]] && flags+=($extra)
    [[ $normalise == 1 ]] && flags+=(--normalise-actions)
    [[ -f $prior ]] || "$bin" train --data "$data" --out "$prior" "${flags[@]}"
    for t in 10; do
        "$bin" evaluate --domain "$domain" --agent cpp --prior "$prior" --seed-start "$seeds" --count 50 \
            --json "$root/eval-$seeds/$name-cpp.json"
        "$bin" evaluate --domain "$domain" --agent cpp-t --t "$t" --prior "$prior" --seed-start "$seeds" --count 50 \
            --json "$root/eval-$seeds/$name-cpp-t.json"
        "$bin" evaluate --domain "$domain" --agent nn-only --prior "$prior" --seed-start "$seeds" --count 50 \
            --json "$root/eval-$seeds/$name-nn-only.json"
    done
done
[[ -f $root/eval-$seeds/gp-ucb.json ]] ||
    "$bin" evaluate --domain "$domain" --agent gp-ucb --seed-start "$seeds" --count 50 --json "$root/eval-$seeds/gp-ucb.json"
python3 scripts/summarise.py "$root/eval-$seeds"
