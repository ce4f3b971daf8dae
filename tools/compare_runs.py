"""Check that a change to the loop leaves the runs' numbers as they were (issue 25).

    PYTHONPATH=<old tree> python tools/compare_runs.py dump /tmp/old.npz
    PYTHONPATH=<new tree> python tools/compare_runs.py dump /tmp/new.npz
    python tools/compare_runs.py compare /tmp/old.npz /tmp/new.npz

``dump`` runs a representative set of closed-loop configs (the figure experiments' runs, every
built-in damper, rigid control, the other estimators and velocity sources, noise-free sensors,
an unstable run) for a short ``--duration`` through :func:`repro.loop.execute.execute_run`,
the workers' code path, and writes every stored column of every run to one .npz. ``compare``
prints, column by column, whether the two files agree to the bit and else the largest
absolute difference; it exits 1 if any run differs in status, length or a column's bits.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from typing import Any

import numpy as np


def _configs(duration: float, overrides: dict[str, Any] | None = None
             ) -> dict[str, dict[str, Any]]:
    """Run configs by name: the figure experiments' runs and variants of one of them, with the
    parameter ``overrides`` (e.g. {"nn.kernel": "numpy"}) applied to every one."""
    from repro.runs.experiment import experiment_configs, load_experiment, run_config

    overrides = overrides or {}
    configs: dict[str, dict[str, Any]] = {}
    for name in ("fig7", "fig8", "fig9", "fig10"):
        e = load_experiment(name)
        e = dataclasses.replace(e, params=e.params.replace(**overrides),
                                runs=tuple(dataclasses.replace(r, duration=duration)
                                           for r in e.runs))
        for label, config in experiment_configs(e).items():
            if ".s" in label and not label.endswith(".s1"):  # one extra network seed is plenty
                continue
            configs[f"{name}/{label}"] = config
    base = load_experiment("fig8")
    run = dataclasses.replace(base.runs[0], duration=duration)
    variants: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
        "rigid": ({"damper": "none"}, {}),
        "pd-kdv": ({"damper": "pd", "kdp": 8.0, "kdv": 2.0}, {}),
        "lqr": ({"damper": "lqr"}, {}),
        "lqg": ({"damper": "lqg"}, {}),
        "sof": ({"damper": "sof"}, {}),
        "nn-linear": ({"damper": "nn"}, {"sensors.estimator": "linear"}),
        "nn-newton": ({"damper": "nn"}, {"sensors.estimator": "newton"}),
        "nn-true": ({"damper": "nn"}, {"sensors.estimator": "true"}),
        "nn-differentiated": ({"damper": "nn"}, {"sensors.velocity_source": "differentiated"}),
        "nn-noisefree": ({"damper": "nn"}, {"sensors.position_noise_std": 0.0,
                                            "sensors.velocity_noise_std": 0.0,
                                            "sensors.adc_bits": 0}),
        "nn-highpass": ({"damper": "nn"}, {"damper.deflection_reference": "high-pass"}),
        "nn-cm-deg": ({"damper": "nn"}, {"damper.delta_units": "cm-deg"}),
        "nn-initial-rest": ({"damper": "nn"}, {"damper.deflection_reference": "initial-rest",
                                               "damper.delta_units": "mm-mrad"}),
        "pd-mm-mrad": ({"damper": "pd", "kdp": 8.0, "kdv": 2.0}, {"damper.delta_units": "mm-mrad"}),
        "rigid-newton": ({"damper": "none"}, {"sensors.estimator": "newton"}),
        # stopped early by a tight bound: the loop's "unstable" path
        "pd-unstable": ({"damper": "pd", "kdp": 8.0}, {"simulation.unstable_joint_error": 0.02}),
        "nn-unstable": ({"damper": "nn"}, {"simulation.unstable_joint_error": 0.02}),
    }
    for name, (run_changes, param_changes) in variants.items():
        e = dataclasses.replace(base, params=base.params.replace(**{**overrides,
                                                                    **param_changes}))
        configs[f"variant/{name}"] = run_config(e, dataclasses.replace(run, label=name,
                                                                       **run_changes))
    return configs


def dump(path: str, duration: float, overrides: dict[str, Any] | None = None) -> None:
    """Run the configs (with the parameter ``overrides``) and write their columns (and
    status, reason) to ``path`` (.npz)."""
    from repro.loop.execute import execute_run

    arrays: dict[str, np.ndarray] = {}
    meta: dict[str, Any] = {}
    start = time.perf_counter()
    for name, config in _configs(duration, overrides).items():
        outcome = execute_run(config)
        meta[name] = {"status": outcome.status, "reason": outcome.reason,
                      "columns": sorted(outcome.columns)}
        for column, values in outcome.columns.items():
            arrays[f"{name}|{column}"] = np.asarray(values)
        print(f"{name}: {outcome.status} {outcome.reason[:70]}", file=sys.stderr)
    arrays["__meta__"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    print(f"{len(meta)} runs in {time.perf_counter() - start:.1f} s -> {path}", file=sys.stderr)


def compare(old_path: str, new_path: str, verbose: bool = False) -> int:
    """Print the differences of two dumps; 0 if all runs agree to the bit, else 1."""
    old, new = np.load(old_path), np.load(new_path)
    meta_old = json.loads(str(old["__meta__"]))
    meta_new = json.loads(str(new["__meta__"]))
    bad = 0
    for name in sorted(set(meta_old) | set(meta_new)):
        a, b = meta_old.get(name), meta_new.get(name)
        if a is None or b is None:
            print(f"{name}: only in {'new' if a is None else 'old'}")
            bad += 1
            continue
        notes = []
        if (a["status"], a["reason"]) != (b["status"], b["reason"]):
            notes.append(f"status {a['status']!r} {a['reason']!r} -> {b['status']!r} "
                         f"{b['reason']!r}")
        worst, worst_col, differing = 0.0, "", []
        for column in sorted(set(a["columns"]) | set(b["columns"])):
            key = f"{name}|{column}"
            if key not in old or key not in new:
                notes.append(f"column {column} only in {'new' if key not in old else 'old'}")
                continue
            x, y = old[key], new[key]
            if x.shape != y.shape:
                notes.append(f"{column} shape {x.shape} -> {y.shape}")
                continue
            if x.tobytes() == y.tobytes():
                continue
            diff = float(np.nanmax(np.abs(x - y))) if x.size else 0.0
            differing.append(f"{column} {diff:.3g}")
            if diff >= worst:
                worst, worst_col = diff, column
        if differing:
            notes.append(f"{len(differing)} columns differ, max |diff| {worst:.3g} ({worst_col})"
                         + (": " + ", ".join(differing) if verbose else ""))
        if notes:
            bad += 1
            print(f"{name}: " + "; ".join(notes))
        else:
            print(f"{name}: identical to the bit ({len(a['columns'])} columns, "
                  f"{a['status']})")
    print(f"{len(meta_old)} runs: {'all identical to the bit' if not bad else f'{bad} differ'}")
    return 1 if bad else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    d = sub.add_parser("dump")
    d.add_argument("path")
    d.add_argument("--duration", type=float, default=2.5, help="s simulated per run")
    d.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="a parameter for every run, e.g. nn.kernel=numpy (repeatable; the "
                        "value is read as JSON, else as a string)")
    c = sub.add_parser("compare")
    c.add_argument("old")
    c.add_argument("new")
    c.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args()
    if args.command == "dump":
        overrides = {}
        for item in args.param:
            key, _, value = item.partition("=")
            try:
                overrides[key] = json.loads(value)
            except json.JSONDecodeError:
                overrides[key] = value
        dump(args.path, args.duration, overrides)
        return 0
    return compare(args.old, args.new, args.verbose)


if __name__ == "__main__":
    sys.exit(main())
