"""`homa rendezvous` as a user runs it (HOMA Table 1, the defaults): wall time from an empty cache (cold) and
again with that cache (warm), the compilation inside the cold run, and whether both runs wrote the same plan.

Each run is a new process started as the `homa` command starts (`homa_jax.cli.main`), with a listener on
JAX's compilation events: XLA compilation (backend) and tracing plus lowering to StableHLO (nested traces,
an inner jit inside an outer one, count in both, so that sum is an upper bound).
Run: python benchmarks/cli_rendezvous.py [--seed N]
"""
from __future__ import annotations

import _common  # noqa: F401  (takes benchmarks/ off sys.path)

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = """
import collections, json, sys
import jax.monitoring
spent = collections.Counter()
jax.monitoring.register_event_duration_secs_listener(lambda event, seconds, **_: spent.update({event: seconds}))
from homa_jax.cli import main
code = main(sys.argv[1:])
print(json.dumps({"rc": code, "xla_s": spent["/jax/core/compile/backend_compile_duration"],
                  "trace_lower_s": spent["/jax/core/compile/jaxpr_trace_duration"]
                  + spent["/jax/core/compile/jaxpr_to_mlir_module_duration"]}), file=sys.stderr)
"""


def run(out: Path, cache: Path, seed: int) -> dict:
    env = dict(os.environ, HOMA_JAX_CACHE=str(cache))
    t = time.perf_counter()
    child = subprocess.run([sys.executable, "-c", CHILD, "rendezvous", "--out", str(out), "--seed", str(seed)],
                           env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    stats = json.loads(child.stderr.strip().splitlines()[-1])
    optimiser = next(line for line in child.stdout.splitlines() if "evaluations in" in line)
    total = next(line for line in child.stdout.splitlines() if line.strip().startswith("total"))
    return dict(wall_s=wall, optimiser=optimiser.split(" in ")[1].split(" s")[0], total_dv=total.split()[-1], **stats)


def main():
    seed = int(sys.argv[sys.argv.index("--seed") + 1]) if "--seed" in sys.argv else 0
    print(_common.machine())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cold = run(tmp / "cold", tmp / "cache", seed)
        warm = run(tmp / "warm", tmp / "cache", seed)
        same = (tmp / "cold" / "plan.csv").read_bytes() == (tmp / "warm" / "plan.csv").read_bytes()
    print("| run | wall (s) | optimiser (s) | XLA compilation (s) | tracing + lowering (s) | total dv (km/s) |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, r in (("cold (empty cache)", cold), ("warm (same cache)", warm)):
        print(f"| {name} | {r['wall_s']:.1f} | {r['optimiser']} | {r['xla_s']:.1f} | {r['trace_lower_s']:.1f} | "
              f"{r['total_dv']} |")
    print(f"same plan.csv from both runs: {same}; exit codes {cold['rc']} and {warm['rc']}")


if __name__ == "__main__":
    main()
