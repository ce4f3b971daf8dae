"""The contest (issues 22 and 32): every damper tuned by the same search, read on held-out
realisations paired with every other's, at the same tracking-error budgets, in several
operating conditions.

The rule and its reasons are stated once, in ``experiments/contest.toml``; the tunable
parameters and their ranges are each damper's own declaration
(:attr:`repro.control.registry.DamperKind.tunables`). One module per concept:

- :mod:`.spec`: the study file (conditions, motion variants, dampers, the rule's numbers);
- :mod:`.search`: the log grid, its extension while stable and the refinement rounds (a
  compass search in log space, each reading's step halved when a round does not improve it
  beyond its interval) until no reading moves beyond its interval;
- :mod:`.configs`: a point's run config on realisation i (sensor-noise seed i, network seed i);
- :mod:`.points`: a point paired with rigid-body control realisation by realisation, its front
  and its reading at a budget;
- :mod:`.runner`: configs built once, run through the one runner, gathered into points;
- :mod:`.run`: running it all: search, held-out readings (realisations the search never saw),
  transfer between conditions, the convergence check; :mod:`.result`: what it measured;
- :mod:`.verdicts`: the claims judged on paired held-out realisations: holds, fails or tie;
- :mod:`.motions`: the motion variants (issue 26) and the perturbed plants;
- :mod:`.tables`, :mod:`.words`: the CSV tables and the printed lines.

Every point is a run through the one runner (:func:`repro.runs.executors.run_points`), so a
contest that is interrupted resumes, and one already run is re-read. The PD's points on
realisation 0 in the first condition share their runs with the PD sweep
(``experiments/sweep.toml``): same configs.
"""

from repro.model.params import EXPERIMENTS_DIR
from repro.studies.contest.configs import CALIBRATED, OWN_REFERENCE, point_config
from repro.studies.contest.motions import (
    motion_condition,
    motion_lines,
    robustness_lines,
)
from repro.studies.contest.points import (
    ERROR_METRIC,
    VIBRATION_METRIC,
    Measure,
    Point,
    aggregate,
    measure,
    pareto,
    reading,
)
from repro.studies.contest.result import CARRY_OVER, ContestResult
from repro.studies.contest.run import first_round_configs, run_contest
from repro.studies.contest.runner import run_key
from repro.studies.contest.search import (
    Axis,
    axis_values,
    extend,
    grid_points,
    moved,
    neighbours,
    next_step,
    point_label,
    realisation_label,
    settled,
    step_decades,
)
from repro.studies.contest.spec import (
    CONTEST_FILE,
    Condition,
    ContestSpec,
    Motion,
    load_contest_spec,
)
from repro.studies.contest.tables import (
    ADDED_TABLE,
    CLAIMS_TABLE,
    CONVERGENCE_TABLE,
    GRIDS_TABLE,
    MOTIONS_TABLE,
    POINTS_TABLE,
    READINGS_TABLE,
    ROBUSTNESS_TABLE,
    TABLES,
    TRANSFER_TABLE,
    grids_table,
    points_table,
    read_contest_tables,
    readings_table,
    write_contest_tables,
)
from repro.studies.contest.verdicts import (
    VERDICTS,
    VISIBLE_REDUCTION,
    claim_counts,
    judge_claims,
    judge_pair,
)
from repro.studies.contest.words import (
    carry_over_lines,
    convergence_lines,
    place_runs,
    placed_lines,
    resolve_added,
    summary_lines,
)

__all__ = [
    "ADDED_TABLE", "CALIBRATED", "CARRY_OVER", "CLAIMS_TABLE", "CONTEST_FILE",
    "CONVERGENCE_TABLE", "ERROR_METRIC", "EXPERIMENTS_DIR", "GRIDS_TABLE", "MOTIONS_TABLE",
    "OWN_REFERENCE", "POINTS_TABLE", "READINGS_TABLE", "ROBUSTNESS_TABLE", "TABLES",
    "TRANSFER_TABLE", "VERDICTS", "VIBRATION_METRIC", "VISIBLE_REDUCTION", "Axis", "Condition",
    "ContestResult", "ContestSpec", "Measure", "Motion", "Point", "aggregate", "axis_values",
    "carry_over_lines", "claim_counts", "convergence_lines", "extend", "first_round_configs",
    "grid_points", "grids_table", "judge_claims", "judge_pair", "load_contest_spec", "measure",
    "motion_condition", "motion_lines", "moved", "neighbours", "next_step", "pareto",
    "place_runs",
    "placed_lines", "point_config", "point_label", "points_table", "read_contest_tables",
    "reading", "readings_table", "realisation_label", "resolve_added", "robustness_lines",
    "run_contest",
    "run_key", "settled", "step_decades", "summary_lines", "write_contest_tables",
]
