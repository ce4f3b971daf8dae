"""The contest of issues 22 and 32: the tuning rule's grid, extension and refinement, fronts
and readings at a budget on paired realisations, the held-out readings, the claims per
condition, and a tiny contest end to end (stored, re-read, drawn, reported)."""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pandas as pd
import pytest

from repro.control import registry
from repro.control.registry import Tunable
from repro.model.params import ParamsError
from repro.studies import contest as ct
from repro.studies.contest import Axis, Point, axis_values, extend, pareto, reading


def _tunable(low: float, high: float, zero: bool = True, key: str = "damper.kdp") -> Tunable:
    return Tunable(key, "K", low, high, "-", zero, "test")


def test_axis_values_are_anchored_at_powers_of_ten_with_zero_and_extensions():
    assert axis_values(_tunable(10.0, 1e4), 1) == (0.0, 10.0, 100.0, 1000.0, 10000.0)
    # a range between powers of ten takes the grid's points inside it, never its own ends
    assert axis_values(_tunable(3.0, 300.0, zero=False), 1) == (10.0, 100.0)
    assert axis_values(_tunable(1.0, 10.0, zero=False), 2) == (1.0, 3.16, 10.0)
    assert axis_values(_tunable(0.01, 1000.0, zero=False), 1, extensions=2) == (
        0.01, 0.1, 1.0, 10.0, 100.0, 1000.0, 1e4, 1e5)
    # the same density per decade for every range: two decades give 2 d + 1 points
    for d in (1, 2, 3, 4):
        assert len(axis_values(_tunable(1.0, 100.0, zero=False), d)) == 2 * d + 1


def _point(label: str, vib: float, err: float, stable: bool = True, n: int = 5,
           **values: float) -> Point:
    """A point whose every realisation reads ``vib`` and ``err`` (ratios to rigid-body
    control's); one realisation unstable if not ``stable``."""
    statuses = ("ok",) * (n - 1) + ("ok" if stable else "unstable",)
    v = np.full(n, vib)
    e = np.full(n, err)
    return Point("c", "pd", label, values, tuple(range(n)), statuses, v, e, v, e)


def test_pareto_keeps_the_points_no_other_beats_on_both():
    pts = [_point("a", 1.0, 1.0), _point("b", 0.5, 2.0), _point("c", 0.7, 3.0),
           _point("d", 0.2, 5.0), _point("e", 0.1, 0.5, stable=False)]
    assert [p.label for p in pareto(pts)] == ["a", "b", "d"]
    assert pareto([]) == []


def test_a_reading_is_the_least_vibration_within_the_error_budget():
    pts = [_point("a", 1.0, 1.0), _point("b", 0.5, 2.0), _point("d", 0.2, 5.0),
           _point("x", 0.05, 1.5, stable=False)]
    assert reading(pts, 1.0).label == "a"
    assert reading(pts, 2.0).label == "b"
    assert reading(pts, 4.99).label == "b"
    assert reading(pts, 10.0).label == "d"
    assert reading(pts, 0.9) is None
    # an unstable seed makes a point unstable: it is never read, whatever its numbers
    assert reading([_point("x", 0.05, 1.5, stable=False)], 10.0) is None


def test_the_grid_extends_while_its_largest_value_is_stable_and_stops_at_the_cap():
    kdp, kdv = _tunable(10.0, 100.0), _tunable(1.0, 10.0, key="damper.kdv")
    kind = dataclasses.replace(registry.DAMPERS["pd"], tunables=(kdp, kdv))
    axis = Axis({kdp.key: axis_values(kdp, 1), kdv.key: axis_values(kdv, 1)},
                {kdp.key: 0, kdv.key: 0}, {kdp.key: False, kdv.key: False})
    # stable at K_dp = 100 (some K_dv), unstable everywhere at K_dv = 10
    pts = [_point("p", 0.5, 1.0, **{kdp.key: 100.0, kdv.key: 0.0}),
           _point("q", 0.5, 1.0, stable=False, **{kdp.key: 10.0, kdv.key: 10.0}),
           _point("r", 0.5, 1.0, stable=False, **{kdp.key: 100.0, kdv.key: 10.0})]
    assert extend(axis, kind, pts, 1, max_extensions=1)
    assert axis.values[kdp.key][-1] == 1000.0 and axis.extensions[kdp.key] == 1
    assert axis.values[kdv.key][-1] == 10.0 and axis.bounded[kdv.key]
    # still stable at the new top, but the cap is reached: no more growth, not "bounded"
    pts.append(_point("s", 0.4, 1.0, **{kdp.key: 1000.0, kdv.key: 0.0}))
    assert not extend(axis, kind, pts, 1, max_extensions=1)
    assert axis.values[kdp.key][-1] == 1000.0 and not axis.bounded[kdp.key]
    # unstable at the top: bounded by instability
    pts[-1] = _point("s", 0.4, 1.0, stable=False, **{kdp.key: 1000.0, kdv.key: 0.0})
    assert not extend(axis, kind, pts, 1, max_extensions=5)
    assert axis.bounded[kdp.key]


def test_every_builtin_damper_declares_its_tunables_with_reasons():
    for name in ("pd", "nn", "lqr", "lqg"):
        kind = registry.DAMPERS[name]
        assert kind.tunables, name
        for t in kind.tunables:
            assert 0 < t.low < t.high and t.why and t.unit
    assert registry.DAMPERS["nn"].seeded and not registry.DAMPERS["pd"].seeded


def test_the_shipped_study_file_names_its_conditions_with_reasons():
    spec = ct.load_contest_spec()
    assert len(spec.conditions) >= 4
    trajectories = {c.trajectory for c in spec.conditions}
    assert {"T1-fast", "T2"} <= trajectories
    gains = {tuple(c.params.controller.kp) for c in spec.conditions}
    assert len(gains) >= 2
    assert all(c.why for c in spec.conditions)
    # issue 32: R >= 5 paired realisations at every point, fresh ones for the readings
    assert spec.realisations >= 5 and spec.holdout >= spec.realisations
    assert spec.refine_rounds >= 1 and spec.check
    assert spec.members("sof") == ("pd",)
    assert set(spec.claims) >= {"fig8-damped-rms", "fig9-reduced-after", "fig9-reduced-during",
                                "fig10-endpoint", "nn-beats-best-pd", "nn-damps-vs-rigid"}


def _study_file(tmp_path, body: str):
    path = tmp_path / "contest.toml"
    path.write_text(f'params = "{ct.EXPERIMENTS_DIR / "base.toml"}"\n' + body)
    return path


@pytest.mark.parametrize("body, message", [
    ("[contest]\nper_decade = 1\n", "conditions"),
    ("[contest]\nper_decade = 1\n[[conditions]]\nname = 'a'\ntrajectory = 'T9'\n"
     "duration = 3.0\n", "trajectory"),
    ("[contest]\nper_decade = 1\n[[conditions]]\nname = 'a'\ntrajectory = 'T2'\n"
     "duration = 3.0\noverrides = { 'platform.nope' = 1.0 }\n", "overrides"),
    ("[contest]\nper_decade = 1\ndampers = ['nope']\n[[conditions]]\nname = 'a'\n"
     "trajectory = 'T2'\nduration = 3.0\n", "dampers"),
    ("[contest]\nper_decade = 1\n[[conditions]]\nname = 'a'\ntrajectory = 'T2'\n"
     "duration = 0.0\n", "duration"),
])
def test_a_bad_study_file_is_one_line_naming_the_key(tmp_path, body, message):
    with pytest.raises(ParamsError, match=message):
        ct.load_contest_spec(_study_file(tmp_path, body))


TINY = """
[contest]
dampers = ["pd", "nn", "sof"]
per_decade = 1
max_extensions = 1
realisations = 2
holdout = 3
refine_rounds = 1
check = true
contains = { sof = ["pd"] }
budgets = [1.0, 1.5]
deflection_reference = "high-pass"
motions_in = ["short T1"]
[contest.claims]
nn-damps-vs-rigid = "rigid"
nn-beats-best-pd = "pd"
fig8-damped-rms = "rigid"
fig10-endpoint = "pd"

[[conditions]]
name = "short T1"
trajectory = "T1-fast"
duration = 3.0
why = "test"

[[conditions]]
name = "short T1, stiff"
trajectory = "T1-fast"
duration = 3.0
why = "test"
overrides = { "controller.kp" = [400.0, 400.0, 400.0, 400.0, 400.0, 400.0], \
"controller.kv" = [40.0, 40.0, 40.0, 40.0, 40.0, 40.0] }

[[motions]]
name = "ZV"
overrides = { "trajectories.shaper" = "zv" }
"""


@pytest.fixture
def tiny_registry(monkeypatch):
    """The PD and NN with one narrow tunable each, so a contest is a handful of runs."""
    pd_kind = dataclasses.replace(registry.DAMPERS["pd"], tunables=(
        Tunable("damper.kdp", "K_dp", 1000.0, 1000.0, "N m/m", False, "test"),))
    nn_kind = dataclasses.replace(registry.DAMPERS["nn"], tunables=(
        Tunable("nn.k1", "eta K1", 1000.0, 1000.0, "-", False, "test"),))
    sof_kind = dataclasses.replace(registry.DAMPERS["sof"], tunables=(
        Tunable("lqr.rho", "rho", 10.0, 10.0, "-", False, "test"),))
    monkeypatch.setitem(registry.DAMPERS, "pd", pd_kind)
    monkeypatch.setitem(registry.DAMPERS, "nn", nn_kind)
    monkeypatch.setitem(registry.DAMPERS, "sof", sof_kind)


def test_a_tiny_contest_end_to_end(tmp_path, tiny_registry, monkeypatch):
    from repro.figures.contest import draw_contest
    from repro.report import contest_section, contest_verdict
    from repro.runs.store import RunStore

    spec = ct.load_contest_spec(_study_file(tmp_path, TINY))
    store = RunStore(tmp_path / "data")
    result = ct.run_contest(spec, store)
    assert result.computed > 0
    search, held = spec.search_realisations, spec.holdout_realisations
    assert not set(search) & set(held)
    for cond in spec.conditions:
        rigid = result.rigid[cond.name]
        assert rigid.stable and rigid.vibration > 0 and rigid.error > 0
        assert rigid.realisations == search
        assert result.rigid_holdout[cond.name].realisations == held
        for d in spec.dampers:
            pts = result.points[(cond.name, d)]
            # every searched point on the search's realisations, paired with rigid's
            assert all(p.realisations == search for p in pts)
            for p in pts:
                if p.stable:
                    np.testing.assert_array_equal(p.vibration_ratios,
                                                  p.vibrations / rigid.vibrations)
            for b in spec.budgets:
                chosen = result.chosen.get((cond.name, d, b))
                if chosen is None:
                    continue
                # the search's reading is the least median vibration ratio within the budget
                within = [q for q in pts
                          if q.stable and max(q.error_ratios) <= b]  # min-max at R = 2
                assert chosen.vibration_ratio == min(q.vibration_ratio for q in within)
                # the reading is that point on the held-out realisations
                p = result.read(cond.name, d, b)
                assert p.values == chosen.values and p.realisations == held
        assert result.calibrated[cond.name].realisations == held
        # the sof's family holds the PD's points: its search reads no worse by construction,
        # and where it reads a PD point its held-out reading is the PD's own runs
        assert any(p.damper == "pd" for p in result.points[(cond.name, "sof")])
        for b in spec.budgets:
            s, p = result.chosen.get((cond.name, "sof", b)), result.chosen.get((cond.name, "pd",
                                                                                b))
            if p is not None:
                assert s is not None and s.vibration_ratio <= p.vibration_ratio
                if s.damper == "pd":
                    np.testing.assert_array_equal(result.read(cond.name, "sof", b).vibrations,
                                                  result.read(cond.name, "pd", b).vibrations)
    # the convergence check: one row per reading and per claim, each saying whether it moved
    conv = result.convergence
    assert set(conv.kind) == {"reading", "verdict"}
    assert len(conv[conv.kind == "reading"]) == len(result.held)
    assert conv.moved.dtype == bool and ct.convergence_lines(conv)[0].startswith(
        "convergence check")
    # the check ran for every search, and its points stay out of the search's own
    for (c, d), axis in result.axes.items():
        assert not math.isnan(axis.check_change)
        searched = {p.label for p in result.points[(c, d)]}
        for b in spec.budgets:
            q = result.check_chosen.get((c, d, b))
            p = result.chosen.get((c, d, b))
            if q is not None and q.label not in searched and p is not None:
                assert p.label in searched
    # readings: every damper and the calibrated NN at every budget in every condition
    r = result.readings
    assert len(r) == len(spec.conditions) * len(spec.budgets) * (len(spec.dampers) + 1)
    ok = r.dropna(subset=["vibration_ratio"])
    assert (ok.vibration_ratio > 0).all()
    assert (ok.vibration_ratio_lo <= ok.vibration_ratio).all()
    assert (ok.vibration_ratio <= ok.vibration_ratio_hi).all()
    assert {"at_edge", "converged", "evaluations", "search_vibration_ratio"} <= set(r.columns)
    # transfer: each read point run in every condition, its own row included
    t = result.transfer
    assert len(t) and set(t.run_in) == {c.name for c in spec.conditions}
    same = t[t.tuned_in == t.run_in]
    assert (same.vibration_ratio.round(12) == same.own_vibration_ratio.round(12)).all()
    # a point carries over to its own condition; elsewhere only within the budget there
    assert same[same.within_budget].carries_over.all()
    assert not (t.carries_over & ~t.within_budget).any()
    # claims: each judged in each condition at each budget for both NN points
    c = result.claims
    assert len(c) == len(spec.conditions) * len(spec.budgets) * 2 * len(spec.claims)
    assert set(c.verdict) <= set(ct.VERDICTS)
    judged = c[c.verdict != "n/a"]
    assert len(judged) and (judged.realisations == spec.holdout).all()
    counts = ct.claim_counts(c)
    assert (counts.holds + counts.fails + counts.ties + counts.undecided
            == counts.conditions).all()
    # the motion variants: rigid and every damper's tuned point on the designed and the
    # shaped motion; the shaper's added time is in the move time
    m = result.motions
    assert set(m.motion) == {"as designed", "ZV"} and set(m.condition) == {"short T1"}
    read = {d for d in spec.dampers if result.read("short T1", d, spec.budgets[0])}
    assert read and set(m.damper) == {"none", *read}
    designed = m[(m.motion == "as designed") & (m.damper == "none")].iloc[0]
    zv = m[(m.motion == "ZV") & (m.damper == "none")].iloc[0]
    assert zv.move_time_s > designed.move_time_s
    assert designed.vibration_ratio == pytest.approx(1.0)
    assert ct.motion_lines(m)
    # written, re-read, drawn and reported
    paths = ct.write_contest_tables(result, tmp_path / "data")
    assert all(p.exists() for p in paths)
    tables = ct.read_contest_tables(tmp_path / "data")
    assert len(tables["readings"]) == len(r)
    assert set(tables["grids"].damper) == {"pd", "nn", "sof"}
    assert {"motion_vibration_ratio", "post_motion_error_ratio", "endpoint_error_ratio",
            "residual_window_s"} <= set(tables["readings"].columns)
    figs = draw_contest(ct.points_table(result), spec.budgets, tmp_path / "figures")
    assert figs[0].stat().st_size > 0
    from repro.figures.contest import draw_motions

    assert draw_motions(result.motions, tmp_path / "figures")[0].stat().st_size > 0
    text = contest_section(tmp_path / "data", tmp_path / "figures", tmp_path)
    assert "Readings" in text and "short T1, stiff" in text and "holds in" in text
    assert "### Shaping the motion" in text and "| short T1 | ZV |" in text
    verdict = contest_verdict(tmp_path / "data")
    assert verdict.startswith("**In plain words.**")
    # a second contest reads the stored runs: nothing computed; all the while it says where
    # it is (issue 34 item 7; a fake clock 1 s on at each reading: every tick is due)
    from repro.runs import executors

    clock = iter(range(10**9))
    monkeypatch.setattr(executors, "_clock", lambda: float(next(clock)))
    states = []
    again = ct.run_contest(spec, store, progress=states.append)
    assert again.computed == 0
    phases = {s.phase for s in states}
    # the runs' measures recalled by key: no run file looked up or reread to measure it
    assert {"building run configs", "recalling the runs' measures",
            "reading the held-out runs' windows"} <= phases
    assert not {"looking up stored runs", "reading the runs' numbers"} & phases
    assert all(s.done < s.total or not s.total for s in states if s.phase)
    pd.testing.assert_frame_equal(again.readings, result.readings)
    lines = ct.summary_lines(again.readings, again.transfer, again.claims)
    assert any("holds in" in x for x in lines)
    assert ct.VIBRATION_METRIC in lines[0]


def test_the_first_round_is_what_the_contest_asks_for_first(tmp_path, tiny_registry,
                                                            monkeypatch):
    from repro.runs import executors
    from repro.runs.experiment import stored_signs
    from repro.runs.store import RunStore

    spec = ct.load_contest_spec(_study_file(tmp_path, TINY))
    store = RunStore(tmp_path / "data")
    clock = iter(range(10**9))  # 1 s on at each reading: every tick is due
    monkeypatch.setattr(executors, "_clock", lambda: float(next(clock)))
    states = []
    configs = ct.first_round_configs(spec, stored_signs(store), progress=states.append)
    # built for seconds in repro reproduce ahead of the contest's turn: said as it goes
    # (issue 34 item 7), each count the configs built before, none the study's end
    assert {s.phase for s in states} == {"building run configs"}
    assert [s.done for s in states] == list(range(len(configs)))
    # per condition: rigid on the search's and the held-out realisations, the calibrated NN
    # held out, the PD's, the NN's and the sof's point on the search's
    per = spec.realisations + spec.holdout + spec.holdout + 3 * spec.realisations
    assert len(configs) == per * len(spec.conditions)
    keys = {store.key_for(c) for c in configs.values()}
    assert len(keys) == len(configs)
    # one deflection signal for every damper: the NN and PD get the contest's
    for c in configs.values():
        if c["run"]["damper"] != "none":
            assert c["params"]["damper"]["deflection_reference"] == spec.deflection_reference


def test_the_pd_grid_of_the_first_condition_is_the_sweeps_own_runs():
    """The contest's PD points on T1-fast with base.toml's gains are configs of the PD sweep
    (experiments/sweep.toml): one run serves both."""
    from repro.analysis.grid import gain_label
    from repro.identify.signs import SignMatrices
    from repro.studies.sweep import grid_configs, load_sweep_spec

    spec = ct.load_contest_spec()
    cond = spec.conditions[0]
    sweep = load_sweep_spec()
    signs = SignMatrices()
    sweep_configs = grid_configs(sweep.params, "T1-fast", sweep.duration("T1-fast"),
                                 [1000.0], [0.0], signs=signs)
    mine = ct.point_config(spec, cond, "pd", {"damper.kdp": 1000.0, "damper.kdv": 0.0}, 0,
                           signs)
    assert mine == sweep_configs[f"T1-fast/{gain_label(1000.0, 0.0)}"]
    rigid = ct.point_config(spec, cond, "none", {}, 0, signs)
    assert rigid == sweep_configs["T1-fast/none"]


def _synthetic_point(damper: str, amps: list[float]) -> Point:
    from tests.synthetic_runs import run

    runs = [run(ct.realisation_label(damper, i), damper=damper, amp=a)
            for i, a in enumerate(amps)]
    return ct.aggregate("c", damper, damper, {}, range(len(amps)), runs,
                        [ct.measure(r) for r in runs])


def test_nn_against_the_pd_is_judged_paired_holds_fails_or_tie():
    """nn-beats-best-pd on paired realisations: the interval of the median of NN_i / PD_i
    decides: below 1 throughout holds, above throughout fails, across 1 is a tie."""
    from repro.analysis.claims import load_claims

    claim = next(c for c in load_claims() if c.id == "nn-beats-best-pd")
    ref = _synthetic_point("pd", [3e-4] * 5)
    verdict, iv, op, _, thr = ct.judge_pair(claim, _synthetic_point("nn", [1e-4] * 5), ref,
                                            "pd")
    assert (verdict, op, thr) == ("holds", "<", 1.0) and iv.hi < 1
    assert ct.judge_pair(claim, _synthetic_point("nn", [6e-4] * 5), ref, "pd")[0] == "fails"
    # 3 of 5 below the PD, 2 above: the median is below, its interval is not
    mixed = _synthetic_point("nn", [1e-4, 1.2e-4, 1.5e-4, 6e-4, 8e-4])
    verdict, iv, *_ = ct.judge_pair(claim, mixed, ref, "pd")
    assert verdict == "tie" and iv.median < 1 < iv.hi


def test_a_contest_on_a_dask_cluster_reads_the_same(tmp_path, tiny_registry):
    """The contest runs on any executor of the one runner: on a Dask LocalCluster it stores
    the same runs and reads the same numbers as in this process."""
    distributed = pytest.importorskip(
        "distributed", reason="dask[distributed] is not installed (pip install -e '.[dask]')")
    from repro.runs.executors import DaskExecutor
    from repro.runs.store import RunStore

    one = TINY.split("[[conditions]]")
    spec = ct.load_contest_spec(_study_file(tmp_path, "[[conditions]]".join(one[:2])))
    assert len(spec.conditions) == 1
    environ = dict(os.environ)  # distributed's nanny sets OMP_NUM_THREADS & co. here
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None)
    try:
        with DaskExecutor(cluster.scheduler_address) as dask:
            on_dask = ct.run_contest(spec, RunStore(tmp_path / "dask"), dask)
    finally:
        cluster.close()
        os.environ.clear()
        os.environ.update(environ)
    here = ct.run_contest(spec, RunStore(tmp_path / "serial"))
    assert on_dask.computed == here.computed > 0
    pd.testing.assert_frame_equal(on_dask.readings, here.readings)
    pd.testing.assert_frame_equal(on_dask.claims, here.claims)


def test_a_users_damper_runs_in_the_contest_at_its_one_point(tmp_path, tiny_registry):
    """A class named by its file joins the contest beside the built-ins: one point per
    condition (it declares no tunables), read at the same budgets."""
    from repro.runs.store import RunStore

    damper = ct.EXPERIMENTS_DIR.parent / "examples" / "custom_damper" / "modal_damper.py"
    one = "[[conditions]]".join(TINY.split("[[conditions]]")[:2])
    spec = ct.load_contest_spec(_study_file(tmp_path, one),
                                dampers=["pd", f"{damper}:ModalDamper"])
    assert spec.dampers[1] == f"{damper.resolve()}:ModalDamper"
    result = ct.run_contest(spec, RunStore(tmp_path / "data"))
    (pts,) = [v for (c, d), v in result.points.items() if d == spec.dampers[1]]
    assert len(pts) == 1 and pts[0].label == "ModalDamper"
    assert pts[0].seeds == spec.realisations
    # shown by its class and its path from the working folder (issue 34 item 7), in the
    # console's lines and the tables, never by the absolute path its runs are keyed by
    shown = registry.display_name(spec.dampers[1])
    assert shown == f"ModalDamper ({os.path.relpath(damper.resolve())})"
    r = result.readings
    assert set(r.damper) >= {"pd", shown}
    points = ct.points_table(result)
    assert shown in set(points.damper) and str(damper.resolve()) not in points.to_csv()
    lines = ct.summary_lines(result.readings, result.transfer, result.claims)
    assert any(x.startswith(f"  {shown}") for x in lines)
    assert not any(str(damper.resolve()) in x for x in lines)


def test_robustness_runs_the_motions_on_perturbed_plants(tmp_path, tiny_registry):
    """Issue 26 item 5: the motion variants with the tuned PD and NN on Monte Carlo plants
    (sample i drawn as the Monte Carlo draws it); the bounds, designed on a plant model, are
    left out; each plant's ratios are over its own unshaped rigid-body control."""
    from repro.runs.store import RunStore

    one = "[[conditions]]".join(TINY.split("[[conditions]]")[:2]) + TINY.split(
        "[[conditions]]")[-1][TINY.split("[[conditions]]")[-1].index("[[motions]]"):]
    spec = ct.load_contest_spec(_study_file(tmp_path, one), robustness_plants=2)
    assert spec.robustness_plants == 2 and spec.motions
    result = ct.run_contest(spec, RunStore(tmp_path / "data"))
    r = result.robustness
    assert set(r.plant) == {0, 1} and set(r.motion) == {"as designed", "ZV"}
    assert "none" in set(r.damper) and not set(r.damper) & {"lqr", "lqg", "sof"}
    rigid = r[(r.damper == "none") & (r.motion == "as designed")]
    assert (rigid.vibration_ratio == 1.0).all()
    # the plants differ: their rigid-body vibration differs
    assert r[(r.damper == "none")].vibration_m.nunique() > 1
    assert ct.robustness_lines(r)


def test_an_experiments_run_is_placed_on_the_contests_axes(tmp_path, tiny_registry):
    """repro contest --add EXP:LABEL: the run is read in the condition with its trajectory,
    duration and gains, over that condition's rigid-body control; a run that matches no
    condition is one line."""
    from repro.model.params import BASE_FILE
    from repro.runs.store import RunStore

    exp = tmp_path / "mine.toml"
    exp.write_text(f'inherits = "{BASE_FILE}"\n[experiment]\nfigure = 0\ntitle = "t"\n'
                   f'trajectory = "T1-fast"\nduration = {{ value = 3.0, unit = "s", source = '
                   f'"test" }}\n[[runs]]\nlabel = "none"\ndamper = "none"\n[[runs]]\n'
                   f'label = "pd"\ndamper = "pd"\nkdp = 1000.0\n[[runs]]\nlabel = "slow"\n'
                   f'damper = "none"\ntrajectory = "T1-slow"\n')
    one = "[[conditions]]".join(TINY.split("[[conditions]]")[:2]).replace(
        "motions_in = [\"short T1\"]\n", "")
    store = RunStore(tmp_path / "data")
    result = ct.run_contest(ct.load_contest_spec(_study_file(tmp_path, one)), store)
    placed = ct.place_runs(result, [f"{exp}:none", f"{exp}:pd"], store)
    assert list(placed.condition) == ["short T1", "short T1"]
    # the experiment's rigid run is the condition's own reference: ratio 1 to the bit
    assert placed.vibration_ratio.iloc[0] == pytest.approx(1.0, abs=1e-12)
    assert placed["within_1x"].iloc[0]
    assert ct.placed_lines(placed)[1].startswith(f"{exp}:pd in [short T1]")
    with pytest.raises(ParamsError, match="no condition"):
        ct.place_runs(result, [f"{exp}:slow"], store)
    with pytest.raises(ParamsError, match="EXPERIMENT:LABEL"):
        ct.place_runs(result, ["fig8"], store)


def test_the_shipped_study_file_runs_the_robustness_part_with_its_reason():
    """Issue 26 item 5 is part of the contest's stage of make reproduce: the shipped file sets
    how many of the Monte Carlo's perturbed plants the motion variants run on, and why."""
    from repro.model.params import read_toml

    spec = ct.load_contest_spec()
    assert spec.robustness_plants >= 3 and spec.motions and spec.motions_in
    entry = read_toml(ct.CONTEST_FILE)["contest"]["robustness_plants"]
    assert entry["value"] == spec.robustness_plants and "spread" in entry["source"]
