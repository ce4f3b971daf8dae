"""Typed, validated parameter sets with units and provenance.

Every number the simulation uses is declared here once (name, unit, shape, bounds) and given a
value and a source in ``experiments/base.toml``. An experiment file may ``inherits = "base.toml"``
and override single values with plain numbers; the source of an overridden value becomes that
file. Loading never raises anything but :class:`ParamsError`, whose message is one line naming
the file and the key.

TOML form of one entry in a complete file::

    [platform]
    mass = { value = 30.0, unit = "kg", source = "assumed: ..." }

and in an inheriting file: ``mass = 33.0`` (the unit is the declared one).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import pickle
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from repro.model.limits import (  # noqa: F401 - the bounds, by their names here too
    MAX_DURATION,
    MAX_HIDDEN,
    MAX_INERTIA,
    MAX_MASS,
    MAX_MOVES,
    MAX_PLACEMENT_SAMPLES,
    MAX_SEED,
    MAX_SUBSTEPS,
    SAMPLE_RATE_RANGE,
)
from repro.model.memo import Memo, keep_key

#: Folder of the experiment files shipped with the package's repository.
EXPERIMENTS_DIR = Path(__file__).resolve().parents[2] / "experiments"
#: The complete reference parameter set.
BASE_FILE = EXPERIMENTS_DIR / "base.toml"

#: Top-level keys of a parameter file that are not parameter groups.
RESERVED_KEYS = frozenset({"inherits", "description", "experiment", "runs"})



#: Units of the heave gamma the dampers' gains may act on (damper.delta_units): factor from m.
LENGTH_UNITS = {"m": 1.0, "cm": 100.0, "mm": 1000.0}
#: Units of the tilts alpha, beta the gains may act on: factor from rad (deg: 180/pi).
ANGLE_UNITS = {"rad": 1.0, "mrad": 1000.0, "deg": 180.0 / math.pi}
#: The choices of damper.delta_units: "SI" (= m-rad, the default) and every <length>-<angle>.
DELTA_UNITS = ("SI", *(f"{length}-{angle}" for length in LENGTH_UNITS for angle in ANGLE_UNITS))


def delta_unit_scale(units: str) -> tuple[float, float, float]:
    """Factors from SI (m, rad, rad) to ``units`` (a :data:`DELTA_UNITS` choice) for
    (gamma, alpha, beta); raises ``ValueError`` on an unknown name."""
    if units not in DELTA_UNITS:
        raise ValueError(f"unknown delta units {units!r} (known: {', '.join(DELTA_UNITS)})")
    length, _, angle = ("m-rad" if units == "SI" else units).partition("-")
    return LENGTH_UNITS[length], ANGLE_UNITS[angle], ANGLE_UNITS[angle]


class ParamsError(ValueError):
    """A parameter file is missing, malformed or holds an invalid value (one-line message)."""


class _NotStored:
    """The value of an entry a run's config does not hold (:data:`NOT_STORED`)."""

    def __repr__(self) -> str:
        return "NOT_STORED"


#: The value of an entry left out of a run's config (the config holds only the entries its run
#: reads, :func:`repro.runs.experiment.run_config`): reading it is a :class:`ParamsError`,
#: never a default.
NOT_STORED = _NotStored()
#: The groups a run reads only in part (its trajectory some ``trajectories`` entries, its
#: damper its own group's entries, a rigid run none of the dampers' groups): a config's
#: parameters (:func:`load_params_from_dict`) may hold them in part, and what is missing is
#: :data:`NOT_STORED`.
PARTIAL_GROUPS = frozenset({"trajectories", "damper", "nn", "lqr", "lqg", "bench"})


class _PartialGroup:
    """A group of :data:`PARTIAL_GROUPS`: reading an entry its run's config does not hold is a
    :class:`ParamsError` naming it (``_name``: the group's name in a parameter file)."""

    _name = ""

    def __getattribute__(self, name: str) -> Any:
        value = object.__getattribute__(self, name)
        if value is NOT_STORED:
            group = object.__getattribute__(self, "_name")
            raise ParamsError(f"{group}.{name}: not stored in this run's config (a run holds "
                              f"only the entries it reads: repro.runs.experiment.run_config)")
        return value


def _spec(unit: str, doc: str, shape: tuple[int, ...] = (), kind: str = "float",
          min: float | None = None, max: float | None = None, positive: bool = False,
          choices: tuple[str, ...] = ()) -> Any:
    return field(metadata={"unit": unit, "doc": doc, "shape": shape, "kind": kind, "min": min,
                           "max": max, "positive": positive, "choices": choices})


@dataclass(frozen=True)
class Gravity:
    """Gravity (acts along world -z)."""

    g: float = _spec("m/s^2", "gravitational acceleration", positive=True)


@dataclass(frozen=True)
class Platform:
    """The spring-supported X-shaped platform (section II, eq. 1: K, delta = [gamma alpha beta])."""

    mass: float = _spec("kg", "mass of the platform body", positive=True, max=MAX_MASS)
    inertia: np.ndarray = _spec("kg m^2", "principal inertia about the platform COM, world axes at "
                                "rest (x, y, z)", shape=(3,), min=0.0, max=MAX_INERTIA)
    com_height: float = _spec("m", "height of the platform COM above the rotation centre "
                              "(frame {0})")
    stiffness: np.ndarray = _spec("N/m, N m/rad, N m/rad", "diagonal K of eq. 1 for gamma, alpha, "
                                  "beta", shape=(3,), positive=True)
    damping_ratio: np.ndarray = _spec("-", "modal damping ratio of gamma, alpha, beta at the rest "
                                      "pose", shape=(3,), min=0.0, max=1.0)


@dataclass(frozen=True)
class Arm:
    """PUMA 560 links (standard DH) and the parts of the arm fixed to the platform."""

    dh_a: np.ndarray = _spec("m", "DH link length a_i", shape=(6,))
    dh_d: np.ndarray = _spec("m", "DH link offset d_i", shape=(6,))
    dh_alpha: np.ndarray = _spec("rad", "DH link twist alpha_i", shape=(6,))
    mass: np.ndarray = _spec("kg", "link masses", shape=(6,), min=0.0, max=MAX_MASS)
    com: np.ndarray = _spec("m", "link COM in the DH link frame i", shape=(6, 3))
    inertia: np.ndarray = _spec("kg m^2", "principal link inertia about its COM, DH link frame i "
                                "axes (Ixx, Iyy, Izz)", shape=(6, 3), min=0.0,
                                max=MAX_INERTIA)
    torque_limit: np.ndarray = _spec("N m", "motor torque limit (saturation) per joint", shape=(6,),
                                     positive=True)
    joint_lower: np.ndarray = _spec("rad", "lower joint limit", shape=(6,))
    joint_upper: np.ndarray = _spec("rad", "upper joint limit", shape=(6,))
    mount_offset: np.ndarray = _spec("m", "position of the arm's base (DH frame 0 before d_1) "
                                     "relative to frame {0}, platform at rest", shape=(3,))
    pedestal_mass: float = _spec("kg", "mass of the arm's pedestal and waist, rigid with the "
                                 "platform", min=0.0, max=MAX_MASS)
    pedestal_com_height: float = _spec("m", "height of the pedestal COM above the arm's base")
    pedestal_inertia: np.ndarray = _spec("kg m^2", "principal pedestal inertia about its COM",
                                         shape=(3,), min=0.0, max=MAX_INERTIA)
    rest_pose: np.ndarray = _spec("rad", "joint angles theta at the start of a run (static "
                                  "equilibrium)", shape=(6,))
    # Motors and joint friction, motor side as published (Corke & Armstrong-Helouvry 1994).
    # Link side: armature Jm G^2, viscous B G^2, Coulomb Tc |G| (the motor torque tau_m drives
    # the link with G tau_m and turns at G theta_dot).
    motor_inertia: np.ndarray = _spec("kg m^2", "motor armature (rotor) inertia Jm, motor side",
                                      shape=(6,), min=0.0)
    gear_ratio: np.ndarray = _spec("-", "gear ratio G = motor speed / joint speed (signed)",
                                   shape=(6,))
    motor_viscous: np.ndarray = _spec("N m s/rad", "viscous friction B, motor side", shape=(6,),
                                      min=0.0)
    motor_coulomb_positive: np.ndarray = _spec("N m", "Coulomb friction Tc+ while the joint "
                                               "turns positively, motor side", shape=(6,),
                                               min=0.0)
    motor_coulomb_negative: np.ndarray = _spec("N m", "Coulomb friction Tc- while the joint "
                                               "turns negatively, motor side (<= 0)", shape=(6,),
                                               max=0.0)
    friction_zone: float = _spec("rad/s", "motor speed scale of the regularised Coulomb "
                                 "friction Tc tanh(speed / zone); link side zone_i = this / |G_i|",
                                 positive=True)


@dataclass(frozen=True)
class Controller:
    """Computed-torque controller (eq. 2) and its model of the arm."""

    kp: np.ndarray = _spec("1/s^2", "position gain Kp of eq. 2 (diagonal; > 0 on every joint: "
                           "without it the servo holds no position and the closed loop has no "
                           "rest state to start from)", shape=(6,), positive=True)
    kv: np.ndarray = _spec("1/s", "velocity gain Kv of eq. 2 (diagonal)", shape=(6,), min=0.0)
    model_mass_scale: np.ndarray = _spec("-", "controller-model link mass / plant link mass "
                                         "(section III: parameter uncertainty)", shape=(6,),
                                         min=0.0)
    model_inertia_scale: np.ndarray = _spec("-", "controller-model link inertia / plant link "
                                            "inertia", shape=(6,), min=0.0)
    model_armature_scale: np.ndarray = _spec("-", "controller-model motor armature / plant "
                                             "armature", shape=(6,), min=0.0)
    model_viscous_scale: np.ndarray = _spec("-", "controller-model viscous friction / plant "
                                            "viscous friction", shape=(6,), min=0.0)
    coulomb_compensation: str = _spec("-", "Coulomb friction feed-forward in eq. 2: off, or on "
                                      "(regularised sign of the measured joint rate, the "
                                      "plant's zone)", kind="str", choices=("off", "on"))


@dataclass(frozen=True)
class Simulation:
    """Time discretisation of the closed loop."""

    sample_rate: float = _spec("Hz", "controller sampling rate (zero-order hold between samples)",
                               min=SAMPLE_RATE_RANGE[0], max=SAMPLE_RATE_RANGE[1])
    substeps: int = _spec("-", "integrator steps per sample (h = Ts / substeps)", kind="int",
                          positive=True, max=MAX_SUBSTEPS)
    integrator: str = _spec("-", "time integrator", kind="str", choices=("RK44", "RK67",
                                                                         "GeneralizedAlpha"))
    unstable_deflection: np.ndarray = _spec("m, rad, rad", "a run whose |delta - delta(0)| "
                                            "exceeds these is stopped as unstable", shape=(3,),
                                            positive=True)
    unstable_joint_error: float = _spec("rad", "a run whose |theta_des - theta| exceeds this on "
                                        "any joint is stopped as unstable", positive=True)


@dataclass(frozen=True)
class Bench(_PartialGroup):
    """The benchmark motion of ``repro bench``: minimum-jerk moves of joints 2 and 3."""

    move: np.ndarray = _spec("rad", "displacement of each joint from the rest pose at the far end "
                             "of a move", shape=(6,))
    move_time: float = _spec("s", "duration of one move (out or back)", positive=True,
                             max=MAX_DURATION)
    moves: int = _spec("-", "number of moves (alternately out and back)", kind="int",
                       positive=True, max=MAX_MOVES)
    duration: float = _spec("s", "simulated time of one benchmark run", positive=True,
                            max=MAX_DURATION)


@dataclass(frozen=True)
class Sensors:
    """Rope (string-potentiometer) sensors under the platform, their read-out and the
    sensor-placement study (paper section IV.A-B, eq. 4-12)."""

    sx: np.ndarray = _spec("m", "S_xi of eq. 4: x of sensor i's point in platform frame {3}",
                           shape=(3,))
    sz: np.ndarray = _spec("m", "S_zi of eq. 4: z of sensor i's point in platform frame {3}",
                           shape=(3,))
    estimator: str = _spec("-", "deflection estimate the controllers use: exact (eq. 12, the "
                           "paper's layout form), newton (exact inverse of eq. 6, any layout), "
                           "linear (eq. 9), true (bypass sensing)", kind="str",
                           choices=("exact", "newton", "linear", "true"))
    adc_bits: int = _spec("-", "A/D converter resolution; 0 = ideal converter (no quantisation, "
                          "no clipping)", kind="int", min=0, max=24)
    position_full_scale: float = _spec("m", "position channel A/D range: +- this about the "
                                       "calibrated zero (delta = 0)", positive=True)
    position_noise_std: float = _spec("m", "std of white Gaussian noise on each position "
                                      "reading, before the A/D", min=0.0)
    offset: np.ndarray = _spec("m", "residual offset of each position reading after zeroing at "
                               "delta = 0", shape=(3,))
    velocity_source: str = _spec("-", "how m_dot is obtained: measured (the transducer's velocity "
                                 "output) or differentiated (backward difference of the position "
                                 "readings + first-order low-pass)", kind="str",
                                 choices=("measured", "differentiated"))
    velocity_full_scale: float = _spec("m/s", "velocity channel A/D range: +- this",
                                       positive=True)
    velocity_noise_std: float = _spec("m/s", "std of white Gaussian noise on each measured "
                                      "velocity reading, before the A/D", min=0.0)
    velocity_filter_cutoff: float = _spec("Hz", "cut-off of the first-order low-pass after the "
                                          "differentiator (velocity_source = differentiated)",
                                          positive=True)
    arm_half_length: float = _spec("m", "half-length of each arm of the X-shaped platform "
                                   "(sensors allowed on the arms)", positive=True)
    platform_radius: float = _spec("m", "radius of the disk sensors may occupy in the "
                                   "unconstrained placement study", positive=True)
    seed: int = _spec("-", "seed of the sensor-noise generator (and of the placement Monte "
                      "Carlo)", kind="int", min=0, max=MAX_SEED)
    placement_samples: int = _spec("-", "Monte Carlo samples per layout in the placement study",
                                   kind="int", positive=True, max=MAX_PLACEMENT_SAMPLES)
    placement_deflection: np.ndarray = _spec("m, rad, rad", "true gamma, alpha, beta of the "
                                             "placement Monte Carlo drawn uniformly within +- "
                                             "these", shape=(3,), min=0.0)


@dataclass(frozen=True)
class Damper(_PartialGroup):
    """The PD damper of eq. 13 and the sign matrix of eq. 14/15 (used by the NN damper too)."""

    kdp: float = _spec("N m/[delta]", "K_dp of eq. 13, per unit of delta in delta_units", min=0.0)
    kdv: float = _spec("N m s/[delta]", "K_dv of eq. 13, per unit of delta_dot in delta_units",
                       min=0.0)
    delta_units: str = _spec("-", "units the dampers' gains act on: <length>-<angle> with the "
                             "length (gamma) in m, cm or mm and the angles (alpha, beta) in rad, "
                             "mrad or deg; SI = m-rad", kind="str", choices=DELTA_UNITS)
    sign_source: str = _spec("-", "sign matrix used by PD and NN: identified (repro "
                             "identify-signs) or paper (eq. 15 as printed)", kind="str",
                             choices=("identified", "paper"))
    paper_sign_matrix: np.ndarray = _spec("-", "eq. 15: rows u1..u6, columns gamma, alpha, beta, "
                                          "gamma_dot, alpha_dot, beta_dot", shape=(6, 6),
                                          min=-1.0, max=1.0)
    deflection_reference: str = _spec("-", "what the dampers regulate: initial-rest (delta from "
                                      "the sensors' zero at the start) or high-pass (delta minus "
                                      "its slow, quasi-static part)", kind="str",
                                      choices=("initial-rest", "high-pass"))
    highpass_cutoff: float = _spec("Hz", "cut-off of the first-order high-pass of "
                                   "deflection_reference = high-pass", positive=True)
    identify_pulse_acceleration: float = _spec("rad/s^2", "size of the identification pulse on "
                                               "joint j: M_jj(rest) times this (so every joint "
                                               "turns by about the same small angle)",
                                               positive=True)
    identify_pulse_time: float = _spec("s", "duration of the identification pulse",
                                       positive=True, max=MAX_DURATION)
    identify_read_time: float = _spec("s", "time after the pulse's start at which the sign of "
                                      "the response is read", positive=True, max=MAX_DURATION)
    identify_window: float = _spec("s", "length of the recorded response (evidence figure)",
                                   positive=True, max=MAX_DURATION)


@dataclass(frozen=True)
class NeuralNet(_PartialGroup):
    """The online neural damper of section III.A."""

    hidden: int = _spec("-", "hidden neurons (section III.A: 6)", kind="int", positive=True,
                        max=MAX_HIDDEN)
    activation: str = _spec("-", "hidden-layer sigmoid: tanh (bipolar) or logistic", kind="str",
                            choices=("tanh", "logistic"))
    eta: float = _spec("1/s", "learning rate of w_dot = -eta (dJ/dw)' (applied as eta Ts per "
                       "sample)", min=0.0)
    k1: np.ndarray = _spec("N m/[delta]^2", "diagonal K1 of J (weights delta)", shape=(3,),
                           min=0.0)
    k2: np.ndarray = _spec("N m s^2/[delta]^2", "diagonal K2 of J (weights delta_dot)",
                           shape=(3,), min=0.0)
    input_scale: np.ndarray = _spec("1/[delta], s/[delta]", "network input = input_scale * "
                                    "[delta, delta_dot] (in delta_units)", shape=(6,),
                                    positive=True)
    init_std: float = _spec("-", "std of the seeded Gaussian initial weights", min=0.0)
    output_init: str = _spec("-", "initial output weights: zero (the untrained net outputs "
                             "no torque for any input) or random (Gaussian as the hidden ones)",
                             kind="str", choices=("zero", "random"))
    seed: int = _spec("-", "seed of the initial weights", kind="int", min=0, max=MAX_SEED)
    kernel: str = _spec("-", "the per-sample arithmetic: compiled (numba, within "
                        "repro.control.nn_kernel.RUN_TOLERANCE of numpy's) or numpy",
                        kind="str", choices=("compiled", "numpy"))


@dataclass(frozen=True)
class Lqr(_PartialGroup):
    """The optimal linear damper (issue 13): discrete LQR on the closed loop linearised about a
    pose (:mod:`repro.identify.lqr_design`). Bryson's rule: each weight is 1 / scale^2, the
    scale being the size of that quantity one would accept; ``rho`` trades vibration against
    tracking (J = sum rho |delta/s|^2 + |e/s|^2 + |u/s|^2)."""

    deflection_scale: np.ndarray = _spec("m, rad, rad", "Bryson scale of gamma, alpha, beta",
                                         shape=(3,), positive=True)
    deflection_rate_scale: np.ndarray = _spec("m/s, rad/s, rad/s", "Bryson scale of the "
                                              "deflection rates", shape=(3,), positive=True)
    error_scale: np.ndarray = _spec("rad", "Bryson scale of the joint errors theta_des - theta",
                                    shape=(6,), positive=True)
    error_rate_scale: np.ndarray = _spec("rad/s", "Bryson scale of the joint error rates",
                                         shape=(6,), positive=True)
    torque_scale: np.ndarray = _spec("N m", "Bryson scale of u_d on joints 2 and 3", shape=(2,),
                                     positive=True)
    rho: float = _spec("-", "weight of the vibration terms relative to the tracking terms",
                       positive=True)
    deflection_reference: str = _spec("-", "the deflection the LQR regulates: initial-rest (delta "
                                      "minus its value at the start) or high-pass (as "
                                      "damper.deflection_reference)", kind="str",
                                      choices=("initial-rest", "high-pass"))
    coulomb: str = _spec("-", "Coulomb friction in the design model: off (saturated, zero slope) "
                         "or zone (the regularised law's slope at rest)", kind="str",
                         choices=("off", "zone"))


@dataclass(frozen=True)
class Lqg(_PartialGroup):
    """The same-information bound (:mod:`repro.identify.lqg_design`): a discrete LQG that sees
    only the deflection estimate (after ``damper.deflection_reference``), with the LQR's cost
    (``[lqr]``). Its Kalman filter's measurement noise comes from ``[sensors]``; its process
    noise is white torque on the arm's six joints, held over each sample, of std
    ``noise_ratio * joint_torque_noise_std``."""

    joint_torque_noise_std: np.ndarray = _spec("N m", "std of the white torque disturbance on "
                                               "joints 1-6 in the Kalman filter's model (held "
                                               "over a sample)", shape=(6,), positive=True)
    noise_ratio: float = _spec("-", "the filter's joint-torque noise as a multiple of "
                               "joint_torque_noise_std (a tunable of the contest)",
                               positive=True)


@dataclass(frozen=True)
class Trajectories(_PartialGroup):
    """The experiments' desired motions T1 and T2 (paper section V, Fig. 6; see
    :mod:`repro.loop.trajectories`)."""

    profile: str = _spec("-", "time law of every T1 move and of T2's traversal",
                         kind="str", choices=("minimum-jerk", "trapezoidal", "ruckig"))
    trapezoid_blend: float = _spec("-", "trapezoidal profile: acceleration (and deceleration) "
                                   "time as a fraction of the move time", positive=True,
                                   max=0.5)
    design_torque_fraction: float = _spec("-", "design rule of the fast motions: largest peak "
                                          "|torque| / arm.torque_limit on joints 2 and 3",
                                          positive=True, max=1.0)
    slow_factor: float = _spec("-", "design rule: T1-slow's move time / T1-fast's",
                               min=1.0, max=100.0)
    t1_move: np.ndarray = _spec("rad", "T1: displacement of each joint from the rest pose at the "
                                "far end of the out move", shape=(6,))
    t1_fast_move_time: float = _spec("s", "T1-fast: duration of the out and of the back move "
                                     "(repro trajectories --design)", positive=True,
                                     max=MAX_DURATION)
    t1_slow_move_time: float = _spec("s", "T1-slow: duration of the out and of the back move "
                                     "(repro trajectories --design)", positive=True,
                                     max=MAX_DURATION)
    t1_dwell: float = _spec("s", "T1: pause at the far end between the out and back moves",
                            min=0.0, max=MAX_DURATION)
    t2_radius: float = _spec("m", "T2: radius of the circular contour in the arm's x-z plane",
                             positive=True)
    t2_centre_direction: float = _spec("rad", "T2: direction of the circle's centre seen from its "
                                       "start, the rest pose's end-effector position (angle in "
                                       "the x-z plane from +x towards +z)")
    t2_sweep: float = _spec("rad", "T2: angle swept about the centre, a non-zero multiple of "
                            "2 pi (+ = from +x towards +z)")
    t2_duration: float = _spec("s", "T2: time to traverse the contour (repro "
                               "trajectories --design)",
                               positive=True, max=MAX_DURATION)
    ruckig_jerk_time: float = _spec("s", "ruckig profile: time over which the acceleration "
                                    "ramps to its limit (jerk limit = acceleration limit / "
                                    "this)", positive=True, max=10.0)
    shaper: str = _spec("-", "input shaper convolved with every T1 and T2 joint reference "
                        "(repro.loop.shaping)", kind="str",
                        choices=("none", "zv", "zvd", "ei", "multi"))
    shaper_frequencies: np.ndarray = _spec("Hz", "the shaper's design modes (natural "
                                           "frequencies; zv, zvd, ei use the first, multi all; "
                                           "repro resonance)", shape=(3,), positive=True,
                                           max=1000.0)
    shaper_damping: np.ndarray = _spec("-", "the design modes' damping ratios", shape=(3,),
                                       min=0.0, max=0.9)
    shaper_tolerance: float = _spec("-", "EI shaper: residual vibration allowed at the design "
                                    "frequency (V)", positive=True, max=0.3)


@dataclass(frozen=True)
class Params:
    """The resolved parameter set; ``sources`` maps every dotted name to its value's origin."""

    gravity: Gravity
    platform: Platform
    arm: Arm
    controller: Controller
    simulation: Simulation
    sensors: Sensors
    damper: Damper
    nn: NeuralNet
    bench: Bench
    trajectories: Trajectories
    lqr: Lqr
    lqg: Lqg
    sources: dict[str, str] = field(default_factory=dict, compare=False)
    files: tuple[str, ...] = field(default=(), compare=False)

    def replace(self, **changes: Any) -> Params:
        """Copy with dotted-name overrides, e.g. ``replace(**{"platform.mass": 33.0})``.

        Values are validated as if read from a file; sources say "override".
        """
        sources = dict(self.sources)
        raw: dict[str, dict[str, Any]] = {}  # the changed groups' values
        for name, value in changes.items():
            group, _, key = name.partition(".")
            cls = _GROUP_TYPES.get(group)
            if cls is None or key not in _field_names(cls):
                raise ParamsError(f"override: {name}: unknown parameter")
            if group not in raw:
                raw[group] = _group_dict(getattr(self, group))
            raw[group][key] = _to_plain(value)
            sources[name] = "override"
        # the unchanged groups were validated when this set was built, and are immutable
        # (frozen, read-only arrays): they are shared, and only the changed ones are checked
        # (a run config's partial group stays partial: what it did not hold is still missing)
        groups = {g: (_build_group(g, cls, raw, sources, "override", g in PARTIAL_GROUPS)
                      if g in raw else getattr(self, g)) for g, cls in _GROUP_TYPES.items()}
        params = Params(**groups, sources=sources, files=self.files)
        # the identification pulses' check builds the arm's dynamics: only when its inputs
        # changed (what identification_pulses reads: arm, gravity, controller, the pulse)
        pulses = (not raw.keys().isdisjoint(("arm", "gravity", "controller"))
                  or "damper.identify_pulse_acceleration" in changes)
        _check_relations(params, "override", pulses=pulses)
        return params

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict of values (lists for arrays), JSON-serialisable (a run config's
        partial group without the entries it does not hold)."""
        return {g.name: _group_dict(getattr(self, g.name)) for g in _groups()}

    def rows(self) -> list[dict[str, Any]]:
        """One row per parameter: name, value, unit, source, doc."""
        out = []
        for g in _groups():
            obj = getattr(self, g.name)
            for f in dataclasses.fields(g.type_cls):
                name = f"{g.name}.{f.name}"
                if _stored(obj, f.name) is NOT_STORED:
                    continue
                out.append({"name": name, "value": _to_plain(getattr(obj, f.name)),
                            "unit": f.metadata["unit"], "source": self.sources.get(name, ""),
                            "doc": f.metadata["doc"]})
        return out

    def to_json(self) -> str:
        return json.dumps(self.rows(), indent=2)


@dataclass(frozen=True)
class _Group:
    name: str
    type_cls: type


def _groups() -> list[_Group]:
    return [_Group(f.name, _GROUP_TYPES[f.name]) for f in dataclasses.fields(Params)
            if f.name in _GROUP_TYPES]


_GROUP_TYPES: dict[str, type] = {"gravity": Gravity, "platform": Platform, "arm": Arm,
                                 "controller": Controller, "simulation": Simulation,
                                 "sensors": Sensors, "damper": Damper, "nn": NeuralNet,
                                 "bench": Bench,
                                 "trajectories": Trajectories, "lqr": Lqr,
                                 "lqg": Lqg}
#: The parameter groups' names, in order (a file's tables, :meth:`Params.to_dict`'s keys).
GROUP_NAMES = tuple(_GROUP_TYPES)
for _gname in PARTIAL_GROUPS:  # the name a partial group's missing-entry error gives
    _GROUP_TYPES[_gname]._name = _gname


def _to_plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file's tables; a missing, unreadable, non-UTF-8 or malformed file is a one-line
    :class:`ParamsError` naming it."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ParamsError(f"{path}: file not found") from None
    except OSError as e:
        raise ParamsError(f"{path}: cannot read ({e.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ParamsError(f"{path}: not UTF-8 text (byte 0x{data[e.start]:02x} at offset "
                          f"{e.start}); TOML files must be UTF-8") from None
    parsed = _PARSED.get(data)
    if parsed is None:
        try:
            parsed = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ParamsError(f"{path}: invalid TOML ({e})") from None
        if len(_PARSED) >= 64:
            _PARSED.pop(next(iter(_PARSED)))
        _PARSED[data] = parsed
    return copy.deepcopy(parsed)  # the caller's own: it may change it


# parsed TOML files by their bytes: the parameter files are read for every run config, and
# parsing costs ten times the copy
_PARSED: dict[bytes, dict[str, Any]] = {}


_read_toml = read_toml


def _collect(path: Path, chain: tuple[Path, ...] = (),
             origins: dict[str, str] | None = None) -> tuple[dict, dict, tuple[str, ...]]:
    """Read ``path`` and its ``inherits`` chain. Returns raw values, sources and file list;
    fills ``origins`` (if given) with the file each dotted name's value comes from."""
    path = path.resolve()
    if path in chain:
        raise ParamsError(f"{path}: inherits: circular inheritance")
    data = _read_toml(path)
    values: dict[str, dict[str, Any]] = {}
    sources: dict[str, str] = {}
    files: tuple[str, ...] = ()
    parent = data.get("inherits")
    if parent is not None:
        if not isinstance(parent, str):
            raise ParamsError(f"{path}: inherits: must be a file name (string)")
        values, sources, files = _collect(path.parent / parent, chain + (path,), origins)
    files = files + (str(path),)
    for gname, gdata in data.items():
        if gname in RESERVED_KEYS:
            continue
        if gname not in _GROUP_TYPES:
            raise ParamsError(f"{path}: {gname}: unknown parameter group "
                              f"(known: {', '.join(_GROUP_TYPES)})")
        if not isinstance(gdata, dict):
            raise ParamsError(f"{path}: {gname}: must be a table of parameters")
        fields_ = {f.name: f for f in dataclasses.fields(_GROUP_TYPES[gname])}
        for key, entry in gdata.items():
            name = f"{gname}.{key}"
            if key not in fields_:
                raise ParamsError(f"{path}: {name}: unknown parameter")
            unit = fields_[key].metadata["unit"]
            if isinstance(entry, dict):
                extra = set(entry) - {"value", "unit", "source"}
                if extra or "value" not in entry:
                    raise ParamsError(f"{path}: {name}: an entry table needs 'value' and may "
                                      f"have only 'unit' and 'source'")
                if "unit" in entry and entry["unit"] != unit:
                    raise ParamsError(f"{path}: {name}: unit {entry['unit']!r} is not the "
                                      f"declared unit {unit!r}")
                value = entry["value"]
                source = entry.get("source", str(path))
                if not isinstance(source, str) or not source.strip():
                    raise ParamsError(f"{path}: {name}: source must be a non-empty string")
            else:
                value, source = entry, str(path)
            values.setdefault(gname, {})[key] = value
            sources[name] = source
            if origins is not None:
                origins[name] = str(path)
    return values, sources, files


def _check_value(name: str, meta: dict[str, Any], value: Any, where: str) -> Any:
    kind, shape = meta["kind"], meta["shape"]
    if kind == "str":
        if not isinstance(value, str):
            raise ParamsError(f"{where}: {name}: expected a string, got {value!r}")
        if meta["choices"] and value not in meta["choices"]:
            raise ParamsError(f"{where}: {name}: {value!r} is not one of "
                              f"{', '.join(meta['choices'])}")
        return value
    if kind == "float" and shape == () and type(value) in (float, int):
        # the common case, a plain number: the same checks without numpy's per-call cost
        # (a parameter set has ~260 values and is built for every run)
        try:
            x = float(value)
        except OverflowError:  # an integer beyond float's range
            raise ParamsError(f"{where}: {name}: expected finite numbers, got "
                              f"{_short(value)}") from None
        _check_bounds(name, meta, value, where, x, bool, math.isfinite)
        return x
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise ParamsError(f"{where}: {name}: expected an integer, got {value!r}")
        arr = np.array(int(value), dtype=object)  # exact, however large: the bounds decide
    else:
        # strings ("30"), booleans and anything else that numpy would turn into a number
        if not _all_numbers(value):
            raise ParamsError(f"{where}: {name}: expected numbers, got {_short(value)} "
                              f"(a string or boolean is not a number)")
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ParamsError(f"{where}: {name}: expected finite numbers, got "
                              f"{_short(value)}") from None
    if arr.shape != shape:
        want = "a number" if shape == () else f"an array of shape {shape}"
        raise ParamsError(f"{where}: {name}: expected {want}, got shape {arr.shape}")
    _check_bounds(name, meta, value, where, arr, np.all, None if kind == "int" else np.isfinite)
    if kind == "int":
        return int(value)
    if shape == ():
        return float(arr)
    arr.setflags(write=False)
    return arr


def _check_bounds(name: str, meta: dict[str, Any], value: Any, where: str, x: Any,
                  every: Callable[[Any], Any], finite: Callable[[Any], Any] | None) -> None:
    """The finiteness and bound checks of :func:`_check_value` on ``x``, a float (``every`` =
    bool, ``finite`` = math.isfinite) or an array (np.all, np.isfinite; None: no finiteness
    test, for exact integers); ``value`` as given, for the message."""
    if finite is not None and not every(finite(x)):
        raise ParamsError(f"{where}: {name}: must be finite")
    if meta["positive"] and not every(x > 0):
        raise ParamsError(f"{where}: {name}: must be > 0, got {_short(value)}")
    if meta["min"] is not None and not every(x >= meta["min"]):
        raise ParamsError(f"{where}: {name}: must be >= {meta['min']!r}, got {_short(value)}")
    if meta["max"] is not None and not every(x <= meta["max"]):
        raise ParamsError(f"{where}: {name}: must be <= {meta['max']!r}, got {_short(value)}")


def _all_numbers(value: Any) -> bool:
    """Whether ``value`` is a number or (nested) list of numbers: no strings, no booleans."""
    if isinstance(value, bool):
        return False
    if isinstance(value, list | tuple | np.ndarray):
        return all(_all_numbers(v) for v in value)
    return isinstance(value, int | float | np.integer | np.floating)


def _short(value: Any, width: int = 60) -> str:
    """``repr(value)`` cut to ``width`` characters (a huge array or number stays one line)."""
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _stored(group: Any, name: str) -> Any:
    """A group's entry as it is held (:data:`NOT_STORED` too, without the error)."""
    return object.__getattribute__(group, name)


def _group_dict(group: Any) -> dict[str, Any]:
    """One group's values as plain data (lists for arrays), in field order; the entries a
    partial group does not hold left out."""
    return {f.name: _to_plain(v) for f in dataclasses.fields(group)
            if (v := _stored(group, f.name)) is not NOT_STORED}


@functools.cache
def _field_names(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


def _build_group(gname: str, cls: type, values: dict, sources: dict, where: str,
                 partial: bool = False) -> Any:
    """Group ``gname`` of a parameter set from plain ``values``, every value checked
    (``partial``: a missing value is :data:`NOT_STORED`, an error only when read)."""
    kwargs = {}
    for f in dataclasses.fields(cls):
        name = f"{gname}.{f.name}"
        if partial and f.name not in values.get(gname, {}):
            kwargs[f.name] = NOT_STORED
            continue
        if f.name not in values.get(gname, {}):
            raise ParamsError(f"{where}: {name}: missing (no value in this file or the "
                              f"files it inherits)")
        kwargs[f.name] = _check_value(name, f.metadata, values[gname][f.name],
                                      sources.get(name, where))
    return cls(**kwargs)


#: Built parameter groups by (name, whether partial, their values' pickle): a worker builds the
#: runs of a study from their plain dicts, and most groups (the arm, the platform, ...) are the
#: same in every run (immutable, so shared; a value that failed its checks is never kept).
_GROUPS = Memo("params.groups", size=64)


def _build(values: dict, sources: dict, where: str, files: tuple[str, ...],
           partial: frozenset[str] = frozenset(),
           origins: dict[str, str] | None = None) -> Params:
    groups = {}
    for gname, cls in _GROUP_TYPES.items():
        raw = values.get(gname)
        part = gname in partial
        try:
            key = (gname, part, pickle.dumps(raw, 5))
        except Exception:  # noqa: BLE001 - not plain data: built (and checked) as it is
            groups[gname] = _build_group(gname, cls, values, sources, where, part)
            continue

        def build(gname: str = gname, cls: type = cls, key: tuple = key,
                  part: bool = part) -> Any:
            group = _build_group(gname, cls, values, sources, where, part)
            keep_key(group, key)
            return group

        groups[gname] = _GROUPS.get(key, build)
    params = Params(**groups, sources=sources, files=files)
    _check_relations(params, where, origins=origins)
    return params


#: The sign identification's entries (repro identify-signs), checked together and against the
#: arm's torque limits by :func:`_check_relations`.
_IDENTIFY_ENTRIES = ("identify_pulse_acceleration", "identify_pulse_time", "identify_read_time",
                     "identify_window")


def _check_relations(p: Params, where: str, pulses: bool = True,
                     origins: dict[str, str] | None = None) -> None:
    """Checks that involve more than one value (``pulses``: also the identification pulses
    against the torque limits, which builds the arm's dynamics; ``origins``: the file of each
    value, for the step rule's message)."""
    a = p.arm
    if np.any(a.joint_lower >= a.joint_upper):
        raise ParamsError(f"{where}: arm.joint_lower: must be below arm.joint_upper")
    if np.any(a.rest_pose < a.joint_lower) or np.any(a.rest_pose > a.joint_upper):
        raise ParamsError(f"{where}: arm.rest_pose: outside the joint limits")
    # Principal inertias of a rigid body obey the triangle inequality (with a little slack
    # for published data that are rounded, e.g. PUMA link 1: diag(0, 0.35, 0)).
    for name, inertias in (("platform.inertia", [p.platform.inertia]),
                           ("arm.pedestal_inertia", [a.pedestal_inertia])):
        for inertia in inertias:
            ixx, iyy, izz = inertia
            if ixx + iyy < izz or iyy + izz < ixx or ixx + izz < iyy:
                raise ParamsError(f"{where}: {name}: violates the triangle inequality of "
                                  f"principal inertias")
    if np.any(a.gear_ratio == 0.0):
        raise ParamsError(f"{where}: arm.gear_ratio: must be non-zero")
    ts = 1.0 / p.simulation.sample_rate
    if not math.isfinite(ts / p.simulation.substeps):
        raise ParamsError(f"{where}: simulation.substeps: invalid step")
    identified = all(_stored(p.damper, k) is not NOT_STORED for k in _IDENTIFY_ENTRIES)
    if identified:  # a run's config holds none of it when what it runs reads none
        _check_identification(p, where, ts)
    if not pulses:
        return
    if (p.files and where != "override") or where == "config":
        # a parameter file (repro params, run, the experiments) and every run's config (what a
        # run is built from, load_params_from_dict: derived sets included, e.g. the Monte
        # Carlo's perturbed plants, a sweep's points, an experiment's per-run overrides, so
        # that such a run is "failed" with the rule, never "ok" unconverged); not a set in
        # the making (Params.replace: a study or test may change the step in a later call)
        _check_step(p, where, origins)
    if not identified:
        return
    torques = identification_pulses(p)
    over = np.flatnonzero(torques > a.torque_limit)
    if over.size:
        j = int(over[0])
        raise ParamsError(f"{where}: damper.identify_pulse_acceleration: the pulse on joint "
                          f"{j + 1} would be {torques[j]:.4g} N m, beyond its torque limit "
                          f"arm.torque_limit = {a.torque_limit[j]:g} N m")


def _check_identification(p: Params, where: str, ts: float) -> None:
    """The sign identification's times against its recorded window and the first sample."""
    d = p.damper
    for key in ("identify_pulse_time", "identify_read_time"):
        if getattr(d, key) > d.identify_window:
            raise ParamsError(f"{where}: damper.{key}: {getattr(d, key):g} s is beyond the "
                              f"recorded response (damper.identify_window = "
                              f"{d.identify_window:g} s)")
    if d.identify_read_time < 0.5 * ts:
        raise ParamsError(f"{where}: damper.identify_read_time: {d.identify_read_time:g} s is "
                          f"before the first sample after the pulse starts (Ts = {ts:g} s)")

#: The explicit integrators' rule (experiments/base.toml, arm.friction_zone and
#: simulation.substeps, whose sources state it): every joint's stiffest rate lambda (1/s)
#: times the step h = Ts / substeps at most this, so that RK44 resolves the friction's decay
#: (and is far inside its stability bound, |lambda| h < 2.78 on the real axis).
STEP_RULE = 0.75


def stiffest_rates(p: Params) -> tuple[np.ndarray, tuple[str, ...]]:
    """Each plant joint's stiffest rate (1/s) at the rest pose, with its name. For an arm
    joint: the decay rate of its friction, (B G^2 + Tc |G| / (zone / |G|)) / M_jj (the law's
    slope at rest on the joint's inertia, armature included; M_jj of an arm joint in the
    9-joint tree at rest is the fixed-base arm's, since only the bodies beyond a joint enter
    its diagonal term). For a platform coordinate: an upper bound, sqrt(K / M) and its damping
    2 zeta sqrt(K / M) with M the platform's own mass or inertia (the arm's left out), so
    that no plant passes the rule that a full model would reject. inf without inertia."""
    from repro.model.puma import ArmModel, link_side_motors, mass_matrix  # arm dynamics

    motors = link_side_motors(p)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        m_arm = np.diag(mass_matrix(ArmModel.from_params(p), p.arm.rest_pose)).astype(float)
        slope = motors["viscous"] + motors["coulomb"] / motors["zone"]
        arm = np.where(m_arm > 0, slope / np.where(m_arm > 0, m_arm, 1.0), np.inf)
        arm = np.where((slope == 0) & (m_arm <= 0), 0.0, arm)
        m_base = np.array([p.platform.mass, p.platform.inertia[0], p.platform.inertia[1]],
                          dtype=float)
        k = np.abs(np.asarray(p.platform.stiffness, dtype=float))
        omega = np.where(m_base > 0, np.sqrt(k / np.where(m_base > 0, m_base, 1.0)), np.inf)
        base = omega * np.maximum(1.0, 2.0 * np.asarray(p.platform.damping_ratio, float))
    names = ("gamma", "alpha", "beta", *(f"joint {j}" for j in range(1, 7)))
    return np.nan_to_num(np.concatenate([base, arm]), nan=np.inf), names


def _check_step(p: Params, where: str, origins: dict[str, str] | None = None) -> None:
    """The explicit step's rule :data:`STEP_RULE` on every joint's stiffest rate; one line
    naming the rule, the joint, the file and key at fault (:func:`_step_blame`) and the
    substeps that would meet it otherwise."""
    if p.simulation.integrator == "GeneralizedAlpha":  # implicit: no such bound
        return
    ts = 1.0 / p.simulation.sample_rate
    h = ts / p.simulation.substeps
    rates, names = stiffest_rates(p)
    worst = int(np.argmax(rates))
    lam = float(rates[worst])
    if lam * h <= STEP_RULE:
        return
    need = math.ceil(lam * ts / STEP_RULE) if math.isfinite(lam) else math.inf
    fix = (f"simulation.substeps >= {need} meets it" if need <= MAX_SUBSTEPS else
           f"no substeps up to {MAX_SUBSTEPS} meet it")
    raise ParamsError(f"{where}: the explicit step's rule lambda h <= {STEP_RULE:g} fails on "
                      f"{names[worst]}: its stiffest rate lambda = {lam:.3g} 1/s (friction and "
                      f"damping slope, or spring, on its inertia at the rest pose) with h = "
                      f"{h * 1e3:.3g} ms gives lambda h = {lam * h:.3g}; at fault: "
                      f"{_step_blame(p, worst, origins)}; {fix}")


def _step_inputs(p: Params, worst: int) -> list[str]:
    """The dotted names that set joint ``worst``'s stiffest rate (:func:`stiffest_rates`'
    order: gamma, alpha, beta, then joints 1-6), the larger term's first: for the platform
    the spring and its damping over the mass or inertia; for an arm joint the friction term
    that dominates (viscous B G^2, or Coulomb Tc G^2 / zone), then the gear ratio and the
    joint's inertia (armature, links)."""
    if worst < 3:
        body = "platform.mass" if worst == 0 else "platform.inertia"
        return ["platform.stiffness", "platform.damping_ratio", body]
    from repro.model.puma import link_side_motors

    j = worst - 3
    m = link_side_motors(p)
    with np.errstate(divide="ignore", invalid="ignore"):
        coulomb = float(m["coulomb"][j] / m["zone"][j])
    viscous = float(m["viscous"][j])
    friction = ["arm.motor_coulomb_positive", "arm.motor_coulomb_negative",
                "arm.friction_zone"]
    first = friction + ["arm.motor_viscous"] if not coulomb <= viscous else [
        "arm.motor_viscous", *friction]
    return [*first, "arm.gear_ratio", "arm.motor_inertia", "arm.mass", "arm.inertia"]


def _dotted(p: Params, name: str) -> Any:
    """The value of dotted ``name`` in ``p``."""
    group, _, key = name.partition(".")
    return getattr(getattr(p, group), key)


def _step_blame(p: Params, worst: int, origins: dict[str, str] | None) -> str:
    """The step rule's culprits in words: of the values that set the failing rate
    (:func:`_step_inputs`) and the step (substeps, sample rate), those not taken from
    ``experiments/base.toml`` (what the user's file, or an override, changed), each with its
    file; if all are base.toml's, the rate's dominant one there. Without ``origins`` (a run's
    config) those whose values differ from base.toml's."""
    keys = _step_inputs(p, worst) + ["simulation.substeps", "simulation.sample_rate"]  # h
    if origins is None:  # a run's config: what differs from base.toml's values
        try:
            base_p = load_params(BASE_FILE)
        except ParamsError:
            base_p = None
        changed = [k for k in keys if base_p is not None and not np.array_equal(
            _dotted(p, k), _dotted(base_p, k))]
        return ", ".join(changed or keys[:1]) + " (in the run's parameters)"
    base = str(BASE_FILE.resolve())
    changed = [k for k in keys if origins.get(k, base) != base]
    chosen = changed or keys[:1]
    return ", ".join(f"{k} ({origins.get(k, base)})" for k in chosen)


def check_one_sample(duration: float, p: Params, where: str) -> None:
    """A run's duration (s) must hold at least one sample of ``p``'s loop (1 / sample_rate;
    1/64 s in base.toml): a shorter run has nothing to measure. One-line :class:`ParamsError`
    naming ``where`` otherwise."""
    ts = 1.0 / p.simulation.sample_rate
    if duration * p.simulation.sample_rate < 1.0 - 1e-9:  # margin: float rounding
        raise ParamsError(f"{where}: {duration:g} s is less than one sample (Ts = {ts:g} s)")


def identification_pulses(p: Params, scale: float = 1.0) -> np.ndarray:
    """Torques (N m) of the sign identification's pulses (repro identify-signs): M_jj(rest) of
    the controller's arm model times ``damper.identify_pulse_acceleration`` times ``scale``."""
    from repro.model.puma import ArmModel, mass_matrix  # the arm's dynamics import this module

    model = ArmModel.controller_model(p)
    return np.diag(mass_matrix(model, p.arm.rest_pose)) * p.damper.identify_pulse_acceleration \
        * scale


def load_params(path: str | Path | None = None) -> Params:
    """Load and validate a parameter file (default: ``experiments/base.toml``): every group,
    type, unit and bound (``repro.runs.experiment.check_file`` checks a file whole: its
    trajectories and experiment tables too)."""
    path = Path(path) if path is not None else BASE_FILE
    origins: dict[str, str] = {}
    values, sources, files = _collect(path, origins=origins)
    return _build(values, sources, str(path), files, origins=origins)


def load_params_from_dict(values: dict[str, dict[str, Any]],
                          sources: dict[str, str] | None = None) -> Params:
    """Validate a plain nested dict of values (the form of :meth:`Params.to_dict`): a run's
    config, so the explicit step's rule (:data:`STEP_RULE`) is checked too, whichever way the
    set was derived; a group of :data:`PARTIAL_GROUPS` may hold only some entries (a run
    config's ``trajectories``: those its trajectory reads), reading one it does not hold is a
    :class:`ParamsError`."""
    return _build(values, dict(sources or {}), "config", (), PARTIAL_GROUPS)


def units() -> dict[str, str]:
    """Declared unit of every dotted parameter name."""
    return {f"{g.name}.{f.name}": f.metadata["unit"] for g in _groups()
            for f in dataclasses.fields(g.type_cls)}
