"""The command line says what it does: no issue numbers in help texts, `repro reproduce --help`
names what it writes, gains a damper does not use are refused, figures follow --data-dir,
tables are wrapped rather than cut, and a study's points share one duration."""

from __future__ import annotations

import re
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.cli_common import data_dir_option, executor_options, fig_dir_option, figures_dir_for
from repro.text import format_table


def _commands(cmd: click.Command, path: list[str]):
    yield path, cmd
    if isinstance(cmd, click.Group):
        for name in cmd.list_commands(click.Context(cmd)):
            yield from _commands(cmd.get_command(click.Context(cmd), name), path + [name])


COMMANDS = list(_commands(main, []))


def _help(path: list[str]) -> str:
    r = CliRunner().invoke(main, [*path, "--help"], terminal_width=100)
    assert r.exit_code == 0, r.output
    return r.output


def test_every_command_is_walked():
    names = {" ".join(p) for p, _ in COMMANDS}
    assert {"reproduce", "simulate", "frontier", "units", "sweep pd-gains", "check"} <= names


@pytest.mark.parametrize("path", [p for p, _ in COMMANDS], ids=lambda p: " ".join(p) or "repro")
def test_no_issue_numbers_in_help(path):
    text = _help(path)
    assert not re.search(r"issue\s*#?\d", text, re.I), text


def test_reproduce_help_names_every_output_and_option():
    text = _help(["reproduce"])
    for output in ("sign_matrix.json", "sign_identification.png", "placement.csv",
                   ".parquet", "excitation.csv", "claims.txt", "sweep_pd_", "montecarlo_",
                   "contest_", "units_study.csv", "sensitivity.csv", "fig6.png", "fig10",
                   "animation-fig8.mp4", "REPORT.md"):
        assert output in text, output
    for option in ("--data-dir", "--fig-dir", "--force", "--retry-failed", "--jobs",
                   "--address", "--report", "--sensitivity"):
        assert option in text, option


@pytest.mark.parametrize("argv", [["--kdp", "5"], ["--kdv", "1"], ["--damper", "nn", "--kdp", "5"],
                                  ["--damper", "lqr", "--kdp", "5", "--kdv", "1"]])
def test_simulate_refuses_gains_its_damper_ignores(argv):
    r = CliRunner().invoke(main, ["simulate", *argv, "--duration", "0.1"])
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --kd") and "--damper pd" in lines[0]


def test_figures_follow_the_data_dir():
    seen = {}

    @click.command()
    @executor_options
    def cmd(**kwargs):
        seen.update(kwargs)

    @click.command()
    @fig_dir_option()
    @data_dir_option()
    def other(**kwargs):  # declared in the other order
        seen.update(kwargs)

    runner = CliRunner()
    for c in (cmd, other):
        for argv, data, figs in (([], "data", "figures"),
                                 (["--data-dir", "study/x"], "study/x", "study/x-figures"),
                                 (["--fig-dir", "f", "--data-dir", "d"], "d", "f"),
                                 (["--data-dir", "d", "--fig-dir", "f"], "d", "f"),
                                 (["--data-dir", "data"], "data", "figures")):
            seen.clear()
            r = runner.invoke(c, argv)
            assert r.exit_code == 0, r.output
            assert (seen["data_dir"], seen["fig_dir"]) == (Path(data), Path(figs)), argv
    assert figures_dir_for(Path("/tmp/store")) == Path("/tmp/store-figures")


def test_long_cells_wrap_instead_of_being_cut():
    long = "residual RMS of m2 and m3 after the motion against the undamped run " * 3
    rows = [{"claim": "a", "criterion": long, "verdict": "pass"}]
    cut = format_table(rows, ["claim", "criterion", "verdict"], width=30)
    assert "..." in cut
    wrapped = format_table(rows, ["claim", "criterion", "verdict"], width=30, wrap=True)
    assert "..." not in wrapped
    body = wrapped.splitlines()[2:]
    assert " ".join(" ".join(line.split()[1:-1] if i == 0 else line.split())
                    for i, line in enumerate(body)) == " ".join(long.split())
    assert body[0].rstrip().endswith("pass") and max(map(len, body)) <= 1 + 2 + 30 + 2 + 7


def test_the_frontier_runs_its_pd_points_at_its_own_duration(monkeypatch, tmp_path):
    import repro.studies.frontier as fr
    from repro.model.params import ParamsError
    from repro.runs.store import RunStore
    from repro.studies.sweep import load_sweep_spec

    class Stop(Exception):
        pass

    class Report:
        runs: dict = {}

        def raise_if_lost(self, what):
            return None

    got = {}

    def sweep(spec, *args, **kwargs):
        got["durations"] = spec.durations
        raise Stop

    monkeypatch.setattr(fr, "run_points", lambda *a, **k: Report())
    monkeypatch.setattr(fr, "pd_gain_sweep", sweep)
    spec = fr.load_frontier_spec(duration=5.0)
    with pytest.raises(Stop):
        fr.run_frontier(spec, RunStore(tmp_path / "data"))
    assert got["durations"][spec.trajectory] == 5.0
    with pytest.raises(ParamsError, match="not comparable"):
        fr.run_frontier(spec, RunStore(tmp_path / "data"),
                        sweep_spec=load_sweep_spec(trajectories=[spec.trajectory]))


def test_check_prints_every_cell_whole(tmp_path):
    import synthetic_runs as syn

    from repro.analysis.claims import TABLE_COLUMNS, check_claims, claims_table
    from repro.runs.store import RunStore

    store = RunStore(tmp_path / "data", code="test")
    syn.store_figure_runs(store)
    _, rows = check_claims(store)
    table = claims_table(rows)
    assert "..." not in table
    flat = " ".join(table.split())
    for row in rows:
        for column in TABLE_COLUMNS:
            for word in str(row[column]).split():
                assert word in flat, (row["claim"], column, word)


def _readme_commands() -> set[str]:
    """The commands README.md's command table names in its first column (``repro X ...``,
    and ``repro fig6``, ``repro fig7`` ... ``repro fig10`` in one row)."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    table = text[text.index("| command | what it does |"):]
    table = table[:table.index("\n\n")]
    names = set()
    for row in table.splitlines()[2:]:
        first = row.split(" | ")[0]
        names |= set(re.findall(r"`repro ([a-z0-9-]+)", first))
        if "`repro fig7` ... `repro fig10`" in first:
            names |= {"fig8", "fig9"}
    return names


def test_every_command_of_repro_help_is_in_the_readme_table():
    """Issue 34 item 7: the README's command table lists every command ``repro --help``
    lists (and nothing that is not one)."""
    ctx = click.Context(main)
    commands = set(main.list_commands(ctx))
    listed = _readme_commands()
    assert sorted(commands - listed) == [], "commands missing from README.md's table"
    assert sorted(listed - commands) == [], "README.md's table names no such command"
    assert {"sweep", "montecarlo", "frontier", "units", "sensitivity"} <= listed
