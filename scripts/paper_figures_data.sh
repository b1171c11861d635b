#!/usr/bin/env bash
# Inputs of scripts/paper_figures.py that the protocol runs do not keep (docs/RESULTS.md,
# "The paper's figures"): random door data for the training-data histogram, faithful slider
# priors at L = 10 and 30 (first L mechanisms of the GP-UCB data of seeds 0-99; L = 100 is the
# shipped assets/priors/faithful-L100/slider.safetensors), and the prior maps on two novel
# sliders of both recipes — paper-plus's are model 0 of the paper-plus.toml run at L = 10, 30
# and 100 (PLUS=runs/experiments/paper-plus/models by default; its L = 100 is
# assets/priors/L100/slider.safetensors). Output under runs/paper-figures/; files are reused.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${ARTICULATE_BIN:-${CARGO_TARGET_DIR:-target}/debug/articulate}
D=runs/augment/data-slider-100
O=runs/paper-figures
[[ -f $D/dataset.json ]] || "$B" collect --domain slider --mechanisms 100 --interactions 100 --out "$D"
[[ -f runs/augment/data-door-100/dataset.json ]] || "$B" collect --domain door --mechanisms 100 --interactions 100 --out runs/augment/data-door-100
[[ -f $O/data-door-random-100/dataset.json ]] ||
    "$B" collect --domain door --strategy random --mechanisms 100 --interactions 100 --out $O/data-door-random-100
P=${PLUS:-runs/experiments/paper-plus/models}
for l in 10 30; do
    [[ -f $O/faithful-$l.safetensors ]] || "$B" train --data $D --l $l --out $O/faithful-$l.safetensors --epochs 10
done
mkdir -p $O/maps
for seed in 1000002 1000003; do
    for spec in faithful:10:$O/faithful-10.safetensors faithful:30:$O/faithful-30.safetensors \
        faithful:100:assets/priors/faithful-L100/slider.safetensors plus:10:$P/slider-gp-ucb-model0-L10.safetensors \
        plus:30:$P/slider-gp-ucb-model0-L30.safetensors plus:100:assets/priors/L100/slider.safetensors; do
        IFS=: read -r recipe l file <<<"$spec"
        "$B" prior-map --domain slider --seed $seed --prior "$file" --size 101 --json $O/maps/$recipe-$l-$seed.json
    done
done
