"""The sign matrix of eq. 14, identified the paper's way: move the robot, watch the deflections.

Section V: "The matrix S_g is obtained by simply moving the robot and noticing the direction of
the deflection variables with respect to the corresponding joint torques." Here each joint in
turn gets a short torque pulse on top of the computed-torque controller holding the rest pose
(a run that starts at the closed loop's static equilibrium, so without the pulse nothing moves);
the sign of each deflection's and deflection rate's response is read shortly after the pulse's
start (``damper.identify_read_time``): the immediate effect of u on delta, the plant Jacobian
that Saerens & Soquet's sign rule stands for. Rows other than joints 2 and 3 are then set to
zero, as the paper did. For comparison, the quasi-static signs (the new equilibrium under a
sustained torque step) are computed too: they can differ from the immediate ones, because once
the joint has moved, gravity acting on the displaced arm, not the reaction torque, sets the tilt.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from repro.control.computed_torque import ComputedTorque
from repro.control.nn_damper import DAMPED_JOINTS
from repro.fileio import atomic_write_text
from repro.loop.simulate import closed_loop_equilibrium, simulate
from repro.loop.trajectories import Hold
from repro.model.params import Params, ParamsError, identification_pulses
from repro.model.plant import N_BASE, ExudynPlant
from repro.model.signals import Reference, SampledMeasurement
from repro.provenance import SIMULATION_PACKAGES, code_version

#: Column labels of eq. 14/15.
SIGNALS = ("gamma", "alpha", "beta", "gamma_dot", "alpha_dot", "beta_dot")
#: A response below this fraction of the row's largest counts as no response (sign 0).
RELATIVE_ZERO = 1e-6
#: A quasi-static response below this fraction of the largest one (any joint) counts as none:
#: such entries are second-order effects whose sign changes with the pulse size.
QUASI_STATIC_ZERO = 1e-2


@dataclass(frozen=True)
class SignIdentification:
    """Evidence and result of the identification."""

    matrix: np.ndarray        # (6, 6) signs of the immediate response, every joint
    used: np.ndarray          # (6, 6) rows other than joints 2, 3 set to zero (section V)
    response: np.ndarray      # (6, 6) response read at read_time per N m of pulse
    quasi_static: np.ndarray  # (6, 3) signs of the static deflection change under a torque step
    quasi_static_response: np.ndarray  # (6, 3) per N m
    t: np.ndarray             # (n,) s
    delta: np.ndarray         # (6, n, 3) deflection change after a pulse on joint j
    delta_dot: np.ndarray     # (6, n, 3)
    pulse_torque: np.ndarray  # (6,) N m, the pulse on each joint
    pulse_time: float         # s
    read_time: float          # s

    def to_json(self) -> str:
        return json.dumps({
            "columns": list(SIGNALS), "rows": [f"u{j + 1}" for j in range(6)],
            "identified_signs": self.matrix.tolist(), "used_signs": self.used.tolist(),
            "response_per_Nm_at_read_time": self.response.tolist(),
            "quasi_static_signs": self.quasi_static.tolist(),
            "quasi_static_response_per_Nm": self.quasi_static_response.tolist(),
            "pulse_torque_Nm": self.pulse_torque.tolist(), "pulse_time_s": self.pulse_time,
            "read_time_s": self.read_time}, indent=2)


def _signs(values: np.ndarray) -> np.ndarray:
    scale = np.max(np.abs(values), axis=-1, keepdims=True)
    out = np.sign(values)
    out[np.abs(values) <= RELATIVE_ZERO * np.maximum(scale, 1e-300)] = 0.0
    return out


def _quasi_static_signs(static: np.ndarray) -> np.ndarray:
    out = np.sign(static)
    out[np.abs(static) < QUASI_STATIC_ZERO * np.max(np.abs(static))] = 0.0
    return out


def identify_signs(params: Params, pulse_scale: float = 1.0) -> SignIdentification:
    """Pulse each joint from the rest pose and read the signs of the deflections' response.

    The pulse on joint j is M_jj(rest) * ``damper.identify_pulse_acceleration`` * pulse_scale
    (M from the controller's model: what an experimenter would know)."""

    d = params.damper
    if pulse_scale == 0.0:  # a zero pulse moves nothing: every response per N m is 0 / 0
        raise ParamsError("pulse_scale = 0: a zero pulse identifies nothing")
    ct = ComputedTorque.from_params(params)
    pulses = identification_pulses(params, pulse_scale)
    # the pulse's size against the limit, either way (a reversed pulse saturates as well)
    over = np.flatnonzero(~(np.abs(pulses) <= params.arm.torque_limit))
    if over.size:  # a saturated pulse identifies nothing
        j = int(over[0])
        raise ParamsError(f"pulse_scale = {pulse_scale:g}: the pulse on joint {j + 1} would be "
                          f"{pulses[j]:.4g} N m, beyond its torque limit arm.torque_limit = "
                          f"{params.arm.torque_limit[j]:g} N m")
    true_state = params.replace(**{"sensors.estimator": "true"})
    plant = ExudynPlant(true_state)
    hold = Hold(np.array(params.arm.rest_pose))
    ts = 1.0 / params.simulation.sample_rate
    k_read = int(round(d.identify_read_time / ts))
    responses, delta, delta_dot = np.zeros((6, 6)), [], []
    t = None
    for j in range(6):
        def disturbance(time: float, j: int = j) -> np.ndarray:
            u = np.zeros(6)
            if time < d.identify_pulse_time - 1e-12:
                u[j] = pulses[j]
            return u

        r = simulate(true_state, hold, d.identify_window, plant=plant, disturbance=disturbance)
        if r.status != "ok":
            raise RuntimeError(f"sign identification: pulse on joint {j + 1}: {r.reason}")
        dd = r.delta - r.delta[0]
        delta.append(dd)
        delta_dot.append(r.delta_dot)
        responses[j] = np.concatenate([dd[k_read], r.delta_dot[k_read]]) / pulses[j]
        t = r.t

    # quasi-static: the closed loop's new equilibrium under a sustained torque on joint j
    ref = hold(0.0)
    q_rest = closed_loop_equilibrium(plant.tree, ct, ref)
    static = np.zeros((6, 3))
    for j in range(6):
        stepped = _WithExtraTorque(ct, j, pulses[j])
        q = closed_loop_equilibrium(plant.tree, stepped, ref)
        static[j] = (q[:N_BASE] - q_rest[:N_BASE]) / pulses[j]

    signs = np.concatenate([_signs(responses[:, :3]), _signs(responses[:, 3:])], axis=1)
    used = np.zeros_like(signs)
    used[list(DAMPED_JOINTS)] = signs[list(DAMPED_JOINTS)]
    return SignIdentification(matrix=signs, used=used, response=responses,
                              quasi_static=_quasi_static_signs(static),
                              quasi_static_response=static,
                              t=np.asarray(t), delta=np.array(delta),
                              delta_dot=np.array(delta_dot), pulse_torque=pulses,
                              pulse_time=d.identify_pulse_time, read_time=k_read * ts)


class _WithExtraTorque:
    """A controller plus a constant torque on one joint (for the quasi-static signs)."""

    def __init__(self, inner: ComputedTorque, joint: int, torque: float) -> None:
        self.inner, self.joint, self.torque = inner, joint, torque

    def reset(self) -> None:
        self.inner.reset()

    def step(self, measurement: SampledMeasurement, reference: Reference) -> np.ndarray:
        u = self.inner.step(measurement, reference).copy()
        u[self.joint] += self.torque
        return u


#: The parameter groups the identification depends on (besides damper.identify_*): the
#: dampers' own gains, the NN, the sensors (read noise-free here) and the trajectories do not
#: change it, so a gain sweep identifies the signs once.
_IDENTIFICATION_GROUPS = ("gravity", "platform", "arm", "controller", "simulation")


def identification_code_version(package_dir: str | Path | None = None) -> str:
    """The version of the code an identification runs: the simulation's and this module's
    (it imports nothing else), not the rest of :mod:`repro.identify`, so an edit of the LQR
    design, say, identifies nothing again and re-keys no damper's run (the identification's
    key is in every PD and NN run's config). ``package_dir``: a copy of the package (tests)."""
    root = Path(package_dir) if package_dir is not None else Path(__file__).parents[1]
    own = (root / "identify" / "signs.py").read_bytes()
    h = hashlib.sha256(code_version(SIMULATION_PACKAGES, root).encode())
    h.update(b"identify/signs.py\0" + own)
    return h.hexdigest()


def identification_key(params: Params, code: str | None = None) -> str:
    """sha256 (hex) of what the identified matrix depends on: the parameter groups of
    :data:`_IDENTIFICATION_GROUPS`, ``damper.identify_*``, and the code
    (``code``: :func:`identification_code_version`, computed if not given)."""
    key = identification_inputs(params)
    key["code"] = code if code is not None else identification_code_version()
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def identification_inputs(params: Params) -> dict[str, Any]:
    """The parameters an identification reads: the groups of :data:`_IDENTIFICATION_GROUPS`
    (the plant, its servo and the integrator) and ``damper.identify_*``, as plain data."""
    full = params.to_dict()
    key: dict[str, Any] = {g: full[g] for g in _IDENTIFICATION_GROUPS}
    key["damper"] = {k: v for k, v in full["damper"].items() if k.startswith("identify_")}
    return key


class SignMatrices:
    """Resolves the sign matrix of parameter sets for the runs' configurations (design-time
    work above the loop: the dampers only take the result).

    ``damper.sign_source = "paper"``: eq. 15 as printed. ``"identified"``:
    :func:`identify_signs`, once per distinct :func:`identification_key` for this object, and
    kept in ``cache_dir/<key>.json`` if given (the run store's ``signs/``), so that reading
    stored runs never repeats the six pulse runs. Each file carries the sha256 of its content
    (:func:`read_sign_file` verifies it): a damaged file is identified again with a warning,
    never used. No state outside the object. The code's
    version is read once per object, when first needed (as :class:`repro.runs.store.RunStore`
    reads it once): hashing the source files for every run's config cost more than the rest
    of its key.
    """

    def __init__(self, cache_dir: str | Path | None = None) -> None:
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self._known: dict[str, list[list[float]]] = {}
        self._code_version: str | None = None

    @property
    def _code(self) -> str:
        if self._code_version is None:  # on first use: "paper" sign sources never need it
            self._code_version = identification_code_version()
        return self._code_version

    def resolve(self, params: Params) -> dict[str, Any]:
        """``{"sign_matrix": 6x6 list, "sign_source": text}`` for a run's configuration."""
        if params.damper.sign_source == "paper":
            return {"sign_matrix": np.array(params.damper.paper_sign_matrix, float).tolist(),
                    "sign_source": "paper eq. 15 (damper.sign_source = paper)"}
        key = identification_key(params, self._code)
        if key not in self._known:
            self._known[key] = self._cached(key) or self._identify(key, params)
        return {"sign_matrix": self._known[key],
                "sign_source": f"identified by pulsing each joint (repro identify-signs), "
                               f"identification {key[:16]}"}

    def matrix(self, params: Params) -> np.ndarray:
        """The (6, 6) sign matrix the dampers use."""
        return np.array(self.resolve(params)["sign_matrix"], dtype=float)

    def _path(self, key: str) -> Path | None:
        return self.cache_dir / f"{key}.json" if self.cache_dir is not None else None

    def _cached(self, key: str) -> list[list[float]] | None:
        """The stored matrix of ``key``, or None if there is none; a file that is damaged
        (unreadable, of another key, or not matching its checksum) is None with a warning
        naming it, and is identified again."""
        path = self._path(key)
        if path is None or not path.exists():
            return None
        try:
            return read_sign_file(path, key)
        except ValueError as e:
            warnings.warn(f"damaged sign matrix file, identifying it again: {e}", stacklevel=2)
            return None

    def remember(self, params: Params, identification: SignIdentification) -> None:
        """Keep an identification made elsewhere (the pipeline's sign study) for ``params``,
        so that resolving them does not pulse the joints again."""
        key = identification_key(params, self._code)
        self._known[key] = self._store(key, identification.used.tolist())

    def _identify(self, key: str, params: Params) -> list[list[float]]:
        return self._store(key, identify_signs(params).used.tolist())

    def _store(self, key: str, matrix: list[list[float]]) -> list[list[float]]:
        path = self._path(key)
        if path is not None:
            body = {"key": key, "used_signs": matrix}
            atomic_write_text(path, json.dumps({**body, "sha256": _sign_checksum(body)}) + "\n")
        return matrix


def _sign_checksum(body: dict[str, Any]) -> str:
    """sha256 (hex) of a sign file's content (its key and matrix) as canonical JSON."""
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def read_sign_file(path: Path, key: str) -> list[list[float]]:
    """The used sign matrix stored in ``path`` for identification ``key``, its checksum
    verified; ``ValueError`` naming the file if it is unreadable, of another key, not a 6 x 6
    matrix of -1, 0, 1 or does not match its checksum."""
    try:
        data = json.loads(Path(path).read_text())
        body = {"key": data["key"], "used_signs": data["used_signs"]}
        checksum = data["sha256"]
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: unreadable ({e})") from None
    except (ValueError, KeyError, TypeError):
        raise ValueError(f"{path}: not a sign matrix file (bad JSON or missing entries)") from None
    if checksum != _sign_checksum(body):
        raise ValueError(f"{path}: content does not match its checksum")
    if body["key"] != key:
        raise ValueError(f"{path}: holds identification {str(body['key'])[:16]}, not {key[:16]}")
    matrix = body["used_signs"]
    ok = (isinstance(matrix, list) and len(matrix) == 6
          and all(isinstance(r, list) and len(r) == 6
                  and all(type(v) in (int, float) and v in (-1, 0, 1) for v in r)
                  for r in matrix))
    if not ok:
        raise ValueError(f"{path}: used_signs is not a 6 x 6 matrix of -1, 0, 1")
    return matrix


def sign_matrix(params: Params, matrices: SignMatrices | None = None) -> np.ndarray:
    """The sign matrix the dampers use: identified (default) or the paper's eq. 15."""
    return (matrices if matrices is not None else SignMatrices()).matrix(params)


def compare_with_paper(identified: np.ndarray, paper: np.ndarray) -> list[dict[str, object]]:
    """Entry-by-entry comparison of the rows of joints 2 and 3 with eq. 15."""
    rows = []
    for j in DAMPED_JOINTS:
        for c, name in enumerate(SIGNALS):
            rows.append({"joint": j + 1, "signal": name, "identified": int(identified[j, c]),
                         "paper": int(paper[j, c]),
                         "agree": bool(identified[j, c] == paper[j, c])})
    return rows
