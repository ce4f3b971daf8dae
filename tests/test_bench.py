"""repro bench: every damper's loop against its plant alone, and the contest's throughput
(``bench --sweep``). Structure and consistency only: speeds are the machine's business."""

from __future__ import annotations

import dataclasses
import re

import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.model.params import BASE_FILE
from repro.runs.experiment import load_experiment, run_config
from repro.studies import bench
from repro.studies.bench import ContestThroughput, dampers_in_turn, run_contest_throughput


def test_contest_throughput_pairs_each_round_with_its_loop_alone():
    # rounds of 0.2, 0.1 and 0.25 s per run of the loop alone; 1 worker at 4, 8, 3 runs/s
    # (shares 0.8, 0.8, 0.75: median 0.8), 2 workers at 7.2, 15.2, 6.0 (per worker 0.72,
    # 0.76, 0.75; speed-ups 1.8, 1.9, 2.0)
    b = ContestThroughput(points=4, duration=8.0, dampers=("none", "pd"),
                          rates={1: (4.0, 8.0, 3.0), 2: (7.2, 15.2, 6.0)},
                          loop_times=(0.2, 0.1, 0.25), loads={1: (1.0,) * 3, 2: (1.0,) * 3},
                          startup={1: 1.0, 2: 1.0})
    assert b.rounds == 3 and b.loop_rate == pytest.approx(5.0)
    assert b.per_worker_share(1) == pytest.approx(0.8)
    assert b.per_worker_share(2) == pytest.approx(0.75)
    assert b.speedup == pytest.approx(1.9)  # the median of the pairs, not 7.2 / 4
    assert b.median_rate(2) == pytest.approx(7.2)


def test_dampers_take_turns():
    configs = {k: {"run": {"damper": d}} for k, d in
               [("a1", "pd"), ("a2", "pd"), ("a3", "pd"), ("b1", "nn"), ("c1", "none")]}
    assert list(dampers_in_turn(configs)) == ["a1", "b1", "c1", "a2", "a3"]


@pytest.fixture(scope="module")
def tiny_configs() -> dict[str, dict]:
    fig8 = load_experiment("fig8")
    out = {}
    for label, damper in (("none", "none"), ("pd", "pd"), ("nn", "nn")):
        spec = dataclasses.replace(fig8.run("nn" if damper == "nn" else "kd0"), label=label,
                                   damper=damper, duration=0.1)
        out[label] = run_config(fig8, spec)
    return out


def test_contest_throughput_runs_rounds_on_a_pool(tiny_configs):
    b = run_contest_throughput(tiny_configs, workers=(1,), points=2, rounds=2)
    assert set(b.rates) == {1} and len(b.rates[1]) == 2 == b.rounds
    assert all(r > 0 for r in b.rates[1]) and all(t > 0 for t in b.loop_times)
    assert len(b.loads[1]) == 2 and b.startup[1] > 0
    assert b.dampers == ("none", "pd", "nn") and b.duration == pytest.approx(0.1)
    assert b.per_worker_share(1) > 0


def test_bench_prints_each_dampers_share_of_its_plant_alone(tmp_path):
    short = tmp_path / "short.toml"
    short.write_text(f'inherits = "{BASE_FILE}"\n[bench]\nduration = 0.5\n')
    r = CliRunner().invoke(main, ["bench", "--runs", "3", "--params", str(short),
                                  "-d", "rigid", "-d", "pd"])
    assert r.exit_code == 0, r.output
    rows = re.findall(r"^(rigid|pd)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s+([\d.e+-]+)$",
                      r.output, re.M)
    assert [row[0] for row in rows] == ["rigid", "pd"]
    for _, loop, plant, share, diff in rows:
        assert float(loop) > 0 and float(plant) > 0 and float(share) > 0
        assert float(diff) == 0.0  # the plant alone repeats the loop's joint angles
    assert "load average" in r.output
    assert "NN damper" not in r.output  # only the loops asked for


def test_bench_sweep_prints_the_contest_throughput(monkeypatch, tiny_configs):
    monkeypatch.setattr(bench, "contest_configs", lambda duration, condition: tiny_configs)
    monkeypatch.setattr(bench, "run_contest_throughput",
                        lambda configs, workers, points, rounds, progress: ContestThroughput(
                            points=points, duration=0.1, dampers=("none", "pd", "nn"),
                            rates={1: (2.0,) * rounds, 2: (3.8,) * rounds},
                            loop_times=(0.4,) * rounds, loads={1: (0.5,) * rounds,
                                                               2: (0.7,) * rounds},
                            startup={1: 2.0, 2: 3.0}))
    r = CliRunner().invoke(main, ["bench", "--sweep", "--runs", "3", "--points", "2"])
    assert r.exit_code == 0, r.output
    assert re.search(r"^1 worker\s+2\.00\s+2\.00, 2\.00, 2\.00\s+0\.80\s+0\.50-0\.50", r.output,
                     re.M), r.output
    assert re.search(r"^2 workers\s+3\.80\s+.*0\.76\s+0\.70-0\.70", r.output, re.M), r.output
    assert "speed-up 2 workers / 1 worker 1.90x" in r.output


def test_bench_sweep_refuses_a_parameter_file(tmp_path):
    r = CliRunner().invoke(main, ["bench", "--sweep", "--params", str(BASE_FILE)])
    assert r.exit_code == 2 and "--params" in r.output and "Traceback" not in r.output
