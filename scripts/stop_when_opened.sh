#!/usr/bin/env bash
# Both counts (faithful, and protocol.stop_when_opened) for GP-UCB and CPP with the faithful-L100
# and shipped priors on the test seeds 1,000,000+ (docs/RESULTS.md, "Counting when an exploration opens it").
set -euo pipefail
B=${ARTICULATE_BIN:-${CARGO_TARGET_DIR:-target}/debug/articulate}
out=runs/stop-when-opened
mkdir -p $out
for domain in slider door; do
  for cfg in faithful stop; do
    flag=(); [[ $cfg == stop ]] && flag=(--config experiments/recipes/stop-when-opened.toml)
    $B "${flag[@]}" evaluate --domain $domain --agent gp-ucb --seed-start 1000000 --count 50 --json $out/$domain-gp-ucb-$cfg.json
    for prior in faithful-L100/$domain $domain; do
      name=$(echo $prior | tr / -)
      $B "${flag[@]}" evaluate --domain $domain --agent cpp --prior assets/priors/$prior.safetensors --seed-start 1000000 --count 50 --json $out/$domain-cpp-$name-$cfg.json
    done
  done
done
