"""The one list of dampers (u_d of section III), by the name experiment files and the CLI use.

Every damper is built the same way, from what the closed loop gives it at design time: the
parameter set, the sample time Ts (s), the sign matrix of eq. 14 (6 x 6, resolved above the loop
by :mod:`repro.identify.signs` and stored in the run's configuration) and the deflection
reference (:class:`repro.control.deflection.DeflectionReference`: what it regulates, in
``damper.delta_units``). It must then provide ``reset()``, ``step(measurement, reference) ->
u_d (6,) N m`` and ``state() -> dict`` (:class:`repro.control.base.Damper`).

A researcher's own damper goes through the same resolution (:func:`damper_kind`): instead of a
registered name, an experiment file names a class, ``"package.module:Class"`` (importable) or
``"file.py:Class"`` (a file, relative to the experiment file; :func:`resolve_damper_name` makes
it absolute for the run's config). The class is called with keyword arguments::

    Class(params=Params, sample_time=Ts_s, sign_matrix=(6, 6) array or None,
          reference=DeflectionReference)

and its instances provide ``reset``, ``step`` and ``state`` as above. A class attribute
``uses_sign_matrix`` (default True) says whether it needs the sign matrix (None is passed
otherwise). Its description is the first line of its docstring; what the console and the
contest's tables call it, a class attribute ``name`` (default: its class name,
:func:`display_name`).

A user's class is foreign code: it is never imported in this process. Checking it
(:func:`damper_kind`) imports it in a process of its own with a time limit, and a run's damper
is a :class:`repro.control.contain.ContainedDamper` (its own process, a time budget, read-only
inputs, checked outputs, captured output streams). The run store keys its runs by the sha256 of
the file that defines the class (:attr:`DamperKind.source_file`) and, for a file, by its path
relative to the experiment file (:func:`relative_damper_name`), so editing that file recomputes
them and moving the project does not; what the file imports is not part of the key.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

# The dampers' classes, numpy and the parameters are imported where a damper is built: the
# names and descriptions here are what `repro simulate --help` lists, without them.
if TYPE_CHECKING:
    import numpy as np

    from repro.control.base import Damper
    from repro.control.deflection import DeflectionReference
    from repro.model.params import Params

#: build(params, sample time s, sign matrix (6, 6), deflection reference) -> damper
DamperFactory = Callable[..., "Damper"]

#: What a damper class must provide (:class:`repro.control.base.Damper`).
DAMPER_METHODS = ("reset", "step", "state")

#: The groups a run's config holds only as far as its damper reads them (of
#: :data:`repro.model.params.PARTIAL_GROUPS`, all but ``trajectories``): the dampers'.
DAMPER_GROUPS = ("damper", "nn", "lqr", "lqg", "bench")


@dataclass(frozen=True)
class Tunable:
    """A parameter a damper declares tunable (issue 22): the parameter key it is set through
    (``damper.kdp``, ``nn.k1`` ...; a vector parameter gets the value in every entry), its
    symbol, the range of the contest's log grid (in the key's unit), whether 0 (the term
    switched off) is on the grid, and why the range is what it is. The contest's rule
    (``experiments/contest.toml``) extends the range upwards until instability bounds it."""

    key: str
    symbol: str
    low: float
    high: float
    unit: str
    zero: bool
    why: str


@dataclass(frozen=True)
class DamperKind:
    """A damper: its name, how to build it (None: no damper, rigid-body control only), whether
    it needs the sign matrix, one line for ``--help``, for a user's class the file that
    defines it and its sha256 (None for the built-ins, whose code the package's code version
    covers), and ``design``: the keys of the run's ``config["design"]`` it takes besides the
    sign matrix (resolved above the loop, e.g. the LQR gain by :mod:`repro.identify.lqr_design`),
    passed to ``build`` by keyword."""

    name: str
    build: DamperFactory | None
    uses_sign_matrix: bool
    description: str
    source_file: Path | None = None
    source_sha256: str | None = None  # hex, of source_file's bytes as loaded
    design: tuple[str, ...] = ()
    tunables: tuple[Tunable, ...] = ()
    seeded: bool = False  # its runs depend on a network seed (nn.seed): tuned over seeds
    #: the groups of :data:`DAMPER_GROUPS` its runs and its design read (a stage that runs it
    #: reads them: :func:`repro.pipeline.reads_of_dampers`; tested against what is recorded)
    groups: tuple[str, ...] = ()
    #: a user's class: the keyword arguments (damper_args) its constructor takes; None: any
    #: (``**kwargs``, or a built-in, which takes none from a run)
    keywords: frozenset[str] | None = None
    #: a user's class: what people call it (its ``name`` attribute, else its class name);
    #: "" for a built-in (its name)
    title: str = ""


def _pd(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference) -> Damper:
    from repro.control.pd_damper import PDDamper

    return PDDamper(params.damper.kdp, params.damper.kdv, signs, ref)


def _nn(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference) -> Damper:
    from repro.control.nn_damper import NNDamper

    return NNDamper(params.nn, signs, ref, ts)


def _lqr(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference, *,
         lqr_gain: Any) -> Damper:
    import numpy as np

    from repro.control.deflection import DeflectionReference
    from repro.control.lqr_damper import LQRDamper

    # the gain is in SI units (m, rad): the deflections reach it unscaled
    si = DeflectionReference(params.lqr.deflection_reference, params.damper.highpass_cutoff, ts,
                             "SI")
    return LQRDamper(np.array(lqr_gain, dtype=float), si)


def _lqg(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference, *,
         lqg_controller: Any) -> Damper:
    from repro.control.deflection import DeflectionReference
    from repro.control.lqg_damper import LQGDamper

    # the same deflection reference as the PD and NN (damper.*), in SI units as the design is
    si = DeflectionReference(params.damper.deflection_reference, params.damper.highpass_cutoff,
                             ts, "SI")
    return LQGDamper.from_design(lqg_controller, si)


def _sof(params: Params, ts: float, signs: np.ndarray, ref: DeflectionReference, *,
         sof_gain: Any) -> Damper:
    from repro.control.deflection import DeflectionReference
    from repro.control.sof_damper import SOFDamper

    # as the LQG: the PD's and NN's deflection reference (damper.*), in SI units as the gain is
    si = DeflectionReference(params.damper.deflection_reference, params.damper.highpass_cutoff,
                             ts, "SI")
    return SOFDamper.from_design(sof_gain, si)


#: What each built-in damper declares tunable, with the range of its grid and why (issue 22:
#: the reasons rest on the sizes of the signals and on earlier, documented studies, never on
#: the contest's results).
PD_TUNABLES = (
    Tunable("damper.kdp", "K_dp", 10.0, 1.0e4, "N m/[delta]", True,
            "low: a 1 mm deflection (the residual vibration's size, lqr.deflection_scale) gives "
            "0.01 N m, a ten-thousandth of joint 2's limit, where a gain can do nothing "
            "measurable; high: the boundary experiments/sweep.toml measured on T1-fast "
            "(unstable at 1e4 with K_dv = 0); 0: eq. 13 without its position term"),
    Tunable("damper.kdv", "K_dv", 1.0, 1.0e3, "N m s/[delta]", True,
            "low: at the vibration's rate (20 mm/s, lqr.deflection_rate_scale) 0.02 N m; high: "
            "experiments/sweep.toml's boundary (unstable from 1e3 with K_dp = 0); 0: the "
            "paper's own K_dv = 0 of Fig. 7 and 8"),
)
NN_TUNABLES = (
    Tunable("nn.k1", "eta K1", 100.0, 1.0e4, "N m/[delta]^2", True,
            "the span of the NN's own calibration grid (repro calibrate-nn: 0 .. 1e4, the "
            "calibrated 300 inside it; nn.eta = 1, so eta K1 is nn.k1); 0: a cost on the "
            "deflection rate alone"),
    Tunable("nn.k2", "eta K2", 1.0, 100.0, "N m s^2/[delta]^2", True,
            "the span of the calibration grid (3 .. 100, the calibrated 10 inside it); 0: a "
            "cost on the deflection alone"),
)
LQR_TUNABLES = (
    Tunable("lqr.rho", "rho", 0.01, 1000.0, "-", False,
            "experiments/frontier.toml's span: at 0.01 the design is a tracking servo and "
            "damps almost nothing, at 1000 u_d on joint 2 reaches its torque limit on T1-fast"),
)

LQG_TUNABLES = LQR_TUNABLES + (
    Tunable("lqg.noise_ratio", "w_ratio", 0.1, 1.0, "-", False,
            "the Kalman filter's joint-torque noise as a multiple of lqg.joint_torque_noise_std "
            "(the joints' Coulomb torque, the largest torque the model leaves out); high: that "
            "full size; low: a tenth (1.1 N m on joint 2), a quarter of the computed torque's "
            "5 % mass and inertia mismatch at T1-fast's peak (about 4 N m on joint 2): a decade "
            "below the prior, of the order of the smallest torque the model surely leaves out"),
)

#: The dampers, by name.
DAMPERS: dict[str, DamperKind] = {k.name: k for k in (
    DamperKind("none", None, False, "no damper: rigid-body (computed-torque) control only"),
    DamperKind("pd", _pd, True, "PD damper of eq. 13 with damper.kdp, damper.kdv",
               tunables=PD_TUNABLES, groups=("damper",)),
    DamperKind("nn", _nn, True, "online neural damper of section III.A (params [nn])",
               tunables=NN_TUNABLES, seeded=True, groups=("damper", "nn")),
    DamperKind("lqr", _lqr, False, "optimal linear damper: discrete LQR about the rest pose "
               "(params [lqr])", design=("lqr_gain",), tunables=LQR_TUNABLES,
               groups=("damper", "lqr")),
    DamperKind("lqg", _lqg, False, "same-information bound: discrete LQG on the deflection "
               "estimate alone, joints 2 and 3, the LQR's cost (params [lqg], [lqr])",
               design=("lqg_controller",), tunables=LQG_TUNABLES,
               groups=("damper", "lqr", "lqg")),
    DamperKind("sof", _sof, False, "same-information bound, static: the optimal output "
               "feedback u_d = -F y on the deflection estimate, joints 2 and 3, the LQG's model "
               "and cost (params [lqg], [lqr])", design=("sof_gain",), tunables=LQR_TUNABLES,
               groups=("damper", "lqr", "lqg")),
)}


def damper_names() -> tuple[str, ...]:
    """The registered dampers' names, in order."""
    return tuple(DAMPERS)


def is_class_path(name: str) -> bool:
    """Whether ``name`` names a user's class (``module:Class`` or ``file.py:Class``) rather
    than a registered damper."""
    return name not in DAMPERS and ":" in name


def _split(name: str) -> tuple[str, str, bool]:
    """(module or file, class name, is a file) of ``module:Class`` / ``file.py:Class``."""
    where, _, cls = name.rpartition(":")  # rpartition: a Windows drive's colon stays in where
    is_file = where.endswith(".py") or "/" in where or "\\" in where
    return where, cls, is_file


def resolve_damper_name(name: str, base_dir: str | Path | None = None) -> str:
    """``name`` as a run's config stores it: a registered name or ``module:Class`` unchanged,
    ``file.py:Class`` with the file made absolute (relative to ``base_dir``, the experiment
    file's folder), so a worker process in any directory can load it."""
    if not is_class_path(name):
        return name
    where, cls, is_file = _split(name)
    if not is_file:
        return name
    path = Path(where).expanduser()
    if not path.is_absolute():
        path = Path(base_dir if base_dir is not None else ".") / path
    return f"{path.resolve()}:{cls}"


def relative_damper_name(name: str, base_dir: str | Path) -> str:
    """``name`` as a run's key sees it: a ``/abs/file.py:Class`` with its file relative to
    ``base_dir`` (the experiment file's folder, POSIX separators), so the same damper beside
    its experiment gives the same key in any folder and a moved project keeps its runs;
    anything else unchanged."""
    if not is_class_path(name):
        return name
    where, cls, is_file = _split(name)
    if not is_file or not Path(where).is_absolute():
        return name
    rel = os.path.relpath(where, Path(base_dir).resolve())
    return f"{Path(rel).as_posix()}:{cls}"


#: Checked user classes: by (name, sha256 of its file) for a file, by name for a module.
_CHECKED: dict[tuple[str, str | None], DamperKind] = {}


def _contained_build(name: str) -> DamperFactory:
    def build(params: Params, ts: float, signs: np.ndarray | None,
              ref: DeflectionReference) -> Damper:
        from repro.control.contain import ContainedDamper, damper_budget

        return ContainedDamper(name, params, ts, signs, damper_budget(DEFAULT_RUN_SECONDS))
    return build


#: The prefix of a user damper's tunable keys (``damper_args.<keyword>``): the contest passes
#: them to its class as keyword arguments (an experiment file's ``[[runs]]`` ``damper_args``).
DAMPER_ARGS = "damper_args"
#: s of simulated time a contained damper's budget assumes when its caller gives no duration.
DEFAULT_RUN_SECONDS = 60.0


def _custom_kind(name: str) -> DamperKind:
    """A user's class, checked in a process of its own (:func:`repro.control.contain.
    probe_damper`: its import cannot hang, print into or end this process)."""
    from repro.control.contain import DamperError, probe_damper

    where, cls_name, is_file = _split(name)
    if not where or not cls_name.isidentifier():
        raise ValueError(f"damper {name!r}: expected 'package.module:Class' or 'file.py:Class'")
    key: tuple[str, str | None] = (name, None)
    if is_file:
        path = Path(where)
        if not path.is_absolute():
            raise ValueError(f"damper {name!r}: a file path must be absolute here "
                             f"(resolve_damper_name makes it so)")
        if not path.is_file():
            raise ValueError(f"damper {name!r}: no such file {path}")
        try:
            key = (name, hashlib.sha256(path.read_bytes()).hexdigest())
        except OSError as e:
            raise ValueError(f"{path}: cannot read the damper's file ({e.strerror or e})"
                             ) from None
    if key in _CHECKED:
        return _CHECKED[key]
    try:
        info = probe_damper(name)
    except DamperError as e:
        raise ValueError(str(e)) from None
    source = info.get("source_file")
    tunables = tuple(Tunable(f"{DAMPER_ARGS}.{k}", k, v["range"][0], v["range"][1], v["unit"],
                             v["zero"], v["why"] or f"declared by {cls_name}.tunables")
                     for k, v in (info.get("tunables") or {}).items())
    kind = DamperKind(name, _contained_build(name), bool(info.get("uses_sign_matrix")),
                      str(info.get("description") or f"user damper {cls_name}"),
                      Path(source) if source else None, info.get("sha256"),
                      tunables=tunables, keywords=None if info.get("keywords") is None
                      else frozenset(info["keywords"]),
                      title=str(info.get("title") or cls_name))
    _CHECKED[key] = kind
    return kind


def damper_kind(name: str) -> DamperKind:
    """The damper ``name``: a registered one, or a user's class ``package.module:Class`` or
    ``/abs/file.py:Class`` (loaded and checked for ``reset``, ``step``, ``state``); ValueError
    in one line, naming the known ones, otherwise."""
    if name in DAMPERS:
        return DAMPERS[name]
    if ":" in name:
        return _custom_kind(name)
    raise ValueError(f"unknown damper {name!r} (known: {', '.join(DAMPERS)}, or "
                     f"'package.module:Class' / 'file.py:Class')")


def display_name(name: str, cwd: str | Path | None = None) -> str:
    """A damper's name for people (the console, the tables' ``damper`` column): a built-in's
    own name; a user's class by its ``name`` attribute or class name (:attr:`DamperKind.title`)
    with where it lives, its file relative to the working folder ``cwd`` (default: this
    process's) or its module: ``MyDamper (examples/my_damper.py)``, ``MyDamper (pkg.mod)``.
    Never the run's key or label, which keep the class path."""
    if not is_class_path(name):
        return name
    where, cls, is_file = _split(name)
    try:
        title = damper_kind(name).title or cls
    except ValueError:  # the file is gone or broken: its class name still says which
        title = cls
    if is_file:
        try:
            where = Path(os.path.relpath(where, Path(cwd) if cwd is not None else Path.cwd())
                         ).as_posix()
        except ValueError:  # another drive (Windows): the absolute path it is
            pass
    return f"{title} ({where})"


def damper_source_sha256(name: str) -> str | None:
    """sha256 (hex) of the file defining a user's damper class, as loaded (None for a
    built-in): what the run store keys its runs by besides the config, so an edited damper is
    recomputed."""
    return damper_kind(name).source_sha256


_READS: dict[tuple, dict[str, dict[str, Any]]] = {}  # damper_reads' records by their inputs


def damper_reads(params: Params, kind: str, sign_matrix: np.ndarray | None = None,
                 design: Mapping[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """The entries of :data:`DAMPER_GROUPS` a built-in damper ``kind`` reads, by group (what
    a run's config holds of them, :func:`repro.runs.experiment.run_config`): recorded while
    it is built and reset (:func:`repro.model.reads.recorded_reads`; "none" reads nothing). A
    user's class may read anything: every entry. Memoised on the kind and the groups' values."""
    from repro.model.memo import params_key
    from repro.model.reads import recorded_reads

    if is_class_path(kind):
        full = params.to_dict()
        return {g: full[g] for g in DAMPER_GROUPS}
    memo = (kind, tuple(sorted(design or ())), params_key(params, *DAMPER_GROUPS))
    if memo not in _READS:
        if len(_READS) >= 256:
            _READS.pop(next(iter(_READS)))

        def build(view: Params) -> None:
            damper = make_damper(view, kind, sign_matrix, design)
            if damper is not None:
                damper.reset()

        _READS[memo] = recorded_reads(params, DAMPER_GROUPS, build,
                                      "a damper must read its parameters while it is built "
                                      "or reset")[1]
    return _READS[memo]


def make_damper(params: Params, kind: str, sign_matrix: np.ndarray | None = None,
                design: Mapping[str, Any] | None = None, *, duration: float | None = None,
                budget: float | None = None,
                damper_args: Mapping[str, Any] | None = None) -> Damper | None:
    """The damper ``kind`` for a parameter set, or None for "none". ``sign_matrix`` (6, 6) is
    required by the dampers that use it (see :mod:`repro.identify.signs`), ``design`` (the
    run's ``config["design"]``) by those with design numbers (``DamperKind.design``).

    A user's class (``module:Class``, ``/abs/file.py:Class``) is a
    :class:`repro.control.contain.ContainedDamper`: it runs in a process of its own with the
    time budget :func:`repro.control.contain.damper_budget` gives a run of ``duration`` s (or
    ``budget`` s); its caller ends it with ``close()``. If ``design`` has its
    ``damper_source_sha256``, a file with other bytes is refused."""
    import numpy as np

    from repro.control.deflection import DeflectionReference

    if is_class_path(kind):
        from repro.control.contain import ContainedDamper, damper_budget

        ts = 1.0 / params.simulation.sample_rate
        expected = (design or {}).get("damper_source_sha256")
        return ContainedDamper(kind, params, ts, sign_matrix,
                               damper_budget(duration if duration is not None
                                             else DEFAULT_RUN_SECONDS, budget), expected,
                               kwargs=damper_args)
    entry = damper_kind(kind)
    if entry.build is None:
        return None
    if entry.uses_sign_matrix:
        if sign_matrix is None:
            raise ValueError(f"damper {kind!r} needs the sign matrix of eq. 14 "
                             f"(repro.identify.signs.SignMatrices resolves it)")
        sign_matrix = np.array(sign_matrix, dtype=float)
        if sign_matrix.shape != (6, 6):
            raise ValueError(f"sign matrix must be 6x6, got {sign_matrix.shape}")
    missing = [k for k in entry.design if k not in (design or {})]
    if missing:
        raise ValueError(f"damper {kind!r} needs {', '.join(missing)} in the run's design "
                         f"(repro.runs.experiment.run_config resolves it)")
    numbers = {k: design[k] for k in entry.design} if design else {}
    ts = 1.0 / params.simulation.sample_rate
    reference = DeflectionReference.from_params(params.damper, ts)
    return entry.build(params, ts, sign_matrix, reference, **numbers)
