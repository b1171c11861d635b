#!/usr/bin/env bash
# An experiment's models at one L on a second set of novel mechanisms (the issue's "the same
# numbers on a second set"): CPP, NN-only and CPP-T of every model's checkpoint, then pooled.
#   scripts/second_test_set.sh runs/experiments/paper-plus 100 2000000
# Output: RUN/second-test-SEED/DOMAIN/m{k}-{agent}.json and the pooled table on stdout.
set -euo pipefail
cd "$(dirname "$0")/.."
run=$1 l=$2 seed=${3:-2000000}
B=${ARTICULATE_BIN:-${CARGO_TARGET_DIR:-target}/debug/articulate}
for ckpt in "$run"/models/*-model[0-9]*-L"$l".safetensors; do
    name=$(basename "$ckpt" .safetensors)     # DOMAIN-STRATEGY-modelK-L<l>
    domain=${name%%-*}
    k=${name##*-model}; k=${k%%-L*}
    out="$run/second-test-$seed/$domain"
    mkdir -p "$out"
    for agent in cpp nn-only cpp-t; do
        [[ -f $out/m$k-$agent.json ]] ||
            "$B" evaluate --domain "$domain" --agent "$agent" --t 10 --prior "$ckpt" --seed-start "$seed" --count 50 \
                --json "$out/m$k-$agent.json" >/dev/null
    done
done
for domain in slider door; do
    [[ -d $run/second-test-$seed/$domain ]] || continue
    [[ -f $run/second-test-$seed/$domain/gp-ucb.json ]] ||
        "$B" evaluate --domain "$domain" --agent gp-ucb --seed-start "$seed" --count 50 \
            --json "$run/second-test-$seed/$domain/gp-ucb.json" >/dev/null
    echo "## $domain, L = $l, seeds $seed+"
    python3 scripts/pool_evaluations.py "$run/second-test-$seed/$domain" cpp nn-only cpp-t
    python3 - "$run/second-test-$seed/$domain/gp-ucb.json" <<'PY'
import json, sys
sys.path.insert(0, "scripts")
from quantiles import quantile
n = [o["interactions"] for o in json.load(open(sys.argv[1]))["per_mechanism"]]
print(f"GP-UCB, no prior: {quantile(n, 0.5):g} ({quantile(n, 0.25):g}–{quantile(n, 0.75):g})")
PY
done
