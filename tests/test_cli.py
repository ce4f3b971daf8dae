"""The command line: help, version, and the commands of the foundation."""

from __future__ import annotations

import re

from click.testing import CliRunner

from repro import __version__
from repro.cli import main


def run(*args):
    return CliRunner().invoke(main, list(args))


def test_help_lists_the_commands():
    r = run("--help")
    assert r.exit_code == 0
    for cmd in ("params", "plant", "bench", "reproduce"):
        assert re.search(rf"^\s+{cmd}\s", r.output, re.M), cmd
    for cmd in ("params", "plant", "bench", "reproduce"):
        assert run(cmd, "--help").exit_code == 0


def test_version():
    r = run("--version")
    assert r.exit_code == 0 and __version__ in r.output


def test_unknown_command_and_option_exit_2():
    assert run("fly").exit_code == 2
    assert run("bench", "--runs", "1").exit_code == 2  # a median needs >= 3 runs


def test_plant_reports_the_analytic_sag():
    r = run("plant")
    assert r.exit_code == 0
    sag = re.search(r"gamma (-?\d+\.\d+) mm", r.output).group(1)
    analytic = re.search(r"-m g / K_gamma\s+(-?\d+\.\d+) mm", r.output).group(1)
    assert sag == analytic
    assert "Hz" in r.output


def test_bench_prints_real_time_factor_and_error():
    r = run("bench", "--runs", "3")
    assert r.exit_code == 0, r.output
    rtf = float(re.search(r"real-time factor\s+([\d.]+)x", r.output).group(1))
    err = float(re.search(r"max joint-angle error\s+([\d.e+-]+) rad", r.output).group(1))
    assert rtf > 0
    assert err < 1e-6  # accuracy is deterministic, unlike speed: it is asserted


def test_reproduce_runs_the_baseline():
    r = run("reproduce")
    assert r.exit_code == 0, r.output
    assert "rigid-body control only" in r.output
    assert "RMS joint error" in r.output
