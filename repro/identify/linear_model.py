"""The linearised plant as python-control systems (issue 36 item 1): ``repro linearize``.

:func:`linear_plant` returns the sampled loop at ``simulation.sample_rate`` (64 Hz) about a pose
as a discrete ``control.StateSpace`` (dt = Ts) from the dampers' torques on joints 2 and 3 to
the platform's deflections and the rope sensors' readings:

* ``servo="closed"``: the plant of eq. 1 with the computed-torque servo of eq. 2 closed around
  it, exactly :func:`repro.identify.lqr_design.linearise` (zero-order hold, the controller's
  own sampled feedback), the model whose modes ``repro resonance`` prints in its model column;
* ``servo="open"``: the plant alone, about the same equilibrium. Open-loop linearisation needs
  the controller's torque at the equilibrium, u_c0 (it balances gravity there), as a constant
  input held on all six joints: the state, inputs and outputs are deviations from that
  operating point, and u_d is the torque on top of u_c0. Without the servo the arm has no
  restoring force but gravity's, so this system is unstable (gravity tips the arm away).

Friction (``friction``): the joints' regularised Coulomb law enters by its slope at rest
(``"zone"``, :data:`repro.identify.modes.FRICTION`, as ``model_modes`` and ``repro resonance``
take it), valid while the joint rates stay inside ``arm.friction_zone`` (0.028-0.056 rad/s at
the links); ``"off"``: viscous friction only (the LQR design's model).

States, inputs and outputs (deviations from the equilibrium; names as in the systems, units in
:attr:`LinearPlant.units`):

=====================================  =====================  ===========================
name                                   unit                   what
=====================================  =====================  ===========================
gamma, alpha, beta                     m, rad, rad            platform deflections (eq. 1)
e1 .. e6                               rad                    joint errors theta_des - theta
gamma_dot, alpha_dot, beta_dot         m/s, rad/s, rad/s      their rates
e1_dot .. e6_dot                       rad/s                  joint error rates
u_d2, u_d3 (inputs)                    N m                    damper torque on joints 2, 3
gamma, alpha, beta (outputs)           m, rad, rad            the deflections
m1, m2, m3 (outputs)                   m                      rope readings, noise-free
``*_dot`` of the six (``rates=True``)  m/s, rad/s             their rates
=====================================  =====================  ===========================

The readings are eq. 6's exact z component linearised at the equilibrium's deflection
(:func:`repro.model.sensors.readings_jacobian` at delta0, the static sag), without the sensors'
noise, quantisation or offset (a constant); their rates have the same Jacobian (the product
term vanishes at rest). Sign conventions: e = theta_des - theta, so a positive u_d on a joint
drives its e negative.

:func:`pulse_match` measures the model against the nonlinear loop: a small torque pulse on
joints 2 and 3 (the resonance study's pulse, scaled) simulated by :func:`repro.loop.simulate.
simulate` (Exudyn, noise-free sensors) against ``control.forced_response`` of the same pulse.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np

from repro.control.computed_torque import ComputedTorque
from repro.control.lqr_damper import INPUT_JOINTS
from repro.identify.lqr_design import sampled_plant, state_transform
from repro.identify.modes import FRICTION, Mode, _mode_from_pole
from repro.model.params import Params, ParamsError
from repro.model.plant import N_ARM, N_BASE
from repro.model.sensors import DELTA_NAMES, DELTA_UNITS, Layout, readings_jacobian
from repro.model.signals import Reference

_RATE_UNITS = ("m/s", "rad/s", "rad/s")
#: Names of the 18 states, in :data:`repro.control.lqr_damper.STATE`'s order, and their units.
STATES = (*DELTA_NAMES, *(f"e{j + 1}" for j in range(N_ARM)),
          *(f"{n}_dot" for n in DELTA_NAMES), *(f"e{j + 1}_dot" for j in range(N_ARM)))
STATE_UNITS = (*DELTA_UNITS, *("rad",) * N_ARM, *_RATE_UNITS, *("rad/s",) * N_ARM)
INPUTS = tuple(f"u_d{j + 1}" for j in INPUT_JOINTS)
INPUT_UNITS = ("N m",) * len(INPUTS)
READINGS = ("m1", "m2", "m3")
OUTPUTS = (*DELTA_NAMES, *READINGS)
OUTPUT_UNITS = (*DELTA_UNITS, "m", "m", "m")
RATE_OUTPUTS = tuple(f"{n}_dot" for n in OUTPUTS)
RATE_OUTPUT_UNITS = (*_RATE_UNITS, "m/s", "m/s", "m/s")
#: The servo variants.
SERVOS = ("closed", "open")
#: |Im z| at or below this counts as a real pole (eigenvalue rounding is ~1e-15 on |z| <= 1).
COMPLEX_TOL = 1e-12
FRICTIONS = ("zone", "off")


@dataclass(frozen=True)
class LinearPlant:
    """A discrete ``control.StateSpace`` (``system``, dt = ``ts`` s) about ``pose`` (rad) with
    the equilibrium ``q0`` (9,: m, rad, rad, rad x 6); ``units``: each state's, input's and
    output's unit by name; ``mass`` (9, 9) the plant's mass matrix at q0 (SI), which tells the
    platform's modes from the servo's (:meth:`modes`)."""

    system: control.StateSpace
    pose: np.ndarray
    q0: np.ndarray
    ts: float
    servo: str
    friction: str
    units: dict[str, str]
    mass: np.ndarray

    @property
    def states(self) -> list[str]:
        return list(self.system.state_labels)

    @property
    def inputs(self) -> list[str]:
        return list(self.system.input_labels)

    @property
    def outputs(self) -> list[str]:
        return list(self.system.output_labels)

    def modes(self) -> list[Mode]:
        """Every complex pole pair once (s = ln(z) / Ts of the one with Im z > 0; a real z,
        negative ones included, is no vibration mode: a negative z is a fast pole the zero-order
        hold folds to the Nyquist frequency), with
        the share of its eigenvector's kinetic part in the platform's coordinates (the rates
        weighed by ``mass``, as :func:`repro.identify.modes.model_modes` does), ascending in
        frequency."""
        z, vecs = np.linalg.eig(np.asarray(self.system.A))
        n = N_BASE + N_ARM
        out = []
        for i, zi in enumerate(z):
            if zi.imag <= COMPLEX_TOL:
                continue
            s = complex(np.log(complex(zi))) / self.ts
            rate = vecs[n:, i]
            total = float(np.real(rate.conj() @ self.mass @ rate))
            base = float(np.real(rate[:N_BASE].conj() @ self.mass[:N_BASE, :N_BASE]
                                 @ rate[:N_BASE]))
            out.append(_mode_from_pole(s, share=base / total if total > 0 else 0.0))
        return sorted(out, key=lambda m: m.frequency)

    def platform_modes(self, count: int = 3) -> list[Mode]:
        """The ``count`` modes with the largest platform share, ascending in frequency (for the
        closed servo with ``friction="zone"``: ``repro resonance``'s model column)."""
        return sorted(sorted(self.modes(), key=lambda m: -m.platform_share)[:count],
                      key=lambda m: m.frequency)


def _output_matrix(params: Params, q0: np.ndarray, rates: bool) -> np.ndarray:
    """C (6 or 12, 18) of the outputs on z: the deflections and J(delta0) times them."""
    layout = Layout.from_config(params.sensors)
    layout.check()
    jac = readings_jacobian(layout, q0[:N_BASE])  # (3 readings, 3 deflections): 1, m/rad
    n = N_BASE + N_ARM
    pos = np.zeros((2 * N_BASE, 2 * n))
    pos[:N_BASE, :N_BASE] = np.eye(N_BASE)
    pos[N_BASE:, :N_BASE] = jac
    if not rates:
        return pos
    vel = np.zeros_like(pos)
    vel[:, n:n + N_BASE] = pos[:, :N_BASE]
    return np.vstack([pos, vel])


def _check_pose(params: Params, pose: np.ndarray) -> None:
    """ParamsError unless ``pose`` is 6 finite angles within the joint limits (rad)."""
    if pose.shape != (N_ARM,) or not np.all(np.isfinite(pose)):
        raise ParamsError(f"pose: expected {N_ARM} finite joint angles in rad, got {pose}")
    lower, upper = np.asarray(params.arm.joint_lower), np.asarray(params.arm.joint_upper)
    bad = np.flatnonzero((pose < lower) | (pose > upper))
    if bad.size:
        j = int(bad[0])
        raise ParamsError(f"pose: joint {j + 1} at {pose[j]:.4f} rad is outside its limits "
                          f"[{lower[j]:.4f}, {upper[j]:.4f}] rad (arm.joint_lower, joint_upper)")


def linear_plant(params: Params, pose: np.ndarray | None = None, servo: str = "closed",
                 friction: str = FRICTION, rates: bool = False) -> LinearPlant:
    """The sampled plant about holding ``pose`` (rad, default ``arm.rest_pose``) as a discrete
    ``control.StateSpace``, servo ``closed`` or ``open``, ``friction`` ``zone`` or ``off``,
    with the outputs' rates if ``rates`` (see the module docstring). A bad pose, servo or
    friction is a :class:`ParamsError`."""
    if servo not in SERVOS:
        raise ParamsError(f"servo: expected one of {', '.join(SERVOS)}, got {servo!r}")
    if friction not in FRICTIONS:
        raise ParamsError(f"friction: expected one of {', '.join(FRICTIONS)}, got {friction!r}")
    pose = np.array(params.arm.rest_pose if pose is None else pose, dtype=float)
    _check_pose(params, pose)
    sp = sampled_plant(params.replace(**{"lqr.coulomb": friction}), pose)
    ad = sp.ad + sp.bd @ sp.feedback if servo == "closed" else sp.ad  # u = u_c0 + F x + u_d
    t = state_transform()
    q0, ts = sp.q0, sp.ts
    c = _output_matrix(params, q0, rates)
    outputs = (*OUTPUTS, *RATE_OUTPUTS) if rates else OUTPUTS
    units = (*OUTPUT_UNITS, *RATE_OUTPUT_UNITS) if rates else OUTPUT_UNITS
    system = control.ss(t @ ad @ t, t @ sp.bd[:, list(INPUT_JOINTS)], c,
                        np.zeros((c.shape[0], len(INPUTS))), ts, states=list(STATES),
                        inputs=list(INPUTS), outputs=list(outputs),
                        name=f"repro_{servo}_servo")
    return LinearPlant(system=system, pose=pose, q0=q0, ts=ts, servo=servo, friction=friction,
                       units={**dict(zip(STATES, STATE_UNITS, strict=True)),
                              **dict(zip(INPUTS, INPUT_UNITS, strict=True)),
                              **dict(zip(outputs, units, strict=True))},
                       mass=sp.mass)


# ---------------------------------------------------------------------------------------------
# Poses by name or by angles


def resolve_pose(params: Params, text: str) -> np.ndarray:
    """(6,) rad: a pose of ``repro resonance`` by name (:data:`repro.loop.poses.POSES`:
    rest, T1-far, T2-half) or six comma-separated joint angles in rad; ParamsError otherwise
    (also for angles outside the joint limits)."""
    from repro.loop.poses import POSES, pose_of

    text = text.strip()
    if text in POSES:
        return pose_of(params, text)
    parts = [p for p in text.replace(" ", ",").split(",") if p]
    try:
        pose = np.array([float(p) for p in parts], dtype=float)
    except ValueError:
        pose = np.zeros(0)
    if pose.shape != (N_ARM,) or not np.all(np.isfinite(pose)):
        raise ParamsError(f"pose {text!r}: expected one of {', '.join(POSES)} or {N_ARM} "
                          f"comma-separated finite joint angles in rad")
    _check_pose(params, pose)
    return pose


# ---------------------------------------------------------------------------------------------
# The linear model against the nonlinear loop

#: The pulse's scale against the resonance study's (``repro.identify.modes.pulse_record``:
#: 4 rad/s^2 x the controller model's inertia for 62.5 ms, about 18 N m on joint 2): 1 % keeps
#: the joint rates near 2.5 mrad/s, a tenth of the Coulomb law's zone at the links
#: (0.028 rad/s, arm.friction_zone over the gear ratio), where its slope at rest holds.
PULSE_SCALE = 0.01
#: s of the comparison: the pulse and 3 s of its decay (about 8 periods of the 2.5 Hz mode).
PULSE_DURATION = 3.0


@dataclass(frozen=True)
class PulseMatch:
    """A pulse ``torque`` (N m on joints 2, 3) for ``pulse_time`` s through the nonlinear loop
    and through the linear model: ``t`` (N,) s, ``nonlinear`` and ``linear`` (N, outputs) in
    the outputs' units, deviations from the equilibrium."""

    t: np.ndarray
    nonlinear: np.ndarray
    linear: np.ndarray
    outputs: tuple[str, ...]
    torque: np.ndarray
    pulse_time: float

    def relative_rms_error(self) -> np.ndarray:
        """Per output: RMS(linear - nonlinear) / RMS(nonlinear) over the record (-)."""
        err = np.sqrt(np.mean((self.linear - self.nonlinear) ** 2, axis=0))
        ref = np.sqrt(np.mean(self.nonlinear**2, axis=0))
        return err / np.maximum(ref, 1e-300)


def pulse_torque(params: Params, scale: float = PULSE_SCALE) -> np.ndarray:
    """(2,) N m on joints 2 and 3: the resonance study's pulse (joint 3 opposite to joint 2,
    :func:`repro.identify.modes.pulse_record`) times ``scale``."""
    from repro.model.params import identification_pulses

    pulses = identification_pulses(params, scale)
    return np.array([pulses[1], -pulses[2]])


def _nonlinear_pulse(params: Params, plant: LinearPlant, torque: np.ndarray,
                     pulse_time: float, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,) s, outputs (N, 6)): the pulse through the nonlinear loop, deviations from the
    start. Closed servo: :func:`repro.loop.simulate.simulate` holding the pose (the readings
    its rope sensors give, noise-free); open: the Exudyn plant alone
    (:class:`repro.model.plant.ExudynPlant`) under the equilibrium's torque u_c0 held, the
    readings by eq. 6 exactly (:func:`repro.model.sensors.exact_readings`)."""
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import Hold
    from repro.model.plant import ExudynPlant
    from repro.model.sensors import exact_readings
    from repro.model.signals import SampledMeasurement

    full = np.zeros(N_ARM)
    full[list(INPUT_JOINTS)] = torque
    if plant.servo == "closed":
        def disturbance(time: float) -> np.ndarray:
            return full if time < pulse_time - 1e-12 else np.zeros(N_ARM)

        r = simulate(params, Hold(plant.pose), duration, disturbance=disturbance)
        if r.status != "ok":
            raise RuntimeError(f"pulse match: {r.reason}")
        return r.t, np.hstack([r.delta - r.delta[0], r.m - r.m[0]])
    ref = Reference(plant.pose, np.zeros(N_ARM), np.zeros(N_ARM))
    u0 = ComputedTorque.from_params(params).step(
        SampledMeasurement(0.0, plant.q0[N_BASE:], np.zeros(N_ARM)), ref)
    ts = plant.ts

    def on_sample(k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return u0 + full if k * ts < pulse_time - 1e-12 else u0.copy()

    exu = ExudynPlant(params)
    log = exu.run(plant.q0, np.zeros(exu.n), int(round(duration / ts)), on_sample)
    delta = log.q[:, :N_BASE]
    m = exact_readings(Layout.from_config(params.sensors), delta)
    return log.t, np.hstack([delta - delta[0], m - m[0]])


def pulse_match(params: Params, plant: LinearPlant, scale: float = PULSE_SCALE,
                duration: float = PULSE_DURATION) -> PulseMatch:
    """The pulse of :func:`pulse_torque` (``scale``) for ``damper.identify_pulse_time`` s at
    ``plant``'s pose through the nonlinear loop (sensors noise-free and unquantised; the open
    servo holds the equilibrium's torque u_c0) and through ``plant.system``
    (``control.forced_response``), over ``duration`` s."""
    quiet = params.replace(**{"sensors.position_noise_std": 0.0,
                              "sensors.velocity_noise_std": 0.0, "sensors.adc_bits": 0})
    pulse_time = params.damper.identify_pulse_time
    torque = pulse_torque(params, scale)
    t, nonlinear = _nonlinear_pulse(quiet, plant, torque, pulse_time, duration)
    u = np.zeros((len(t), len(INPUTS)))
    u[t < pulse_time - 1e-12] = torque
    response = control.forced_response(plant.system, T=t, U=u.T)
    linear = np.asarray(response.outputs).T[:, :len(OUTPUTS)]
    return PulseMatch(t=t, nonlinear=nonlinear, linear=linear, outputs=OUTPUTS,
                      torque=torque, pulse_time=pulse_time)


# ---------------------------------------------------------------------------------------------
# Saving and loading (.npz)


def check_target(path: str | Path) -> Path:
    """``path`` as a Path if a model may be written there: absent or a regular file, its
    folder existing and writable; ParamsError (one line) otherwise, before any work."""
    import os

    from repro.fileio import is_read_only

    path = Path(path)
    if path.exists() and not path.is_file():
        raise ParamsError(f"{path}: not a regular file; refusing to write the model there")
    if path.suffix != ".npz":
        raise ParamsError(f"{path}: the model is written as .npz (numpy.savez); name it *.npz")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ParamsError(f"{path}: no folder {parent}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ParamsError(f"{path}: folder {parent} is not writable")
    if is_read_only(path):
        raise ParamsError(f"{path}: read-only file, not rewritten")
    return path


def save_plant(plant: LinearPlant, path: str | Path) -> Path:
    """Write ``plant`` to ``path`` (.npz, atomically: a temporary file renamed over it): A, B,
    C, D, dt (s), pose (rad), q0, servo, friction and the names and units of the states,
    inputs and outputs (string arrays: ``numpy.load`` reads them without pickle)."""
    from repro.fileio import atomic_write

    path = check_target(path)
    sys_ = plant.system
    names = {"states": plant.states, "inputs": plant.inputs, "outputs": plant.outputs}
    arrays = {"A": np.asarray(sys_.A), "B": np.asarray(sys_.B), "C": np.asarray(sys_.C),
              "D": np.asarray(sys_.D), "dt": np.float64(plant.ts), "pose": plant.pose,
              "q0": plant.q0, "mass": plant.mass, "servo": np.str_(plant.servo),
              "friction": np.str_(plant.friction)}
    for key, labels in names.items():
        arrays[key] = np.array(labels, dtype=str)
        arrays[f"{key[:-1]}_units"] = np.array([plant.units[n] for n in labels], dtype=str)
    return atomic_write(path, lambda f: np.savez(f, **arrays), refuse_read_only=True)


def load_plant(path: str | Path) -> LinearPlant:
    """A :class:`LinearPlant` from a file of :func:`save_plant` (names, units and dt kept)."""
    with np.load(Path(path), allow_pickle=False) as d:
        names = {k: [str(v) for v in d[k]] for k in ("states", "inputs", "outputs")}
        units: dict[str, str] = {}
        for key, labels in names.items():
            units.update(zip(labels, (str(u) for u in d[f"{key[:-1]}_units"]), strict=True))
        ts = float(d["dt"])
        system = control.ss(d["A"], d["B"], d["C"], d["D"], ts, states=names["states"],
                            inputs=names["inputs"], outputs=names["outputs"])
        return LinearPlant(system=system, pose=np.array(d["pose"]), q0=np.array(d["q0"]),
                           ts=ts, servo=str(d["servo"]), friction=str(d["friction"]),
                           units=units, mass=np.array(d["mass"]))


# ---------------------------------------------------------------------------------------------
# In words


def summary_lines(plant: LinearPlant, pose_name: str) -> list[str]:
    """The system's size, names and modes (from its discrete poles: natural frequency Hz,
    damping ratio, platform share), for the command line."""
    s = plant.system
    poles = s.poles()
    radius = float(np.max(np.abs(poles)))
    out = [f"linearised at {pose_name} (theta = "
           + ", ".join(f"{v:.4f}" for v in plant.pose) + " rad), servo "
           f"{plant.servo}, friction {plant.friction}, dt = {plant.ts:g} s",
           f"  {s.nstates} states: " + ", ".join(plant.states),
           "  inputs: " + ", ".join(f"{n} ({plant.units[n]})" for n in plant.inputs),
           "  outputs: " + ", ".join(f"{n} ({plant.units[n]})" for n in plant.outputs),
           f"  spectral radius {radius:.6f} ({'stable' if radius < 1 else 'unstable'})",
           "modes (s = ln(z) / Ts of the discrete poles; platform = share of the mode's "
           "kinetic energy in gamma, alpha, beta):"]
    modes = plant.modes()
    platform = sorted(range(len(modes)), key=lambda i: -modes[i].platform_share)[:3]
    for i, m in enumerate(modes):
        tag = "platform" if i in platform else "servo/arm"
        out.append(f"  {m.natural_frequency:8.4f} Hz, zeta {m.damping:.4f}, platform share "
                   f"{m.platform_share:.3f} ({tag})")
    real = int(np.sum(np.abs(np.imag(poles)) <= COMPLEX_TOL))
    outside = int(np.sum(np.abs(poles) >= 1.0 - COMPLEX_TOL))
    out.append(f"  and {real} real poles; {outside} of all {len(poles)} poles on or outside "
               f"the unit circle")
    return out


def match_lines(match: PulseMatch) -> list[str]:
    """The pulse comparison in words: per output, the relative RMS error and the peak."""
    err = match.relative_rms_error()
    peak = np.max(np.abs(match.nonlinear), axis=0)
    head = (f"linear model vs nonlinear loop: a pulse of {match.torque[0]:.4g} / "
            f"{match.torque[1]:.4g} N m on joints 2 / 3 for {match.pulse_time:g} s, "
            f"{match.t[-1]:g} s record, noise-free sensors: relative RMS error "
            "RMS(linear - nonlinear) / RMS(nonlinear)")
    units = dict(zip(OUTPUTS, OUTPUT_UNITS, strict=True))
    rows = [f"  {name:5s} {e * 100:8.3f} %   (peak {p:.3g} {units[name]})"
            for name, e, p in zip(match.outputs, err, peak, strict=True)]
    return [head, *rows]
