"""The simulator's ground truth for the analysis scripts (standard library only): the articulate
binary a script runs (`--bin PATH`, taken out of the arguments), and `act --ground-truth --json`
for one mechanism, run once per (domain, seed).
"""
import functools
import json
import subprocess


def binary(args: list, default: str = "target/debug/articulate") -> str:
    """The path after `--bin` in `args` (both removed from it), or `default`."""
    if "--bin" not in args:
        return default
    i = args.index("--bin")
    exe = args[i + 1]
    del args[i:i + 2]
    return exe


@functools.cache
def ground_truth(exe: str, domain: str, seed: int) -> dict:
    """`act --ground-truth --json`: the mechanism (`mechanism.params`) and the optimal action
    (`results[0].action`)."""
    out = subprocess.run([exe, "act", "--domain", domain, "--seed", str(seed), "--ground-truth", "--json"],
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out)
