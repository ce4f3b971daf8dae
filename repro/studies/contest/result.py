"""What the contest measured (:class:`ContestResult`), the data its tables, verdicts and
words are made from."""

from __future__ import annotations

from dataclasses import dataclass, field

import pandas as pd

from repro.studies.contest.points import Point, pareto
from repro.studies.contest.search import Axis
from repro.studies.contest.spec import ContestSpec

#: A transferred point "carries over" when it is stable and within the budget in the condition
#: it is run in and leaves at most 1 / CARRY_OVER times the vibration of the damper's own
#: reading there: the claims file's scale, where a change of an RMS amplitude by less than 20 %
#: is hard to see on a plotted time series (experiments/claims.toml's header).
CARRY_OVER = 0.8


@dataclass
class ContestResult:
    """Everything the contest measured. ``points``: each damper's searched points by
    (condition, damper), on the search's realisations (a bound's family members included:
    the sof's list holds the PD's points, with damper "pd"); ``rigid``: rigid-body control
    on the search's realisations, ``rigid_holdout`` on the held-out ones; ``chosen``: the
    point each damper's search reads at each budget, by (condition, damper, budget);
    ``held``: the same points on the held-out realisations (the readings); ``calibrated``:
    the NN's calibrated point, held out; ``computed``/``cached``: runs computed now / stored
    before."""

    spec: ContestSpec
    points: dict[tuple[str, str], list[Point]]
    rigid: dict[str, Point]
    rigid_holdout: dict[str, Point]
    calibrated: dict[str, Point]
    axes: dict[tuple[str, str], Axis]
    chosen: dict[tuple[str, str, float], Point] = field(default_factory=dict)
    held: dict[tuple[str, str, float], Point] = field(default_factory=dict)
    check_chosen: dict[tuple[str, str, float], Point] = field(default_factory=dict)
    check_held: dict[tuple[str, str, float], Point] = field(default_factory=dict)
    readings: pd.DataFrame = field(default_factory=pd.DataFrame)
    transfer: pd.DataFrame = field(default_factory=pd.DataFrame)
    motions: pd.DataFrame = field(default_factory=pd.DataFrame)
    robustness: pd.DataFrame = field(default_factory=pd.DataFrame)
    claims: pd.DataFrame = field(default_factory=pd.DataFrame)
    convergence: pd.DataFrame = field(default_factory=pd.DataFrame)
    computed: int = 0
    cached: int = 0
    failed: int = 0     # runs stored as "failed" (their task raised), of
    total: int = 0      # every run the contest read

    def all_failed(self) -> bool:
        """True if every run failed: the contest has nothing to show."""
        return self.total > 0 and self.failed == self.total

    def front(self, condition: str, damper: str) -> list[Point]:
        return pareto(self.points.get((condition, damper), []))

    def read(self, condition: str, damper: str, budget: float) -> Point | None:
        """The held-out reading of ``damper`` at ``budget`` (its chosen point on the held-out
        realisations); None if its search has no point within the budget."""
        return self.held.get((condition, damper, budget))
