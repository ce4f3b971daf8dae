"""The contest's search (issue 32 item 1) on synthetic fronts: the refinement finds an optimum
that lies between the grid's points and closes in on the edge of instability, stops when no
reading moves beyond its interval, and the held-out readings use realisations the search never
saw. The search runs through a stand-in for the runner that evaluates an analytic function,
so each test knows the true optimum."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from repro.control import registry
from repro.control.registry import Tunable
from repro.studies import contest as ct
from repro.studies.contest.run import Search

KDP = Tunable("damper.kdp", "K_dp", 10.0, 1.0e4, "-", False, "test")
KDV = Tunable("damper.kdv", "K_dv", 1.0, 100.0, "-", True, "test")


class _Runner:
    def ensure(self, configs):
        pass


class _Synthetic:
    """Stands in for :class:`repro.studies.contest.run.Points`: a point's per-realisation
    ratios are ``front(values)`` times a small deterministic spread."""

    def __init__(self, kind, front, spread=1e-3):
        self._kind, self.front, self.spread = kind, front, spread
        self.runner = _Runner()
        self.evaluated: list[dict[str, float]] = []

    def kind(self, damper):
        return self._kind

    def configs(self, *args, **kw):
        return {}

    def rigid_configs(self, *args, **kw):
        return {}

    def point(self, cond, damper, values, realisations, label=None):
        vib, err, stable = self.front(values)
        self.evaluated.append(dict(values))
        n = len(realisations)
        wiggle = 1 + self.spread * np.linspace(-1, 1, n)
        statuses = tuple("ok" if stable else "unstable" for _ in range(n))
        v = np.full(n, vib) * wiggle if stable else np.full(n, math.nan)
        e = np.full(n, err) * wiggle if stable else np.full(n, math.nan)
        return ct.Point(cond.name, damper, ct.point_label(damper, self._kind, values), values,
                        tuple(realisations), statuses, v, e, v, e)


def _spec(tmp_path, **changes):
    path = tmp_path / "contest.toml"
    path.write_text(f'params = "{ct.EXPERIMENTS_DIR / "base.toml"}"\n[contest]\n'
                    'dampers = ["pd"]\nbudgets = [1.0]\nrealisations = 5\nholdout = 5\n'
                    '[[conditions]]\nname = "c"\ntrajectory = "T1-fast"\nduration = 3.0\n')
    return dataclasses.replace(ct.load_contest_spec(path), **changes)


def _search(tmp_path, front, tunables=(KDP,), spread=1e-3, **changes):
    kind = dataclasses.replace(registry.DAMPERS["pd"], tunables=tunables)
    spec = _spec(tmp_path, **changes)
    pts = _Synthetic(kind, front, spread)
    search = Search(spec, pts, lambda line: None)
    search.grid()
    search.refine()
    return spec, search, pts


def test_the_search_finds_an_optimum_between_the_grids_points(tmp_path):
    """Vibration least at K_dp = 10^2.4 = 251, between the grid's 100 and 1000; all within the
    budget. The grid alone reads 100 or 1000; the refinement gets within its last step."""
    best = 10 ** 2.4

    def front(v):
        x = math.log10(v["damper.kdp"])
        return 0.2 + (x - 2.4) ** 2, 0.9, True

    spec, search, _ = _search(tmp_path, front, refine_rounds=6)
    cond = spec.conditions[0]
    p = search.readings(cond, "pd")[1.0]
    axis = search.axes[("c", "pd")]
    assert axis.rounds >= 3
    # the grid's best (100: 0.36 above the optimum's 0.2) is improved on to within 1/64 decade
    assert abs(math.log10(p.values["damper.kdp"]) - 2.4) <= 1 / 64 + 1e-9
    assert p.vibration_ratio == pytest.approx(0.2, abs=1e-3)
    assert abs(p.values["damper.kdp"] - best) / best < 0.05


def test_the_search_closes_in_on_the_edge_of_instability(tmp_path):
    """Vibration falls with the gain until the loop goes unstable at 2000: the reading ends
    just below the edge, not at the grid's 1000."""

    def front(v):
        k = v["damper.kdp"]
        return 1.0 / (1.0 + k / 100.0), 0.9, k < 2000.0

    spec, search, _ = _search(tmp_path, front, refine_rounds=6)
    p = search.readings(spec.conditions[0], "pd")[1.0]
    assert 1700.0 <= p.values["damper.kdp"] < 2000.0
    assert search.axes[("c", "pd")].bounded["damper.kdp"]


def test_the_error_budget_bounds_the_search(tmp_path):
    """The error rises with the gain past the 1.0x budget at 500: the reading is the largest
    gain within it, found between the grid's 100 and 1000."""

    def front(v):
        k = v["damper.kdp"]
        return 1.0 / (1.0 + k / 100.0), 0.5 + k / 1000.0, True

    spec, search, _ = _search(tmp_path, front, refine_rounds=6)
    p = search.readings(spec.conditions[0], "pd")[1.0]
    assert 440.0 <= p.values["damper.kdp"] <= 500.0 and p.error_ratio <= 1.0


def test_the_search_stops_when_no_reading_moves_beyond_its_interval(tmp_path):
    """A nearly flat front with a wide spread: the first round keeps the reading where it was
    and its pattern rises by less than the reading's interval, so the search converges after
    one round; a steep front with a narrow spread keeps it moving up to the cap, which the
    axis reports."""

    def flat(v):
        return 0.5 + 1e-3 * (math.log10(v["damper.kdp"]) - 2.2) ** 2, 0.9, True

    spec, search, _ = _search(tmp_path, flat, spread=0.05, refine_rounds=4)
    axis = search.axes[("c", "pd")]
    assert axis.rounds == 1 and axis.converged

    def steep(v):
        x = math.log10(v["damper.kdp"])
        return 0.2 + (x - 2.4) ** 2, 0.9, True

    spec, search, _ = _search(tmp_path, steep, refine_rounds=2)
    axis = search.axes[("c", "pd")]
    # round 2 moves nothing, but its pattern still leaves room below the reading
    assert axis.rounds == 2 and not axis.converged


def test_two_parameters_are_searched_together(tmp_path):
    """The optimum at (K_dp, K_dv) = (300, 3), off the grid on both axes."""

    def front(v):
        x, y = math.log10(v["damper.kdp"]), v["damper.kdv"]
        y = math.log10(y) if y > 0 else -1.0
        return 0.1 + (x - math.log10(300)) ** 2 + (y - math.log10(3)) ** 2, 0.9, True

    spec, search, _ = _search(tmp_path, front, tunables=(KDP, KDV), refine_rounds=6)
    p = search.readings(spec.conditions[0], "pd")[1.0]
    assert p.values["damper.kdp"] == pytest.approx(300, rel=0.06)
    assert p.values["damper.kdv"] == pytest.approx(3, rel=0.06)


def test_neighbours_are_the_pattern_around_a_point():
    kind = dataclasses.replace(registry.DAMPERS["pd"], tunables=(KDP, KDV))
    pts = ct.neighbours(kind, {"damper.kdp": 100.0, "damper.kdv": 0.0}, 0.5)
    # K_dv = 0 stays 0; K_dp one half-decade either way
    assert sorted(p["damper.kdp"] for p in pts) == [31.6, 316.0]
    assert all(p["damper.kdv"] == 0.0 for p in pts)
    pts = ct.neighbours(kind, {"damper.kdp": 100.0, "damper.kdv": 10.0}, 0.25)
    # the compass: one parameter at a time, a quarter decade either way
    assert pts == [{"damper.kdp": 56.2, "damper.kdv": 10.0},
                   {"damper.kdp": 178.0, "damper.kdv": 10.0},
                   {"damper.kdp": 100.0, "damper.kdv": 5.62},
                   {"damper.kdp": 100.0, "damper.kdv": 17.8}]
    wide = ct.neighbours(kind, {"damper.kdp": 100.0, "damper.kdv": 10.0}, 0.25, width=2)
    assert len(wide) == 8 and {"damper.kdp": 31.6, "damper.kdv": 10.0} in wide
    assert ct.step_decades(1, 1) == 0.5 and ct.step_decades(2, 3) == 1 / 16


def test_a_move_counts_only_beyond_the_readings_interval():
    def p(v, spread):
        x = np.array([v - spread, v, v + spread])
        return ct.Point("c", "pd", "p", {}, (0, 1, 2), ("ok",) * 3, x, x, x, x)

    assert ct.moved(p(0.5, 0.05), p(0.52, 0.0)) == (False, pytest.approx(0.02))
    assert ct.moved(p(0.5, 0.01), p(0.45, 0.0))[0]
    assert ct.moved(None, p(0.5, 0.0)) == (True, math.inf)
    assert ct.moved(None, None) == (False, 0.0)


def test_the_held_out_realisations_are_ones_the_search_never_saw(tmp_path):
    from repro.identify.signs import SignMatrices

    spec = _spec(tmp_path, realisations=5, holdout=10)
    assert spec.search_realisations == (0, 1, 2, 3, 4)
    assert spec.holdout_realisations == tuple(range(5, 15))
    cond = spec.conditions[0]
    seeds = {i: ct.point_config(spec, cond, "nn", {}, i, SignMatrices(), label="nn")
             for i in range(15)}
    sensor = {i: c["params"]["sensors"]["seed"] for i, c in seeds.items()}
    network = {i: c["params"]["nn"]["seed"] for i, c in seeds.items()}
    # realisation i: sensor-noise seed i and network seed i, distinct for every i
    assert len(set(sensor.values())) == 15 and len(set(network.values())) == 15
    assert {sensor[i] for i in spec.holdout_realisations}.isdisjoint(
        sensor[i] for i in spec.search_realisations)
    # the PD meets the NN's noise: the same sensor seed on the same realisation
    pd_config = ct.point_config(spec, cond, "pd", {"damper.kdp": 100.0}, 7, SignMatrices())
    assert pd_config["params"]["sensors"]["seed"] == sensor[7]


def test_a_readings_step_is_kept_after_a_real_improvement_and_halved_otherwise():
    """The compass search's step rule with sufficient decrease (search.next_step)."""
    assert ct.next_step(0.5, improved=True) == 0.5
    assert ct.next_step(0.5, improved=False) == 0.25
    assert ct.next_step(1 / 64, improved=False) == 1 / 128


def test_a_poll_of_evaluated_points_only_halves_the_step_at_once():
    """Around K_dp = 100 at half a decade the pattern is 31.6 and 316; both evaluated, the
    poll has failed already, so the step halves to a quarter decade (56.2, 178)."""
    from repro.studies.contest.run import _new_pattern

    kind = dataclasses.replace(registry.DAMPERS["pd"], tunables=(KDP,))
    known = {(("damper.kdp", 31.6),), (("damper.kdp", 316.0),), (("damper.kdp", 100.0),)}
    step, pattern = _new_pattern(kind, {"damper.kdp": 100.0}, 0.5, 1, known)
    assert step == 0.25 and pattern == [{"damper.kdp": 56.2}, {"damper.kdp": 178.0}]
    step, pattern = _new_pattern(kind, {"damper.kdp": 100.0}, 0.25, 1, set())
    assert step == 0.25 and len(pattern) == 2
    # below 3 significant digits every neighbour is the centre itself: nothing left to try
    step, pattern = _new_pattern(kind, {"damper.kdp": 100.0}, 1e-4, 1, set())
    assert pattern == []
    p = ct.Point("c", "pd", "p", {}, (0,), ("ok",), np.ones(1), np.ones(1), np.ones(1),
                 np.ones(1))
    assert ct.settled(p, [], 1.0)


def test_a_noise_sized_slope_does_not_walk_the_reading_away(tmp_path):
    """Vibration falls by 1e-4 a decade as K_dp goes down (the grid's best is its low end,
    10), far inside the 5 % spread of a reading: each round's improvement is noise-sized, so
    the step halves after it and the reading stays within a decade of the grid's best, and
    the search stops. A step kept after every re-centring would stride half a decade down
    each round to the cap and never converge."""

    def flat(v):
        return 0.5 * (1 + 1e-4 * math.log10(v["damper.kdp"])), 0.9, True

    spec, search, _ = _search(tmp_path, flat, spread=0.05, refine_rounds=12)
    p = search.readings(spec.conditions[0], "pd")[1.0]
    axis = search.axes[("c", "pd")]
    assert axis.converged and axis.rounds < 12
    assert 1.0 < p.values["damper.kdp"] <= 10.0


def test_the_clis_cap_on_rounds_is_the_specs():
    from repro.cli_studies import contest_cmd
    from repro.studies.contest.spec import MAX_ROUNDS

    option = next(p for p in contest_cmd.params if p.name == "refine_rounds")
    assert option.type.max == MAX_ROUNDS


def test_a_reading_moved_within_its_interval_settles_only_if_twice_the_move_fits():
    """Centre 0.50 with interval [0.48, 0.52] (room 0.02 below the median); its pattern a
    neighbour at 0.51 (rise 0.01) and the point the reading moved to. Moved by 0.005: the
    bound 0.01 and twice the move 0.01 fit in 0.02, settled. Moved by 0.015: twice the move,
    0.03, does not."""

    def p(median, lo=None, hi=None):
        x = np.array([lo if lo is not None else median, median, hi if hi is not None else median])
        e = np.full(3, 0.9)
        return ct.Point("c", "pd", "p", {}, (0, 1, 2), ("ok",) * 3, x, e, x, e)

    centre = p(0.50, 0.48, 0.52)
    near, far = p(0.495), p(0.485)
    assert ct.settled(centre, [p(0.51), near], 1.0, after=near)
    assert not ct.settled(centre, [p(0.51), far], 1.0, after=far)
    # kept at the centre: the bound alone decides (0.01 fits; 0.03 does not)
    assert ct.settled(centre, [p(0.51), p(0.505)], 1.0)
    assert not ct.settled(centre, [p(0.53), p(0.505)], 1.0)
