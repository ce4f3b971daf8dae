"""Editing one number recomputes exactly the runs and stages that read it (issue 24): runs are
keyed by the trajectories entries their motion reads, and the pipeline's stages
(:data:`repro.pipeline.STAGES`, here a small table of the same kind) by the parameters they
read. On a small experiment: a T1-fast run and a T2 run, and a stage reading each."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from repro.model.params import BASE_FILE, load_params
from repro.pipeline import STAGES, Stage, reads_of_motions, reproduce
from repro.runs.experiment import load_experiment, run_experiments
from repro.runs.store import RunStore

RADIUS = "t2_radius = { value = 0.1,"


def _setup(tmp_path: Path) -> Path:
    """A folder with base.toml and two one-run experiments (T1-fast and T2, 0.5 s each)."""
    exp = tmp_path / "experiments"
    exp.mkdir()
    shutil.copy(BASE_FILE, exp / "base.toml")
    assert RADIUS in (exp / "base.toml").read_text()
    for name, traj in (("t1", "T1-fast"), ("t2", "T2")):
        (exp / f"{name}.toml").write_text(
            'inherits = "base.toml"\n[experiment]\n'
            f'title = "{name}"\ntrajectory = "{traj}"\n'
            'duration = { value = 0.5, unit = "s", source = "test: short" }\n'
            '[[runs]]\nlabel = "kd0"\ndamper = "none"\n')
    return exp


def _edit(exp: Path, old: str, new: str) -> None:
    base = exp / "base.toml"
    text = base.read_text()
    assert old in text
    base.write_text(text.replace(old, new))


def _stage(name: str, experiment: str, trajectory: str) -> Stage:
    """A study stage that reads one experiment's runs and one motion, and writes one file."""
    def run(ctx, say):
        path = ctx.data_dir / f"{name}.txt"
        path.write_text(" ".join(ctx.stored[experiment]) + "\n")
        return [path]

    return Stage(name, name, run, reads=lambda ctx: reads_of_motions(
                     ctx.params, [(ctx.params, trajectory)]),
                 runs=(experiment,), needs=("experiments",))


def _experiments_stage() -> Stage:
    return next(st for st in STAGES if st.kind == "runs")


def test_a_t2_edit_recomputes_only_the_t2_run(tmp_path):
    """The store's part: after trajectories.t2_radius changes, the T1 run keeps its key (it
    is reused) and only the T2 run is computed; reverting computes nothing."""
    exp = _setup(tmp_path)
    store = RunStore(tmp_path / "data")

    def computed() -> list[str]:
        experiments = [load_experiment(exp / f"{n}.toml") for n in ("t1", "t2")]
        return sorted(run_experiments(experiments, store).computed)

    assert computed() == ["t1/kd0", "t2/kd0"]
    _edit(exp, RADIUS, "t2_radius = { value = 0.09,")
    assert computed() == ["t2/kd0"]
    _edit(exp, "t2_radius = { value = 0.09,", RADIUS)
    assert computed() == []


def test_a_t2_edit_reruns_only_the_stages_that_read_t2(tmp_path):
    """The pipeline's part, through reproduce() on a small table: the edit reruns the T2
    stage (its run recomputed) and leaves the T1 stage up to date; repro status says so
    first; reverting reruns nothing and computes nothing; the design rule T2's duration no
    longer meets is a warning line naming it."""
    exp = _setup(tmp_path)
    table = [_experiments_stage(), _stage("t1_study", "t1", "T1-fast"),
             _stage("t2_study", "t2", "T2")]
    where = dict(data_dir=tmp_path / "data", fig_dir=tmp_path / "figs",
                 report=tmp_path / "R.md", stages=table,
                 experiments=[exp / "t1.toml", exp / "t2.toml"],
                 params_file=exp / "base.toml")
    lines: list[str] = []
    first = reproduce(**where, echo=lines.append)
    assert first.runs_computed == 2 and first.rerun == ["t1_study", "t2_study"]
    assert first.warnings == []
    again = reproduce(**where, echo=lines.append)
    assert again.runs_computed == 0 and again.rerun == [] and len(again.reused) == 2

    _edit(exp, RADIUS, "t2_radius = { value = 0.09,")
    lines.clear()
    status = reproduce(**where, echo=lines.append, dry_run=True)
    assert list(status.stale) == ["t2_study"]
    assert "trajectories" in status.stale["t2_study"]
    assert any("experiments: 1 of 2 runs stored" in x for x in lines)
    edited = reproduce(**where, echo=lines.append)
    assert edited.runs_computed == 1 and edited.rerun == ["t2_study"]
    assert edited.reused == ["t1_study"]
    # a smaller circle: T2's designed duration is no longer the shortest within 90 %
    assert len(edited.warnings) == 1
    assert edited.warnings[0].startswith("warning: T2: trajectories.t2_duration")
    assert "design rule" in edited.warnings[0]

    _edit(exp, "t2_radius = { value = 0.09,", RADIUS)
    back = reproduce(**where, echo=lines.append)
    assert back.runs_computed == 0 and back.rerun == [] and back.warnings == []


def test_a_plant_edit_reruns_every_stage(tmp_path):
    """The other direction: a parameter every run reads (the platform's mass) changes every
    run's key and reruns both stages."""
    exp = _setup(tmp_path)
    table = [_experiments_stage(), _stage("t1_study", "t1", "T1-fast"),
             _stage("t2_study", "t2", "T2")]
    where = dict(data_dir=tmp_path / "data", fig_dir=tmp_path / "figs",
                 report=tmp_path / "R.md", stages=table,
                 experiments=[exp / "t1.toml", exp / "t2.toml"],
                 params_file=exp / "base.toml")
    reproduce(**where, echo=lambda line: None)
    mass = f"mass = {{ value = {load_params().platform.mass!r},"
    _edit(exp, mass, "mass = { value = 30.5,")
    done = reproduce(**where, echo=lambda line: None)
    assert done.runs_computed == 2 and done.rerun == ["t1_study", "t2_study"]


@pytest.mark.parametrize("name", ["excitation", "sweep_pd", "montecarlo", "contest", "units",
                                  "sensitivity", "figures"])
def test_the_pipeline_stages_that_run_t1_only_ignore_t2_entries(name):
    """The declared stages' parameter inputs: T2's radius enters those whose motions include
    T2 (the contest's T2 conditions, the units study's T2 grid, Fig. 6), and no other."""
    from repro.pipeline import Context

    st = next(s for s in STAGES if s.name == name)
    ctx = Context(data_dir=Path("unused"), fig_dir=Path("unused"), report=Path("unused"),
                  executor=None, store=None, params=load_params(), force=False,  # type: ignore
                  retry_failed=False, progress=lambda label: None, dry_run=True,
                  sensitivity=True, experiments=[])
    before = st.reads(ctx)
    ctx.params = ctx.params.replace(**{"trajectories.t2_radius": 0.09})
    reads_t2 = name in ("contest", "units", "figures")
    assert (st.reads(ctx) != before) == reads_t2


def test_the_side_stages_jobs_can_go_to_a_pool_worker(tmp_path):
    """A side stage's job (a function and its arguments) pickles, so that a process pool's
    worker can run it (a lambda or the context would not)."""
    import pickle

    from repro.pipeline import Context

    ctx = Context(data_dir=tmp_path, fig_dir=tmp_path, report=tmp_path / "R.md",
                  executor=None, store=RunStore(tmp_path), params=load_params(),  # type: ignore
                  force=False, retry_failed=False, progress=lambda label: None,
                  dry_run=False, sensitivity=False, experiments=[])
    side = [st for st in STAGES if st.side]
    assert {st.name for st in side} == {"placement", "figures", "animation"}
    for st in side:
        assert st.job is not None, st.name
        fn, args = pickle.loads(pickle.dumps(st.job(ctx)))
        assert callable(fn) and len(args) >= 2


def test_an_archived_version_is_restored_only_for_a_reverted_edit(tmp_path):
    """The stages' archive gives back the outputs of inputs that the stamp no longer holds
    (an edit reverted), never the outputs of the stamp's own inputs that went missing (those
    are recomputed, as before)."""
    from repro.studies.cache import archive_outputs, mark_current, restore_outputs

    out, stamp = tmp_path / "table.csv", tmp_path / "s.key"
    out.write_text("a\n")
    mark_current(stamp, {"params": {"x": 1}}, [out])
    archive_outputs(stamp)
    out.unlink()
    assert restore_outputs(stamp, {"params": {"x": 1}}) is None and not out.exists()
    out.write_text("b\n")
    mark_current(stamp, {"params": {"x": 2}}, [out])
    archive_outputs(stamp)
    record = restore_outputs(stamp, {"params": {"x": 1}})
    assert record is not None and out.read_text() == "a\n"
    assert restore_outputs(stamp, {"params": {"x": 3}}) is None


class _StandInSigns:
    """A sign matrix for building configs without identifying one (not what is tested)."""

    def resolve(self, params):
        return {"sign_matrix": [[0.0] * 6] * 6, "sign_source": "test stand-in"}


@pytest.mark.parametrize("name", ["excitation", "sweep_pd", "units"])
def test_a_stages_declared_motions_cover_the_configs_it_runs(name):
    """Each trajectories record in the configs a stage computes up front (its prefetched
    points) is one of the records its parameter inputs hold: a stage cannot stay up to date
    while a motion it runs changed."""
    import json

    from repro.pipeline import Context

    st = next(s for s in STAGES if s.name == name)
    ctx = Context(data_dir=Path("unused"), fig_dir=Path("unused"), report=Path("unused"),
                  executor=None, store=None, params=load_params(), force=False,  # type: ignore
                  retry_failed=False, progress=lambda label: None, dry_run=True,
                  sensitivity=False, experiments=[])
    ctx.signs = lambda: _StandInSigns()  # type: ignore[method-assign]
    declared = {json.dumps(r, sort_keys=True) for r in st.reads(ctx)["trajectories"]}
    configs = st.prefetch[0].configs(ctx)
    assert configs
    for label, c in configs.items():
        record = {"trajectory": c["run"]["trajectory"], "reads": c["params"]["trajectories"]}
        assert json.dumps(record, sort_keys=True) in declared, label


def _decision_context(sensitivity: bool = True):
    from repro.pipeline import Context

    return Context(data_dir=Path("unused"), fig_dir=Path("unused"), report=Path("unused"),
                   executor=None, store=None, params=load_params(), force=False,  # type: ignore
                   retry_failed=False, progress=lambda label: None, dry_run=True,
                   sensitivity=sensitivity, experiments=[])


#: The stages whose own runs include the NN damper (the sweep's and the Monte Carlo's NN
#: reference, the contest's NN, the units study's Fig. 9 NN run, the sensitivity map's NN);
#: the others read the NN only through the experiments' stored runs, whose keys they hold.
RUN_THE_NN = {"sweep_pd", "montecarlo", "contest", "units", "sensitivity"}


@pytest.mark.parametrize("name", ["placement", "resonance", "excitation", "claims", "sweep_pd",
                                  "montecarlo", "contest", "units", "sensitivity", "figures"])
def test_an_nn_edit_reaches_only_the_stages_that_run_the_nn(name):
    """nn.k2's parameter input (issue 34): in the stages that run the NN, and no other; the
    PD's base gains (set by every run from its own fields) in none."""
    st = next(s for s in STAGES if s.name == name)
    ctx = _decision_context()
    before = st.reads(ctx)
    ctx.params = ctx.params.replace(**{"nn.k2": [12.0] * 3})
    assert (st.reads(ctx) != before) == (name in RUN_THE_NN)
    ctx.params = load_params().replace(**{"damper.kdp": 5.0})
    assert st.reads(ctx) == before


@pytest.mark.parametrize("name", ["excitation", "sweep_pd", "units"])
def test_a_stages_declared_dampers_cover_the_configs_it_runs(name):
    """Each entry of the dampers' groups that a stage's prefetched configs hold is among the
    entries its parameter inputs hold (or one every run sets itself): a stage cannot stay up
    to date while an entry its runs read changed."""
    from repro.control.registry import DAMPER_GROUPS
    from repro.runs.experiment import RUN_SET_ENTRIES

    st = next(s for s in STAGES if s.name == name)
    ctx = _decision_context(sensitivity=False)
    ctx.signs = lambda: _StandInSigns()  # type: ignore[method-assign]
    declared = st.reads(ctx).get("dampers", {})
    held = {f"{g}.{k}" for c in st.prefetch[0].configs(ctx).values()
            for g in DAMPER_GROUPS for k in c["params"].get(g, {})}
    if name == "excitation":
        assert held == set()  # rigid-body control only
    missing = {e for e in held - set(RUN_SET_ENTRIES)
               if e.partition(".")[2] not in declared.get(e.partition(".")[0], {})}
    assert not missing, missing


def test_a_store_read_from_another_working_folder_keeps_its_stages(tmp_path, monkeypatch):
    """Stamps hold their outputs' paths relative to their own folder (issue 34): the same
    store, named by relative paths from its parent and then by absolute ones from elsewhere,
    reruns nothing; a moved store (with its figures beside it) neither."""
    exp = _setup(tmp_path)
    table = [_experiments_stage(), _stage("t1_study", "t1", "T1-fast")]

    def where(root: Path) -> dict:
        return dict(data_dir=root / "data", fig_dir=root / "figs", report=root / "R.md",
                    stages=table, experiments=[exp / "t1.toml"],
                    params_file=exp / "base.toml")

    monkeypatch.chdir(tmp_path)
    first = reproduce(**where(Path(".")), echo=lambda line: None)
    assert first.rerun == ["t1_study"]
    stamp = (tmp_path / "data" / "t1_study.key").read_text()
    assert '"t1_study.txt"' in stamp and str(tmp_path) not in stamp
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    again = reproduce(**where(tmp_path), echo=lambda line: None)
    assert again.rerun == [] and again.reused == ["t1_study"]
    moved = tmp_path / "moved"
    moved.mkdir()
    for name in ("data", "figs"):
        if (tmp_path / name).exists():
            (tmp_path / name).rename(moved / name)
    after_move = reproduce(**where(moved), echo=lambda line: None)
    assert after_move.rerun == [] and after_move.runs_computed == 0


def test_a_report_goes_beside_its_data_directory():
    """The default store's report is the project's REPORT.md; any other store's goes beside
    that store, named after it (never over the project's report), as its figures do."""
    from repro.places import figures_dir_for, report_for

    assert report_for(Path("data")) == Path("REPORT.md")
    assert report_for(Path("/tmp/store")) == Path("/tmp/store-REPORT.md")
    assert report_for(Path("runs/new")) == Path("runs/new-REPORT.md")
    assert figures_dir_for(Path("runs/new")) == Path("runs/new-figures")


def test_status_after_a_revert_names_what_reproduce_puts_back(tmp_path):
    """`repro status` is exact after a revert (issue 34 item 2): the stage whose kept outputs
    reproduce will restore is named with the file that differs, not called up to date; after
    the reproduce that restores it, nothing is left to name."""
    exp = _setup(tmp_path)
    table = [_experiments_stage(), _stage("t2_study", "t2", "T2")]
    where = dict(data_dir=tmp_path / "data", fig_dir=tmp_path / "figs",
                 report=tmp_path / "R.md", stages=table, experiments=[exp / "t2.toml"],
                 params_file=exp / "base.toml")
    quiet = lambda line: None  # noqa: E731
    reproduce(**where, echo=quiet)
    output = tmp_path / "data" / "t2_study.txt"
    original = output.read_text()
    _edit(exp, RADIUS, "t2_radius = { value = 0.09,")
    reproduce(**where, echo=quiet)
    assert output.read_text() != original
    _edit(exp, "t2_radius = { value = 0.09,", RADIUS)
    lines: list[str] = []
    status = reproduce(**where, echo=lines.append, dry_run=True)
    assert status.stale == {} and status.restored == ["t2_study"]
    assert any(x.startswith("restore     t2_study") and str(output) in x for x in lines), lines
    lines.clear()
    back = reproduce(**where, echo=lines.append)
    assert back.restored == ["t2_study"] and back.runs_computed == 0
    assert output.read_text() == original
    assert any(x.startswith("restored, nothing computed") for x in lines), lines
    after = reproduce(**where, echo=quiet, dry_run=True)
    assert after.stale == {} and after.restored == []


def _contest_stage() -> Stage:
    return next(s for s in STAGES if s.name == "contest")


def test_the_contest_stamp_holds_each_declared_motion_variant():
    """Each motion variant the contest runs (rigid-body control on every variant of every
    condition of ``motions_in``: the configs of repro.studies.contest.motions) is one of the
    trajectories records of the contest stage's parameter inputs: a shaper's entry changed
    cannot leave the contest up to date."""
    import json

    from repro.studies.contest import load_contest_spec, point_config
    from repro.studies.contest.motions import motion_condition

    declared = {json.dumps(r, sort_keys=True)
                for r in _contest_stage().reads(_decision_context())["trajectories"]}
    spec = load_contest_spec()
    assert spec.motions and spec.motions_in
    for name in spec.motions_in:
        base = spec.condition(name)
        for motion in spec.motions:
            c = point_config(spec, motion_condition(base, motion), "none", {}, 0,
                             _StandInSigns())  # type: ignore[arg-type]
            record = {"trajectory": c["run"]["trajectory"],
                      "reads": c["params"]["trajectories"]}
            assert json.dumps(record, sort_keys=True) in declared, (name, motion.name)


def test_an_entry_only_a_motion_variant_reads_reaches_the_contest_only():
    """trajectories.shaper_tolerance is read by the EI shaper alone (a contest motion variant,
    no condition's own motion): editing it changes the contest's parameter inputs, and not the
    sweep's (which runs no shaped motion)."""
    ctx = _decision_context()
    contest, sweep = _contest_stage(), next(s for s in STAGES if s.name == "sweep_pd")
    before = contest.reads(ctx), sweep.reads(ctx)
    tolerance = ctx.params.to_dict()["trajectories"]["shaper_tolerance"]
    ctx.params = ctx.params.replace(**{"trajectories.shaper_tolerance": tolerance / 2})
    assert contest.reads(ctx) != before[0]
    assert sweep.reads(ctx) == before[1]


def test_a_stages_stamp_holds_its_study_files_content(tmp_path, monkeypatch):
    """The excitation stage's study file, edited in place (same name, one more line): the
    stage's inputs differ, and the stale stamp names the file as the reason."""
    import repro.pipeline as pipeline
    from repro.pipeline import stage_inputs
    from repro.studies.cache import is_current, mark_current, stale_reason

    shutil.copy(pipeline.EXPERIMENTS_DIR / "excitation.toml", tmp_path / "excitation.toml")
    monkeypatch.setattr(pipeline, "EXPERIMENTS_DIR", tmp_path)
    st = next(s for s in STAGES if s.name == "excitation")
    ctx = _decision_context()
    before = stage_inputs(st, ctx)
    assert list(before["files"]) == ["excitation.toml"]
    stamp = tmp_path / "excitation.key"
    mark_current(stamp, before)
    assert is_current(stamp, stage_inputs(st, ctx))
    with (tmp_path / "excitation.toml").open("a") as f:
        f.write("# an edit of the study file\n")
    after = stage_inputs(st, ctx)
    assert list(after["files"]) == ["excitation.toml"] and after != before
    assert not is_current(stamp, after)
    assert "excitation.toml" in stale_reason(stamp, after, [])


def test_a_stamps_output_hashes_are_the_files_sha256(tmp_path):
    """An independent digest: the stamp records each output's sha256 (hashlib on its bytes)
    and its fingerprint changes with them; an output with one byte changed, the same size, is
    damaged (the stamp no longer current, with a warning), and the stale reason says so."""
    import hashlib

    from repro.studies.cache import current_record, mark_current, read_record, stale_reason

    out = tmp_path / "table.csv"
    out.write_bytes(b"a,b\n1,2\n")
    stamp = tmp_path / "s.key"
    fp = mark_current(stamp, {"params": {"x": 1}}, [out])
    record = read_record(stamp)
    assert list(record.digests.values()) == [hashlib.sha256(out.read_bytes()).hexdigest()]
    out.write_bytes(b"a,b\n1,3\n")
    assert mark_current(tmp_path / "t.key", {"params": {"x": 1}}, [out]) != fp
    mark_current(stamp, {"params": {"x": 1}}, [out])
    out.write_bytes(b"a,b\n1,2\n")                         # same size, one byte back
    with pytest.warns(UserWarning, match="study output changed since its stamp"):
        assert current_record(stamp, {"params": {"x": 1}}, [out]) is None
    assert stale_reason(stamp, {"params": {"x": 1}}, []).startswith("output changed")


def test_a_reused_stage_never_replays_a_line_about_its_own_computing(tmp_path):
    """What a stage says about this invocation (how many runs it computed, through
    pipeline._now) is printed, not recorded: reused, the stage replays its findings only."""
    from repro.pipeline import _now

    def run(ctx, say):
        say("finding: 42")
        _now(say)("7 runs computed, 0 stored before")
        path = ctx.data_dir / "s.txt"
        path.write_text("x\n")
        return [path]

    exp = _setup(tmp_path)
    table = [Stage("s", "s", run, reads=lambda ctx: {})]
    where = dict(data_dir=tmp_path / "data", fig_dir=tmp_path / "figs", report=tmp_path / "R.md",
                 stages=table, experiments=[exp / "t1.toml"], params_file=exp / "base.toml")
    first: list[str] = []
    (tmp_path / "data").mkdir()
    reproduce(**where, echo=first.append)
    assert "finding: 42" in first and "7 runs computed, 0 stored before" in first
    again: list[str] = []
    reproduce(**where, echo=again.append)
    assert "finding: 42" in again and not any("runs computed" in x for x in again)
    assert any(x.startswith("up to date, nothing computed") for x in again)
