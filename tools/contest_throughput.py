"""The contest's throughput on 1 and 2 workers against the loop alone, for any tree (issue 25's
before/after table: the code before it has no ``repro bench --sweep``).

    PYTHONPATH=<tree> python tools/contest_throughput.py [--rounds 3]

The procedure of :func:`repro.studies.bench.run_contest_throughput`, written only against the
APIs every tree since the contest has (``load_contest_spec``, ``first_round_configs``,
``build_run``, ``simulate``, ``ProcessExecutor``, ``run_points``): the first condition's
first-round runs, the dampers taken in turn, warm pools; each round times the runs' closed loop
alone in this process (the plant built beforehand), then all of them on 1 and on 2 workers
(results stored into a scratch store, as the contest stores them). Prints each round and the
medians: runs/s per worker times the loop's s per run (issue 25: >= 0.8) and 2 workers' rate
over 1 worker's (>= 1.8x).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
import time
from typing import Any


def first_round(condition: int = 0) -> dict[str, dict[str, Any]]:
    """The contest's first-round configs in its ``condition``-th condition, the dampers' runs
    taken in turn (consecutive runs are of different dampers)."""
    from repro.identify.signs import SignMatrices
    from repro.studies.contest import first_round_configs, load_contest_spec

    spec = load_contest_spec()
    spec = dataclasses.replace(spec, conditions=(spec.conditions[condition],))
    configs = first_round_configs(spec, SignMatrices())
    by_damper: dict[str, list[str]] = {}
    for key, config in configs.items():
        by_damper.setdefault(config["run"]["damper"], []).append(key)
    longest = max(map(len, by_damper.values()))
    order = [keys[i] for i in range(longest) for keys in by_damper.values() if i < len(keys)]
    return {key: configs[key] for key in order}


def loop_alone(config: dict[str, Any]) -> float:
    """Wall time (s) of the run's closed loop alone, its parts and plant built beforehand."""
    from repro.loop.execute import build_run
    from repro.loop.simulate import simulate
    from repro.model.plant import ExudynPlant

    parts = build_run(config)
    plant = ExudynPlant(parts.params)
    start = time.perf_counter()
    simulate(parts.params, parts.motion, parts.duration, damper=parts.damper, plant=plant)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    from repro.runs.executors import ProcessExecutor, run_points
    from repro.runs.store import RunStore

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="timed rounds (default 3)")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    configs = first_round()
    dampers = list(dict.fromkeys(c["run"]["damper"] for c in configs.values()))
    first = {c["run"]["damper"]: c for c in reversed(list(configs.values()))}
    # every damper's first run, 0.25 s, twice a worker: imports, Exudyn, the caches
    warm = {f"warm/{d}/{j}": {**c, "run": {**c["run"], "label": f"warm{j}", "duration": 0.25}}
            for d, c in first.items() for j in range(4)}
    for config in list(warm.values())[:len(first)]:
        loop_alone(config)
    print(f"{len(configs)} runs a round, dampers {', '.join(dampers)}, {args.rounds} rounds",
          flush=True)
    rates: dict[int, list[float]] = {1: [], 2: []}
    shares: dict[int, list[float]] = {1: [], 2: []}
    pools = {n: ProcessExecutor(n) for n in rates}
    try:
        for pool in pools.values():
            with tempfile.TemporaryDirectory() as tmp:
                run_points(warm, RunStore(tmp), pool, force=True)
        for i in range(args.rounds):
            loop = sum(map(loop_alone, configs.values())) / len(configs)  # s per run
            for n, pool in pools.items():
                with tempfile.TemporaryDirectory() as tmp:
                    start = time.perf_counter()
                    run_points(configs, RunStore(tmp), pool, force=True)
                    rates[n].append(len(configs) / (time.perf_counter() - start))
                shares[n].append(rates[n][-1] / n * loop)
            print(f"round {i + 1}: loop alone {1 / loop:.2f} runs/s, 1 worker "
                  f"{rates[1][-1]:.2f}, 2 workers {rates[2][-1]:.2f} runs/s; per worker / loop "
                  f"{shares[1][-1]:.2f}, {shares[2][-1]:.2f}; load {os.getloadavg()[0]:.2f}",
                  flush=True)
    finally:
        for pool in pools.values():
            pool.close()
    speedup = statistics.median(a / b for a, b in zip(rates[2], rates[1], strict=True))
    print(f"median: per worker / loop 1 worker {statistics.median(shares[1]):.2f}, 2 workers "
          f"{statistics.median(shares[2]):.2f}; speed-up {speedup:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
