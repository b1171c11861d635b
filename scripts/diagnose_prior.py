#!/usr/bin/env python3
"""Why NN-only (the prior's argmax, T = 0) rarely succeeds: compare its tested action with the
ground-truth action of each mechanism.

    articulate evaluate --domain slider --agent nn-only --count 50 --json runs/nn-slider.json
    python3 scripts/diagnose_prior.py runs/nn-slider.json [path/to/articulate]

Prints, per mechanism kind, the median and quartiles of the parameter errors of the tested
action and how many tests fall inside the reference's success tolerances (spec §7.3).
"""
import json, math, statistics, subprocess, sys

path = sys.argv[1]
exe = sys.argv[2] if len(sys.argv) > 2 else "articulate"
ev = json.load(open(path))
domain = ev["config"]["evaluate"]["domain"]


def wrap(x, period):
    """x folded into [-period/2, period/2)."""
    return (x + period / 2) % period - period / 2


def quart(v):
    v = sorted(v)
    q = statistics.quantiles(v, n=4, method="inclusive") if len(v) > 1 else [v[0]] * 3
    return f"median {q[1]:.3f} (q25 {q[0]:.3f}, q75 {q[2]:.3f})"


rows = []
for o in ev["per_mechanism"]:
    if not o.get("final_action"):
        sys.exit("this results file has no final_action (made before it was recorded); re-run evaluate")
    gt = json.loads(subprocess.run([exe, "act", "--domain", domain, "--seed", str(o["seed"]), "--ground-truth", "--json"],
                                   check=True, capture_output=True, text=True).stdout)
    best = gt["results"][0]["action"]
    a = o["final_action"]
    if domain == "slider":
        # Pitch is a line direction (pitch and pitch ± π are the same line); q's sign picks the way.
        rows.append({"pitch_error": abs(wrap(a[0] - best[0], math.pi)), "q_fraction": abs(a[1]) / abs(best[1]),
                     "range": 2 * abs(best[1]), "regret": o["final_regret"]})
    else:
        rows.append({"pitch_error": abs(wrap(a[0] - best[0], 2 * math.pi)), "radius_error": a[1] - best[1],
                     "q": a[2], "regret": o["final_regret"]})

print(f"{domain}: {len(rows)} mechanisms, {sum(r['regret'] < 0.05 for r in rows)} successes")
print("  |pitch error| (rad):", quart([r["pitch_error"] for r in rows]))
if domain == "slider":
    print("  |q| / (range/2):", quart([r["q_fraction"] for r in rows]))
    # §7.3: success needs |δ| ≲ 0.2 rad (range 0.1), 0.07 (range 0.3), 0.04 (range 0.5).
    tol = lambda r: 0.2 if r["range"] <= 0.15 else 0.07 if r["range"] <= 0.4 else 0.04
    print("  inside the pitch tolerance for their range:", sum(r["pitch_error"] <= tol(r) for r in rows))
    print("  q long enough (>= 0.95 range/2):", sum(r["q_fraction"] >= 0.95 for r in rows))
else:
    print("  radius error (m):", quart([r["radius_error"] for r in rows]))
    print("  |radius error| <= 0.01 m:", sum(abs(r["radius_error"]) <= 0.01 for r in rows))
    print("  |pitch error| <= 0.1 rad:", sum(r["pitch_error"] <= 0.1 for r in rows))
    print("  hinge on the wrong side (|pitch error| > pi/2):", sum(r["pitch_error"] > math.pi / 2 for r in rows))
    print("  q <= -1.473 (opens far enough):", sum(r["q"] <= -1.473 for r in rows))
