#!/usr/bin/env bash
# Slider data scaling beyond the paper's L (#12 "Deliver: the scaling figure"): one model per
# recipe and L, trained on the first L of one GP-UCB collection (training seeds 0…L−1, M = 100),
# evaluated with NN-only and CPP on 50 novel sliders.
#
#   scripts/slider_scaling.sh SEED_START [L ...]        # default L: 10 30 100 300 1000 2000
#
# Recipes: faithful (the reference: 10 epochs, raw actions, no augmentation) and paper-plus
# (symmetry, cosine, normalised actions, 100 epochs) whose epochs above L = 100 are cut to keep
# the optimiser steps of L = 100 (10,000 mechanism passes: 33 epochs at 300, 10 at 1,000, 5 at
# 2,000) — the budget the door models at L = 1,000 had. Output under runs/scaling/; data, models
# and evaluations are reused when present. One queue of trainings per recipe, side by side, one
# libtorch thread each.
set -euo pipefail
cd "$(dirname "$0")/.."
seeds=$1
shift
ls=("${@:-10 30 100 300 1000 2000}")
read -r -a ls <<< "${ls[*]}"
bin=${ARTICULATE_BIN:-${CARGO_TARGET_DIR:-target}/debug/articulate}
root=runs/scaling
max=0
for l in "${ls[@]}"; do ((l > max)) && max=$l; done
data=$root/data-slider-$max
[[ -f $data/dataset.json ]] || "$bin" collect --domain slider --mechanisms "$max" --interactions 100 --out "$data"
model() {
    local recipe=$1 l=$2 out=$root/$1-L$2.safetensors
    [[ -f $out ]] && return
    case $recipe in
        faithful) "$bin" train --data "$data" --l "$l" --out "$out" --seed 0 --threads 1 ;;
        paper-plus)
            local epochs=$((l > 100 ? 10000 / l : 100))
            "$bin" train --data "$data" --l "$l" --out "$out" --epochs "$epochs" --augment symmetry --schedule cosine \
                --normalise-actions --seed 0 --threads 1 ;;
    esac
}
queue() { for l in "${ls[@]}"; do model "$1" "$l"; done; }
queue faithful &
first=$!
queue paper-plus &
wait $!
wait $first
out=$root/eval-$seeds
mkdir -p "$out"
for l in "${ls[@]}"; do for r in faithful paper-plus; do for a in nn-only cpp; do
    f=$out/$r-L$l-$a.json
    [[ -f $f ]] || "$bin" evaluate --domain slider --agent $a --prior "$root/$r-L$l.safetensors" --seed-start "$seeds" \
        --count 50 --json "$f"
done; done; done
echo "evaluations in $out"
