"""The run store's key covers everything a run depends on, and nothing else.

A changed parameter (any leaf of ``Params.to_dict()``, every element of every array), a changed
run field or changed simulation code must give a new key, or a changed set-up would silently
reuse the runs of the old one; formatting, the order of keys, documentation and files that
never feed a run must not, or every edit would recompute everything. The keys are built the
way the experiments build them: parameters -> :func:`repro.runs.experiment.run_config` ->
:meth:`repro.runs.store.RunStore.key_for`. The sign matrix a run's config carries
(``config["design"]``) is resolved by a fixed stand-in here (identifying it would pulse the
plant six times per parameter set); the design's own entry in the key is tested separately.
"""

from __future__ import annotations

import dataclasses
import math
import random
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

# The one place naming the key's implementation (re-point here if the package moves).
from repro.control.registry import damper_names
from repro.loop.trajectories import trajectory_reads
from repro.model.params import BASE_FILE, Params, ParamsError, load_params
from repro.provenance import SIMULATION_PACKAGES, code_version
from repro.runs.experiment import load_experiment, run_config
from repro.runs.store import RunStore, config_hash, run_key

DAMPER_NAMES = damper_names()


class FixedSigns:
    """Stands in for :class:`repro.identify.signs.SignMatrices`: the same matrix for every
    parameter set (the parameters enter the key through ``config["params"]`` anyway)."""

    def __init__(self, matrix: list[list[float]] | None = None) -> None:
        self.matrix = matrix if matrix is not None else np.eye(6).tolist()

    def resolve(self, params: Params) -> dict:
        return {"sign_matrix": self.matrix, "sign_source": "test stand-in"}


SIGNS = FixedSigns()

EXPERIMENT = load_experiment("fig8")
SPEC = EXPERIMENT.run("nn")
STORE = RunStore("unused", code="c0de")
BASE_PARAMS = EXPERIMENT.params
#: Parameters the run overrides with its own fields (run_config: the run's gains and seed win),
#: covered by the run-field tests instead.
OVERRIDDEN = {"damper.kdp", "damper.kdv", "sensors.seed"}
TRAJECTORIES = ("T1-fast", "T1-slow", "T2", "hold")


def key_of(params: Params, spec=SPEC, store: RunStore = STORE) -> str:
    return store.key_for(run_config(dataclasses.replace(EXPERIMENT, params=params), spec,
                                    SIGNS))


BASE_KEY = key_of(BASE_PARAMS)


def _leaves(params: Params) -> list[tuple[str, tuple[int, ...]]]:
    """Every scalar leaf: (dotted name, index into the array; () for a scalar)."""
    out = []
    for group, values in params.to_dict().items():
        for name, value in values.items():
            dotted = f"{group}.{name}"
            if dotted in OVERRIDDEN:
                continue
            if isinstance(value, list):
                for idx in np.ndindex(np.shape(value)):
                    out.append((dotted, idx))
            else:
                out.append((dotted, ()))
    return out


LEAVES = _leaves(BASE_PARAMS)
#: The trajectories entries the run's motion reads: the only ones of the group in its key.
READ = set(trajectory_reads(BASE_PARAMS, SPEC.trajectory)[1])
#: What the NN damper of section III.A reads of the dampers' groups, written out (the worked
#: example the recorded reads must meet): its network's every entry, and of ``damper`` the
#: deflection reference it regulates (eq. 9/12 after the high-pass) in the gains' units; not
#: the PD's gains, the sign identification's pulses, the LQR's or LQG's, the benchmark's.
NN_READS = {"damper": {"deflection_reference", "highpass_cutoff", "delta_units"},
            "nn": set(BASE_PARAMS.to_dict()["nn"])}
DAMPER_GROUPS = ("damper", "nn", "lqr", "lqg", "bench")
#: Entries the run's damper reads through its design's sign matrix (``config["design"]``,
#: fixed by the stand-in here): their part of the key is the sign matrix's, tested below.
THROUGH_DESIGN = {"damper.sign_source", "damper.paper_sign_matrix"}


def _keyed(dotted: str) -> bool:
    group, _, name = dotted.partition(".")
    if group == "trajectories":
        return name in READ
    if group in DAMPER_GROUPS:
        return name in NN_READS.get(group, set())
    return True


#: The leaves the run's key holds: every plant group's, the read trajectories entries and the
#: entries its damper reads.
KEYED = [(d, i) for d, i in LEAVES if _keyed(d)]
#: The entries the run does not read (T1-fast's motion: T2's, T1-slow's, the design rules';
#: the NN: the other dampers' groups): changing one leaves its key (the set read depends only
#: on values read).
UNREAD = [leaf for leaf in LEAVES if leaf not in KEYED and leaf[0] not in THROUGH_DESIGN]
CHOICES = {f"{g.name}.{f.name}": f.metadata["choices"]
           for g in dataclasses.fields(Params) if g.name in BASE_PARAMS.to_dict()
           for f in dataclasses.fields(type(getattr(BASE_PARAMS, g.name)))}


def _get(params: Params, dotted: str):
    group, name = dotted.split(".")
    return params.to_dict()[group][name]


def changed(params: Params, dotted: str, idx: tuple[int, ...], how: str, size: float
            ) -> Params | None:
    """``params`` with one leaf changed (None if the change is not a valid parameter set):
    ``how`` = "ulp" (the next double), "up"/"down" (by a relative ``size``); integers step by
    one, strings take another allowed value."""
    value = _get(params, dotted)
    arr = np.array(value, dtype=object)
    old = arr[idx] if idx else value
    if isinstance(old, str):
        others = [c for c in CHOICES[dotted] if c != old]
        new = others[int(size * 1e6) % len(others)]
    elif isinstance(old, int) and not isinstance(old, bool):
        new = old + (1 if how != "down" else -1)
    else:
        sign = -1.0 if how == "down" else 1.0
        if how == "ulp":
            new = float(np.nextafter(old, sign * math.inf))
        else:
            # relative to the value (small values, e.g. motor inertias of 3.3e-5 kg m^2, would
            # leave the valid set at an absolute step of 1e-3)
            new = old + sign * size * (abs(old) if old != 0 else 1.0)
    if idx:
        arr[idx] = new
        new = arr.tolist()
    try:
        p = params.replace(**{dotted: new})
        run_config(dataclasses.replace(EXPERIMENT, params=p), SPEC, SIGNS)  # a valid motion
    except (ParamsError, ValueError):
        return None
    return p


#: A base set on which the sensors' coordinates can change alone: eq. 12's exact estimator
#: needs the paper's layout form (Sx1 = Sx3 = 0, Sz2 = Sz3 = 0), so a run config refuses a
#: change of those coordinates unless the estimator is one of a general layout.
GENERAL_LAYOUT = BASE_PARAMS.replace(**{"sensors.estimator": "newton"})


@pytest.mark.parametrize("dotted, idx", KEYED, ids=[f"{d}{list(i) if i else ''}"
                                                  for d, i in KEYED])
def test_every_parameter_changes_the_key(dotted, idx):
    """Each leaf in turn, changed a little (the direction that keeps the set valid)."""
    base, base_key = BASE_PARAMS, BASE_KEY
    if dotted in ("sensors.sx", "sensors.sz"):
        base, base_key = GENERAL_LAYOUT, key_of(GENERAL_LAYOUT)
    for how in ("up", "down"):
        p = changed(base, dotted, idx, how, 1e-3)
        if p is not None:
            break
    assert p is not None, f"no valid change of {dotted}{idx}"
    assert key_of(p) != base_key, f"{dotted}{list(idx)} does not change the run key"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(leaf=st.sampled_from(KEYED), how=st.sampled_from(["ulp", "up", "down"]),
       size=st.floats(1e-9, 0.5))
def test_any_single_parameter_change_changes_the_key(leaf, how, size):
    dotted, idx = leaf
    p = changed(BASE_PARAMS, dotted, idx, how, size)
    assume(p is not None and p.to_dict() != BASE_PARAMS.to_dict())
    assert key_of(p) != BASE_KEY, (dotted, idx, how, size)


@pytest.mark.parametrize("dotted, idx", UNREAD, ids=[f"{d}{list(i) if i else ''}"
                                                   for d, i in UNREAD])
def test_an_entry_the_run_does_not_read_leaves_the_key(dotted, idx):
    """A T1-fast NN run is keyed by its resolved motion and its damper, not the whole
    trajectories and dampers' groups: T2's radius, T1-slow's move time, the design rules, the
    LQR's weights, the PD's identification pulses do not recompute it."""
    p = changed(BASE_PARAMS, dotted, idx, "up", 1e-3) or changed(BASE_PARAMS, dotted, idx,
                                                                  "down", 1e-3)
    assert p is not None, f"no valid change of {dotted}{idx}"
    assert key_of(p) == BASE_KEY, f"{dotted}{list(idx)} changes a {SPEC.trajectory} run's key"


def test_t2_radius_keys_the_t2_runs_only():
    assert "trajectories.t2_radius" in {d for d, _ in UNREAD}  # SPEC is a T1 run
    p = BASE_PARAMS.replace(**{"trajectories.t2_radius": 0.09})
    t2 = dataclasses.replace(SPEC, trajectory="T2")
    assert key_of(p, t2) != key_of(BASE_PARAMS, t2)
    assert key_of(p) == BASE_KEY


def test_a_config_refuses_to_read_an_entry_it_does_not_hold():
    """What a run's config leaves out of the trajectories group is an error when read, never
    a default (the run would otherwise depend on a number its key does not hold)."""
    from repro.loop.execute import build_run

    config = run_config(EXPERIMENT, SPEC, SIGNS)
    assert set(config["params"]["trajectories"]) == READ
    assert "t2_radius" not in READ
    parts = build_run(config)
    assert parts.params.trajectories.t1_fast_move_time == BASE_PARAMS.trajectories \
        .t1_fast_move_time
    with pytest.raises(ParamsError, match="trajectories.t2_radius: not stored"):
        _ = parts.params.trajectories.t2_radius
    # the partial group round-trips (a contained damper's worker rebuilds it from to_dict)
    assert parts.params.to_dict()["trajectories"] == config["params"]["trajectories"]
    # and so do the dampers' groups: the NN run holds its own, no other damper's
    assert {g: set(v) for g, v in config["params"].items() if g in DAMPER_GROUPS} == NN_READS
    with pytest.raises(ParamsError, match="lqr.rho: not stored"):
        _ = parts.params.lqr.rho
    with pytest.raises(ParamsError, match="damper.kdp: not stored"):
        _ = parts.params.damper.kdp


def test_each_damper_holds_only_its_own_groups_entries():
    """Rigid-body control holds none of the dampers' groups; the PD its gains and deflection
    reference; the LQR its own reference's choice (lqr.deflection_reference) and the
    high-pass's cut-off, its gain being in the design; every built-in within the groups its
    kind declares (what a stage that runs it reads, repro.pipeline.reads_of_dampers)."""
    from repro.control.registry import DAMPERS

    def held(damper: str) -> dict[str, set[str]]:
        config = run_config(EXPERIMENT, dataclasses.replace(SPEC, damper=damper), SIGNS)
        return {g: set(v) for g, v in config["params"].items() if g in DAMPER_GROUPS}

    assert held("none") == {}
    assert held("pd") == {"damper": {"kdp", "kdv", "deflection_reference", "highpass_cutoff",
                                     "delta_units"}}
    assert held("lqr") == {"damper": {"highpass_cutoff", "delta_units",
                                      "deflection_reference"},
                           "lqr": {"deflection_reference"}}
    for name, kind in DAMPERS.items():
        assert set(held(name)) <= set(kind.groups), name


def test_a_pd_run_is_not_recomputed_by_the_nn_or_the_lqr():
    pd = dataclasses.replace(SPEC, damper="pd")
    base = key_of(BASE_PARAMS, pd)
    for dotted, value in (("nn.k2", [12.0] * 3), ("lqr.rho", 2.0), ("lqg.noise_ratio", 0.5),
                          ("bench.moves", 3), ("damper.identify_pulse_time", 0.1)):
        assert key_of(BASE_PARAMS.replace(**{dotted: value}), pd) == base, dotted
    assert key_of(BASE_PARAMS.replace(**{"damper.highpass_cutoff": 0.9}), pd) != base


def _run_field_change(field: str, draw: float):
    old = getattr(SPEC, field)
    if field == "label":
        return old + "x"
    if field == "damper":
        return [d for d in DAMPER_NAMES if d != old][int(draw * 10) % (len(DAMPER_NAMES) - 1)]
    if field == "trajectory":
        return [t for t in TRAJECTORIES if t != old][int(draw * 10) % (len(TRAJECTORIES) - 1)]
    if field == "seed":
        return old + 1 + int(draw * 100)
    if field == "nn_seed":   # None: the parameter set's nn.seed; another seed is another run
        return BASE_PARAMS.nn.seed + 1 + int(draw * 100)
    if field == "damper_args":  # a user's class's keyword arguments: other values, other run
        return (*old, ("gain", draw))
    return float(old) + draw * max(abs(float(old)), 1.0)


RUN_FIELDS = [f.name for f in dataclasses.fields(SPEC) if f.name != "source"]


@settings(max_examples=40, deadline=None)
@given(field=st.sampled_from(RUN_FIELDS), draw=st.floats(1e-6, 0.9))
def test_any_run_field_changes_the_key(field, draw):
    spec = dataclasses.replace(SPEC, **{field: _run_field_change(field, draw)})
    assert key_of(BASE_PARAMS, spec) != BASE_KEY, field


@pytest.mark.parametrize("field", RUN_FIELDS)
def test_every_run_field_changes_the_key(field):
    spec = dataclasses.replace(SPEC, **{field: _run_field_change(field, 0.5)})
    assert key_of(BASE_PARAMS, spec) != BASE_KEY, field


def test_the_source_of_a_run_is_documentation():
    spec = dataclasses.replace(SPEC, source="another citation")
    assert key_of(BASE_PARAMS, spec) == BASE_KEY


def test_the_code_version_is_part_of_the_key():
    assert key_of(BASE_PARAMS, store=RunStore("unused", code="c0de1")) != BASE_KEY
    config = run_config(EXPERIMENT, SPEC, SIGNS)
    assert STORE.key_for(config) == run_key(config_hash(config), "c0de")


def test_the_design_time_sign_matrix_is_part_of_the_key():
    """The sign matrix enters a run through its config (design-time identification is not
    simulation code): another matrix, even one sign, is another run."""
    flipped = np.eye(6)
    flipped[1, 1] = -1.0
    other = run_config(EXPERIMENT, SPEC, FixedSigns(flipped.tolist()))
    assert STORE.key_for(other) != BASE_KEY


# ---------------------------------------------------------------------------------------------
# What must not change the key
# ---------------------------------------------------------------------------------------------

def _shuffled(value, rng: random.Random):
    if isinstance(value, dict):
        items = list(value.items())
        rng.shuffle(items)
        return {k: _shuffled(v, rng) for k, v in items}
    if isinstance(value, list):
        return [_shuffled(v, rng) for v in value]
    return value


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_the_order_of_keys_does_not_matter(seed):
    config = run_config(EXPERIMENT, SPEC, SIGNS)
    again = _shuffled(config, random.Random(seed))
    assert STORE.key_for(again) == STORE.key_for(config)
    # numpy arrays and tuples are the same numbers as lists
    arrays = dict(again, params={g: {k: np.array(v) if isinstance(v, list) else v
                                     for k, v in vals.items()}
                                 for g, vals in again["params"].items()})
    assert STORE.key_for(arrays) == STORE.key_for(config)


def _reformatted_base(tmp_path: Path, seed: int) -> Path:
    """base.toml with its entries in another order within each table, comments, blank lines,
    other sources, and numbers written differently (30.0 as 3.0e1, 4 as 4, 64.0 as 64)."""
    rng = random.Random(seed)
    out, block = [], []

    def flush():
        rng.shuffle(block)
        out.extend(block)
        block.clear()

    for line in BASE_FILE.read_text().splitlines():
        if line.startswith("[") or not line.strip() or line.startswith("#"):
            flush()
            out.append(line)
            if line.startswith("["):
                out.append("# a comment that changes nothing\n")
        elif line.startswith("description"):
            out.append('description = "reformatted"')
        else:
            line = line.replace('source = "', 'source = "rephrased: ')
            line = line.replace("value = 30.0,", "value = 3.0e1,")
            line = line.replace("value = 64.0,", "value = 64,")
            block.append("   " + line.replace(" = ", "   =   ", 1))
    flush()
    path = tmp_path / "base_reformatted.toml"
    path.write_text("\n".join(out) + "\n")
    return path


@pytest.mark.parametrize("seed", [1, 2])
def test_formatting_order_and_sources_of_the_parameter_file_do_not_matter(tmp_path, seed):
    path = _reformatted_base(tmp_path, seed)
    assert path.read_text() != BASE_FILE.read_text()
    p = load_params(path)
    assert p.sources != load_params().sources            # the sources did change
    assert key_of(p) == key_of(load_params())
    # an override file that restates the base's own values changes nothing either
    same = tmp_path / "same.toml"
    same.write_text(f'inherits = "{BASE_FILE}"\n[platform]\nmass = 30\n'
                    f'stiffness = [5e4, 6e3, 6000]\n[simulation]\n'
                    f'substeps = {load_params().simulation.substeps}\n')
    assert key_of(load_params(same)) == key_of(load_params())


def _package_copy(tmp_path: Path) -> Path:
    import repro

    src = Path(repro.__file__).resolve().parent
    dst = tmp_path / "repro"
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dst


def test_code_changes_change_the_code_version_and_unrelated_files_do_not(tmp_path):
    pkg = _package_copy(tmp_path)
    base = code_version(package_dir=pkg)
    assert base == code_version()                          # the content, not the location
    sim = pkg / "control" / "nn_damper.py"
    text = sim.read_text()
    sim.write_text(text + "\n# a comment is a change of the code\n")
    assert code_version(package_dir=pkg) != base
    sim.write_text(text)
    assert code_version(package_dir=pkg) == base
    # every simulation module counts (model, control, loop), and nothing else does: one byte
    # changed in each file, one at a time
    for path in sorted(pkg.rglob("*.py")):
        rel = path.relative_to(pkg).parts
        original = path.read_bytes()
        path.write_bytes(original + b"\n")
        counts = code_version(package_dir=pkg) != base
        path.write_bytes(original)
        feeds_a_run = len(rel) > 1 and rel[0] in ("model", "control", "loop")
        assert counts == feeds_a_run, path.relative_to(pkg)
    assert set(SIMULATION_PACKAGES) == {"model", "control", "loop"}
    # a new module of a simulation package is simulation code
    (pkg / "control" / "new_damper.py").write_text("X = 1\n")
    assert code_version(package_dir=pkg) != base
    (pkg / "control" / "new_damper.py").unlink()
    # files that are not Python source never feed a run
    (pkg / "notes.txt").write_text("unrelated")
    (pkg / "control" / "data.json").write_text("{}")
    assert code_version(package_dir=pkg) == base


def test_numpy_scalars_are_their_values():
    """A config may carry numpy scalars (e.g. a value read from an array): they hash as the
    same Python numbers, and different values give different keys."""
    config = run_config(EXPERIMENT, SPEC, SIGNS)
    as_numpy = dict(config, run=dict(config["run"], kdp=np.float64(config["run"]["kdp"]),
                                     seed=np.int64(config["run"]["seed"])))
    assert STORE.key_for(as_numpy) == STORE.key_for(config)
    other = dict(config, run=dict(config["run"], kdp=np.float64(config["run"]["kdp"] + 0.5)))
    assert STORE.key_for(other) != STORE.key_for(config)
    seeds = {STORE.key_for(dict(config, run=dict(config["run"], seed=np.int64(s))))
             for s in (1, 2)}
    assert len(seeds) == 2


def test_the_design_group_is_hashed_whole():
    """The config's ``design`` group is in the canonical JSON the key is the hash of, and any
    change of it, a matrix entry by a denormal or its source's words, is another key; the
    design removed, another key too."""
    import copy

    from repro.runs.store import canonical_json

    config = run_config(EXPERIMENT, SPEC, SIGNS)
    assert '"design":{"sign_matrix":' in canonical_json(config)
    base = STORE.key_for(config)
    tiny = copy.deepcopy(config)
    tiny["design"]["sign_matrix"][2][3] = 5e-324
    words = copy.deepcopy(config)
    words["design"]["sign_source"] = "another stand-in"
    bare = {k: v for k, v in config.items() if k != "design"}
    keys = {STORE.key_for(c) for c in (tiny, words, bare)}
    assert len(keys) == 3 and base not in keys
