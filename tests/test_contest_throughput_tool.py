"""tools/contest_throughput.py (issue 25's before/after table): it times the same runs, in the
same order, as ``repro bench --sweep`` (whose procedure it repeats against APIs every tree has),
and refuses a round count it cannot time. Speeds are the machine's business: not asserted."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from repro.studies.bench import contest_configs

_PATH = Path(__file__).resolve().parents[1] / "tools" / "contest_throughput.py"
_spec = importlib.util.spec_from_file_location("contest_throughput", _PATH)
tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tool)


def test_the_tool_times_bench_sweeps_runs_in_its_order():
    mine, bench = tool.first_round(), contest_configs()
    assert list(mine) == list(bench)
    assert mine == bench
    dampers = [c["run"]["damper"] for c in mine.values()]
    assert len(set(dampers[:6])) == 6  # the dampers taken in turn


def test_the_loop_alone_is_timed_without_its_set_up():
    config = next(iter(tool.first_round().values()))
    short = {**config, "run": {**config["run"], "duration": 0.1}}
    assert 0.0 < tool.loop_alone(short) < 5.0


def test_the_tool_refuses_no_rounds(capsys):
    with pytest.raises(SystemExit) as e:
        tool.main(["--rounds", "0"])
    assert e.value.code == 2
    assert "--rounds must be at least 1" in capsys.readouterr().err
