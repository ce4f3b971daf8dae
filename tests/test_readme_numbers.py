"""README.md's numbers that the model decides are the ones the code computes now (rounded as
the README prints them): the plant's (`repro plant`), the designed trajectories' (`repro
trajectories --design`), the undamped runs' excitation (`repro excitation`) and the constants the
command table quotes. Numbers that need long runs (claims, studies, the NN's calibration) are
not quoted in the README; timings are measurements of one machine and are not checked."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from repro.analysis.claims import NOISE_MULTIPLE
from repro.analysis.metric_registry import name
from repro.model.params import load_params
from repro.model.plant import describe_plant

README = Path(__file__).resolve().parents[1] / "README.md"
P = load_params()


def _readme() -> str:
    """The README with its line breaks and indents folded to single spaces."""
    return " ".join(README.read_text().split())


def _bullet(command: str) -> str:
    text = README.read_text()
    start = text.index(f"- `{command}`")
    end = text.find("\n- ", start + 1)
    return " ".join(text[start:end].split())


def test_plant_numbers_are_describe_plants():
    s = describe_plant(P)
    text = _bullet("repro plant")
    f = ", ".join(f"{x:.3f}" for x in s.frequencies[:2]) + f" and {s.frequencies[2]:.3f} Hz"
    servo = (", ".join(f"{x:.3f}" for x in s.servo_frequencies[:2])
             + f" and {s.servo_frequencies[2]:.3f} Hz")
    rigid = (", ".join(f"{x:.3f}" for x in s.servo_frequencies_rigid[:2])
             + f" and {s.servo_frequencies_rigid[2]:.3f} Hz")
    for expected in (f"{s.total_mass:.2f} kg on the springs",
                     f"gamma = {s.static_delta[0] * 1e3:.3f} mm",
                     f"at rest {f}", f"{servo} with the armature", f"{rigid} without"):
        assert expected in text, f"README's repro plant line is stale: expected {expected!r}"
    assert f"{s.analytic_sag * 1e3:.3f}" == f"{s.static_delta[0] * 1e3:.3f}"


def test_designed_trajectories_are_the_designs():
    from repro.studies.trajectory_design import design_motions

    text = _bullet("repro trajectories --design")
    fast, slow, t2 = design_motions(P)

    def pct(m):
        return f"{100 * m.peak_fraction[0]:.1f} % / {100 * m.peak_fraction[1]:.1f} %"

    for expected in (
            f"{100 * P.trajectories.design_torque_fraction:g} % of the torque limits",
            f"T1-fast {fast.duration:.3f} s per move (peak {fast.peak_torque[0]:.1f} / "
            f"{fast.peak_torque[1]:.1f} N m = {pct(fast)} of the joint-2/3 limits)",
            f"T1-slow {slow.duration:.3f} s ({pct(slow)})",
            f"T2 {t2.duration:.3f} s ({pct(t2)})"):
        assert expected in text, f"README's trajectories line is stale: expected {expected!r}"
    jerk = design_motions(P.replace(**{"trajectories.profile": "minimum-jerk"}))
    expected = (f"with minimum jerk the same rule gives {jerk[0].duration:.3f} s, "
                f"{jerk[1].duration:.3f} s and {jerk[2].duration:.3f} s")
    assert expected in text, f"README's minimum-jerk durations are stale: {expected!r}"
    # the command table quotes the rule's parameters
    table = _readme()
    assert (f"`trajectories.design_torque_fraction` "
            f"({100 * P.trajectories.design_torque_fraction:g} %)") in table
    assert f"`slow_factor` ({P.trajectories.slow_factor:g})" in table


def test_the_command_table_quotes_the_noise_multiple():
    assert (f"rises above {NOISE_MULTIPLE:g}x the sensors' noise floor in the claim's window"
            in _readme())


@pytest.fixture(scope="module")
def undamped_runs(tmp_path_factory):
    """The undamped runs of Figs. 7-9 (first seeds only: none of them is an NN run), simulated
    now: a few seconds."""
    from repro.figure_gates import regenerate_runs
    from repro.runs.store import RunStore

    runs = regenerate_runs(RunStore(tmp_path_factory.mktemp("readme-runs")), figures=(7, 9))
    return {f"fig{n}": r for n, r in runs.items()}


def test_excitation_numbers_are_the_runs(undamped_runs):
    from repro.studies.excitation import UNDAMPED_RUNS, undamped_excitation

    needed = {exp for exp, _, _ in UNDAMPED_RUNS}
    runs = {exp: undamped_runs.get(exp) or undamped_runs[{"fig8": "fig7", "fig10": "fig9"}[exp]]
            for exp in needed}
    rows = {(r["figure"], r["run"]): r for r in undamped_excitation(runs)}
    by_trajectory = {r["trajectory"]: r for r in rows.values()}
    fast, slow, t2 = by_trajectory["T1-fast"], by_trajectory["T1-slow"], by_trajectory["T2"]
    text = _bullet("repro excitation")
    # the numbers under their registered names (repro.analysis.metric_registry)
    expected = (f"({name('excitation_to_noise')}; peak: {name('peak_to_noise')}): T1-fast's "
                f"undamped run {fast['residual_to_noise']:.1f}x (peak "
                f"{fast['peak_to_noise']:.1f}x), T1-slow's {slow['residual_to_noise']:.1f}x, "
                f"T2's PD baseline {t2['residual_to_noise']:.1f}x (peak "
                f"{t2['peak_to_noise']:.1f}x)")
    assert expected in text, f"README's excitation line is stale: expected {expected!r}"


def test_no_result_of_a_long_run_is_quoted():
    """The claims' verdicts, the studies' shares and the NN's calibration are printed by their
    commands and REPORT.md, not copied into the README."""
    text = _readme()
    assert not re.search(r"\d+ of the paper's \d+ claims pass", text)
    assert "mean residual ratio 0." not in text
    assert not re.search(r"reaches -?\d+ % of the vibration reduction", text)
