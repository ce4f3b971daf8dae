"""Controller-side PUMA 560 model on a fixed base, with motors and joint friction (no Exudyn).

Standard Denavit-Hartenberg convention (Corke): the pose of link frame i is
``T_i = T_{i-1} Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; joint i turns about z_{i-1}. Link
data (COM, principal inertia about the COM) are given in link frame i, as in the Robotics
Toolbox's ``DHRobot``. Gravity acts along world -z; the base frame is the world frame.

Motors, at the link side (Corke & Armstrong-Helouvry 1994 publish them at the motor: Jm, G, B,
Tc): armature ``Jm G^2`` adds to the diagonal of M, viscous friction ``B G^2 theta_dot`` and,
if switched on, Coulomb friction ``Tc |G|`` (regularised, as in the plant) add to h2.

The paper's eq. 2 uses ``M(theta)`` (:func:`mass_matrix`) and ``h2(theta, theta_dot)``
(:func:`bias_torques`: Coriolis, centrifugal, gravity and friction torques). Torques are those
the motors must apply (link side), e.g. :func:`gravity_torques` holds the arm static.

The rigid-body algorithms are Pinocchio's (RNEA, CRBA with ``model.armature``, frame
Jacobians; compiled, about 1 us per call); the model is built once per :class:`ArmModel`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from repro.model.memo import Memo, params_key

#: A :class:`repro.model.params.Params` (read for ``arm``, ``gravity`` and ``controller``). Not
#: imported, not even for type checking: the parameters' own validation uses this module's
#: dynamics (the identification pulses' torques), so the dependency runs params -> puma only.
Params = Any

#: Number of joints.
N_JOINTS = 6

ArrayLike = np.ndarray | Sequence[float]

_ZERO6 = np.zeros(N_JOINTS)
_ZERO6.setflags(write=False)


def _frozen_array(x: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.array(x, dtype=float)  # a copy: the Pinocchio model below must not go stale
    if arr.shape != shape:
        raise ValueError(f"ArmModel.{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"ArmModel.{name}: must be finite")
    arr.setflags(write=False)
    return arr


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def link_side_motors(params: Params) -> dict[str, np.ndarray]:
    """The motors' published (motor-side) data at the link side, (6,) each: ``armature``
    Jm G^2 (kg m^2), ``viscous`` B G^2 (N m s/rad), ``coulomb`` the mean Coulomb level
    (Tc+ - Tc-)/2 |G| (N m) and ``zone`` friction_zone / |G| (rad/s)."""
    arm = params.arm
    g = np.abs(np.asarray(arm.gear_ratio, dtype=float))
    return {"armature": np.asarray(arm.motor_inertia) * g * g,
            "viscous": np.asarray(arm.motor_viscous) * g * g,
            "coulomb": 0.5 * (np.asarray(arm.motor_coulomb_positive)
                              - np.asarray(arm.motor_coulomb_negative)) * g,
            "zone": arm.friction_zone / g}


def regularised_coulomb(level: np.ndarray, zone: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Coulomb friction torque (N m) opposed by the motors at joint rate ``rate`` (rad/s):
    ``level * tanh(rate / zone)``, the smooth regularisation of ``level * sign(rate)`` of
    Makkar, Dixon, Sawyer & Hu (IEEE/ASME AIM 2005, their Coulomb term gamma_4 tanh(gamma_5 v)):
    slope level / zone at rest, 76 % of the level at the zone speed, 96 % at twice it. Smooth,
    unlike a linear zone whose kinks at +-zone cost a Runge-Kutta step its order (the plant
    implements the same law in Exudyn, :class:`repro.model.plant.ExudynPlant`)."""
    return level * np.tanh(rate / zone)


@dataclass(frozen=True)
class ArmModel:
    """Rigid-body and motor data of a 6-joint revolute arm in standard DH form (SI units).

    Arrays are copied and made read-only, so the Pinocchio model built from them stays valid.
    The motor terms are link side and default to none (a bare rigid-body arm).
    """

    dh_a: np.ndarray  #: (6,) m, link length a_i
    dh_d: np.ndarray  #: (6,) m, link offset d_i
    dh_alpha: np.ndarray  #: (6,) rad, link twist alpha_i
    mass: np.ndarray  #: (6,) kg
    com: np.ndarray  #: (6, 3) m, COM of link i in DH link frame i
    inertia: np.ndarray  #: (6, 3) kg m^2, principal inertia about the COM, link frame i axes
    g: float  #: m/s^2, gravity along world -z
    armature: np.ndarray = field(default_factory=lambda: np.zeros(6))  #: (6,) kg m^2, Jm G^2
    viscous: np.ndarray = field(default_factory=lambda: np.zeros(6))  #: (6,) N m s/rad, B G^2
    coulomb: np.ndarray = field(default_factory=lambda: np.zeros(6))  #: (6,) N m, Tc |G|
    friction_zone: np.ndarray = field(default_factory=lambda: np.ones(6))  #: (6,) rad/s
    coulomb_compensation: bool = False  #: add the regularised Coulomb torque to h2
    # Pinocchio model and workspace (derived, so excluded from eq/repr).
    _pin: Any = field(init=False, repr=False, compare=False)
    _data: Any = field(init=False, repr=False, compare=False)
    _link_frames: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name, shape in (("dh_a", (6,)), ("dh_d", (6,)), ("dh_alpha", (6,)), ("mass", (6,)),
                            ("com", (6, 3)), ("inertia", (6, 3)), ("armature", (6,)),
                            ("viscous", (6,)), ("coulomb", (6,)), ("friction_zone", (6,))):
            object.__setattr__(self, name, _frozen_array(getattr(self, name), shape, name))
        if not np.all(self.friction_zone > 0.0):
            raise ValueError("ArmModel.friction_zone: must be > 0")
        g = float(self.g)
        if not math.isfinite(g):
            raise ValueError("ArmModel.g: must be finite")
        object.__setattr__(self, "g", g)
        object.__setattr__(self, "coulomb_compensation", bool(self.coulomb_compensation))
        model = pin.Model()
        model.gravity = pin.Motion(np.array([0.0, 0.0, -g]), np.zeros(3))
        parent, placement = 0, pin.SE3.Identity()
        frames = []
        for i in range(N_JOINTS):
            # Pinocchio's joint i sits at the end of link i-1's constant DH part and turns
            # about its z: Rz(theta_i); link frame i follows after Tz(d_i) Tx(a_i) Rx(alpha_i).
            joint = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
            rot = _rot_x(float(self.dh_alpha[i]))
            offset = np.array([float(self.dh_a[i]), 0.0, float(self.dh_d[i])])
            model.appendBodyToJoint(joint, pin.Inertia(float(self.mass[i]),
                                                       offset + rot @ self.com[i],
                                                       rot @ np.diag(self.inertia[i]) @ rot.T),
                                    pin.SE3.Identity())
            placement = pin.SE3(rot, offset)
            frames.append(model.addFrame(pin.Frame(f"link{i + 1}", joint, placement,
                                                   pin.FrameType.OP_FRAME)))
            parent = joint
        model.armature = np.array(self.armature)
        object.__setattr__(self, "_pin", model)
        object.__setattr__(self, "_data", model.createData())
        object.__setattr__(self, "_link_frames", tuple(frames))

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # Pinocchio's model is rebuilt from the data rather than pickled.
        return (ArmModel, (self.dh_a, self.dh_d, self.dh_alpha, self.mass, self.com,
                           self.inertia, self.g, self.armature, self.viscous, self.coulomb,
                           self.friction_zone, self.coulomb_compensation))

    @classmethod
    def from_params(cls, params: Params, mass_scale: ArrayLike | None = None,
                    inertia_scale: ArrayLike | None = None,
                    armature_scale: ArrayLike | None = None,
                    viscous_scale: ArrayLike | None = None,
                    coulomb_compensation: bool = False) -> ArmModel:
        """Model from ``params.arm`` (links and motors, see :func:`link_side_motors`) and
        ``params.gravity``.

        The scales (6,) multiply the link masses, link inertias, armatures and viscous
        frictions (the controller's model mismatch); COMs and kinematics are left unchanged.
        Built once per thread for the same values (:data:`_MODELS`): the model is immutable
        and every function here copies what it reads from Pinocchio's workspace.
        """
        scales = [None if x is None else np.asarray(x, dtype=float).tolist()
                  for x in (mass_scale, inertia_scale, armature_scale, viscous_scale)]
        key = (cls, params_key(params, "arm", "gravity"), repr(scales),
               bool(coulomb_compensation))
        return _MODELS.get(key, lambda: cls._from_params(params, mass_scale, inertia_scale,
                                                         armature_scale, viscous_scale,
                                                         coulomb_compensation))

    @classmethod
    def _from_params(cls, params: Params, mass_scale: ArrayLike | None,
                     inertia_scale: ArrayLike | None, armature_scale: ArrayLike | None,
                     viscous_scale: ArrayLike | None, coulomb_compensation: bool) -> ArmModel:
        arm = params.arm
        motors = link_side_motors(params)
        mass = np.array(arm.mass, dtype=float)
        inertia = np.array(arm.inertia, dtype=float)
        armature, viscous = motors["armature"], motors["viscous"]
        if mass_scale is not None:
            mass = mass * _frozen_array(mass_scale, (6,), "mass_scale")
        if inertia_scale is not None:
            inertia = inertia * _frozen_array(inertia_scale, (6,), "inertia_scale")[:, None]
        if armature_scale is not None:
            armature = armature * _frozen_array(armature_scale, (6,), "armature_scale")
        if viscous_scale is not None:
            viscous = viscous * _frozen_array(viscous_scale, (6,), "viscous_scale")
        return cls(dh_a=arm.dh_a, dh_d=arm.dh_d, dh_alpha=arm.dh_alpha, mass=mass,
                   com=arm.com, inertia=inertia, g=params.gravity.g, armature=armature,
                   viscous=viscous, coulomb=motors["coulomb"], friction_zone=motors["zone"],
                   coulomb_compensation=coulomb_compensation)

    @classmethod
    def controller_model(cls, params: Params) -> ArmModel:
        """The controller's (mismatched) model: ``params.controller.model_*_scale`` applied,
        Coulomb compensation as ``params.controller.coulomb_compensation`` says."""
        c = params.controller
        return cls.from_params(params, mass_scale=c.model_mass_scale,
                               inertia_scale=c.model_inertia_scale,
                               armature_scale=c.model_armature_scale,
                               viscous_scale=c.model_viscous_scale,
                               coulomb_compensation=c.coulomb_compensation == "on")


#: Arm models by the values they are built from (``arm``, ``gravity``, the scales).
_MODELS = Memo("puma.arm_models", size=16)


def _as6(x: ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"{name}: expected shape (6,), got {arr.shape}")
    return arr


# ---------------------------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------------------------

def link_transforms(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(7, 4, 4) homogeneous poses: ``[0]`` = identity (base), ``[i]`` = link frame i in base.

    Translations in m; ``q`` in rad.
    """
    m, d = model._pin, model._data
    pin.framesForwardKinematics(m, d, _as6(q, "q"))
    out = np.empty((N_JOINTS + 1, 4, 4))
    out[0] = np.eye(4)
    for i, frame in enumerate(model._link_frames):
        out[i + 1] = d.oMf[frame].homogeneous
    return out


def forward_kinematics(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(4, 4) pose of link frame 6 (end effector, no tool) in the base frame; m, ``q`` in rad."""
    return link_transforms(model, q)[-1]


def end_effector_position(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(3,) origin of link frame 6 in the base frame, m."""
    return link_transforms(model, q)[-1, :3, 3].copy()


def end_effector_positions(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(N, 3) origins of link frame 6 in the base frame (m) of joint angles ``q`` (N, 6) rad:
    :func:`end_effector_position` row by row, the end frame's placement alone (the same
    products, without the other frames)."""
    m, d = model._pin, model._data
    rows = np.asarray(q, dtype=float).reshape(-1, N_JOINTS)
    frame = model._link_frames[-1]
    out = np.empty((len(rows), 3))
    for i, qi in enumerate(rows):
        pin.forwardKinematics(m, d, qi)
        out[i] = pin.updateFramePlacement(m, d, frame).translation
    return out


def jacobian(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(6, 6) geometric Jacobian of the end-effector origin in the base frame.

    Rows ``[v; w]``: linear velocity (m/s) and angular velocity (rad/s) per unit joint rate.
    """
    return np.array(pin.computeFrameJacobian(model._pin, model._data, _as6(q, "q"),
                                             model._link_frames[-1],
                                             pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))


# ---------------------------------------------------------------------------------------------
# Dynamics
# ---------------------------------------------------------------------------------------------

def friction_torques(model: ArmModel, qd: ArrayLike) -> np.ndarray:
    """(6,) friction torques the motors must overcome at joint rates ``qd`` (rad/s), N m:
    viscous ``B G^2 qd`` plus, with ``coulomb_compensation``, the regularised Coulomb level."""
    rate = _as6(qd, "qd")
    tau = model.viscous * rate
    if model.coulomb_compensation:
        tau = tau + regularised_coulomb(model.coulomb, model.friction_zone, rate)
    return tau


def inverse_dynamics(model: ArmModel, q: np.ndarray, qd: np.ndarray,
                     qdd: np.ndarray) -> np.ndarray:
    """:func:`rnea` without the argument checks, for the controller's per-sample call: ``q``,
    ``qd``, ``qdd`` must be float arrays of shape (6,)."""
    tau = pin.rnea(model._pin, model._data, q, qd, qdd)
    tau += model.viscous * qd  # rnea's array is ours to add into
    if model.coulomb_compensation:
        tau += regularised_coulomb(model.coulomb, model.friction_zone, qd)
    return tau


def inverse_dynamics_function(model: ArmModel
                              ) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """:func:`inverse_dynamics` as a function of (q, qd, qdd) alone (float arrays (6,), rad,
    rad/s, rad/s^2 -> N m) with the same numbers to the bit: the model's lookups done once and
    the viscous term formed in a scratch array of its own, for the rigid loop's per-sample call
    (:meth:`repro.control.computed_torque.ComputedTorque.reference_torque`; one function per
    run: not to be shared between threads). The torque returned is a fresh array each call."""
    rnea_, pin_model, data = pin.rnea, model._pin, model._data
    viscous, coulomb = model.viscous, model.coulomb_compensation
    multiply, add = np.multiply, np.add
    scratch = np.empty(N_JOINTS)

    def inverse_dynamics_(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        tau = rnea_(pin_model, data, q, qd, qdd)
        add(tau, multiply(viscous, qd, scratch), tau)  # tau += viscous * qd
        if coulomb:
            tau += regularised_coulomb(model.coulomb, model.friction_zone, qd)
        return tau

    return inverse_dynamics_


def rnea(model: ArmModel, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> np.ndarray:
    """(6,) joint torques, N m: ``M(q) qdd + h2(q, qd)`` (gravity, armature and friction
    included).

    ``q`` rad, ``qd`` rad/s, ``qdd`` rad/s^2. Inverse dynamics by Pinocchio's recursive
    Newton-Euler (which adds ``armature * qdd``) plus :func:`friction_torques`.
    """
    rate = _as6(qd, "qd")
    tau = pin.rnea(model._pin, model._data, _as6(q, "q"), rate, _as6(qdd, "qdd"))
    return tau + friction_torques(model, rate)


def bias_torques(model: ArmModel, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
    """(6,) ``h2(q, qd)``, N m: Coriolis, centrifugal, gravity and friction torques (= rnea
    with qdd = 0)."""
    return rnea(model, q, qd, _ZERO6)


def gravity_torques(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(6,) torques holding the arm static at ``q`` (rad), N m (= rnea with qd = qdd = 0)."""
    return rnea(model, q, _ZERO6, _ZERO6)


def mass_matrix(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(6, 6) joint-space inertia ``M(q)``, kg m^2, armature included (symmetric positive
    definite); ``q`` rad. Pinocchio's composite rigid body algorithm."""
    mm = np.array(pin.crba(model._pin, model._data, _as6(q, "q")))
    return np.triu(mm) + np.triu(mm, 1).T  # CRBA fills the upper triangle


# ---------------------------------------------------------------------------------------------
# Inverse kinematics in the arm's vertical plane (trajectory T2, paper section V)
# ---------------------------------------------------------------------------------------------

def _check_planar_structure(model: ArmModel) -> None:
    """The closed form below holds for the PUMA 560's DH structure only: twists (pi/2, 0,
    -pi/2, pi/2, -pi/2, 0), a_1 = d_2 = 0 and a spherical wrist at the end-effector origin
    (a_4 = a_5 = a_6 = d_5 = d_6 = 0), so that the origin does not depend on theta_4..6."""
    want = np.array([math.pi / 2, 0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0])
    if (np.max(np.abs(model.dh_alpha - want)) > 1e-12 or model.dh_a[0] != 0.0
            or model.dh_d[1] != 0.0 or np.any(model.dh_a[3:] != 0.0)
            or np.any(model.dh_d[4:] != 0.0)):
        raise ValueError("inverse_kinematics_xz: the model is not of the PUMA 560's structure "
                         "(twists pi/2, 0, -pi/2, pi/2, -pi/2, 0; a1 = d2 = 0; spherical wrist)")


def _forearm(model: ArmModel) -> tuple[float, float, float]:
    """Upper-arm length a_2, forearm length L = |(a_3, d_4)| from elbow axis to wrist centre, and
    the forearm's angle phi = atan2(d_4, a_3) from the direction theta_2 + theta_3 (m, m, rad)."""
    a2, a3, d4 = float(model.dh_a[1]), float(model.dh_a[2]), float(model.dh_d[3])
    return a2, math.hypot(a3, d4), math.atan2(d4, a3)


def planar_position(model: ArmModel, theta2: ArrayLike, theta3: ArrayLike
                    ) -> tuple[np.ndarray, np.ndarray]:
    """End-effector origin (x, z) in m in the arm's vertical plane: with theta_1 = 0 the base
    frame's x and z (then y = -d_3), for any theta_4..6. Vectorised over arrays of angles (rad).

    x = a2 c2 + L cos(theta2 + theta3 + phi),  z = d1 + a2 s2 + L sin(theta2 + theta3 + phi).
    """
    _check_planar_structure(model)
    a2, length, phi = _forearm(model)
    t2 = np.asarray(theta2, dtype=float)
    t23 = t2 + np.asarray(theta3, dtype=float) + phi
    return (a2 * np.cos(t2) + length * np.cos(t23),
            float(model.dh_d[0]) + a2 * np.sin(t2) + length * np.sin(t23))


def inverse_kinematics_xz(model: ArmModel, x: ArrayLike, z: ArrayLike, elbow: float = 1.0,
                          check: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """theta_2, theta_3 (rad) that put the end-effector origin at (x, z) (m) of the arm's
    vertical plane (the base frame's x-z plane when theta_1 = 0), analytically.

    A two-link problem: the upper arm a_2 and the forearm L = |(a_3, d_4)| at the fixed angle
    phi = atan2(d_4, a_3). ``elbow`` = +1 takes sin(theta_3 + phi) >= 0 (the PUMA's "elbow up",
    which contains the zero pose), -1 the other branch. Vectorised; raises ``ValueError`` for a
    point out of reach. Angles are returned in (-pi, pi] before any joint-limit check.
    ``check=False`` skips the test of the model's structure (a caller that evaluates one model
    at every sample tests it once).
    """
    if check:
        _check_planar_structure(model)
    if elbow not in (1.0, -1.0):
        raise ValueError(f"inverse_kinematics_xz: elbow must be +1 or -1, got {elbow!r}")
    a2, length, phi = _forearm(model)
    rx = np.asarray(x, dtype=float)
    rz = np.asarray(z, dtype=float) - float(model.dh_d[0])
    r2 = rx * rx + rz * rz
    cos_e = (r2 - a2 * a2 - length * length) / (2.0 * a2 * length)
    if np.any(np.abs(cos_e) > 1.0 + 1e-12) or not np.all(np.isfinite(cos_e)):
        raise ValueError("inverse_kinematics_xz: point out of reach (distance from the shoulder "
                         f"outside [{abs(a2 - length):.4f}, {a2 + length:.4f}] m)")
    cos_e = np.clip(cos_e, -1.0, 1.0)
    sin_e = elbow * np.sqrt(1.0 - cos_e * cos_e)
    elbow_angle = np.arctan2(sin_e, cos_e)  # theta_3 + phi
    theta2 = np.arctan2(rz, rx) - np.arctan2(length * sin_e, a2 + length * cos_e)
    theta3 = elbow_angle - phi
    # wrap into (-pi, pi]
    theta2 = np.pi - np.mod(np.pi - theta2, 2.0 * np.pi)
    theta3 = np.pi - np.mod(np.pi - theta3, 2.0 * np.pi)
    return theta2, theta3


def inverse_kinematics_xz_rates(model: ArmModel, theta2: ArrayLike, theta3: ArrayLike,
                                xz_dot: ArrayLike, xz_ddot: ArrayLike, check: bool = True
                                ) -> tuple[np.ndarray, np.ndarray]:
    """Joint rates (rad/s) and accelerations (rad/s^2) of joints 2 and 3, shape (..., 2), that
    give the planar end-effector velocity ``xz_dot`` (m/s) and acceleration ``xz_ddot``
    (m/s^2), shape (..., 2), at the angles theta_2, theta_3 (rad).

    theta_dot = J^-1 p_dot and theta_ddot = J^-1 (p_ddot - J_dot theta_dot) with the planar
    Jacobian J of :func:`planar_position`; singular where sin(theta_3 + phi) = 0 (arm stretched
    or folded), reported as ``ValueError``; ``check`` as for :func:`inverse_kinematics_xz`.
    """
    if check:
        _check_planar_structure(model)
    a2, length, phi = _forearm(model)
    t2 = np.asarray(theta2, dtype=float)
    t23 = t2 + np.asarray(theta3, dtype=float) + phi
    pd = np.asarray(xz_dot, dtype=float)
    pdd = np.asarray(xz_ddot, dtype=float)
    s2, c2, s23, c23 = np.sin(t2), np.cos(t2), np.sin(t23), np.cos(t23)
    # J = [[-a2 s2 - L s23, -L s23], [a2 c2 + L c23, L c23]]; det = a2 L sin(theta3 + phi)
    j11, j12 = -a2 * s2 - length * s23, -length * s23
    j21, j22 = a2 * c2 + length * c23, length * c23
    det = j11 * j22 - j12 * j21
    if np.any(np.abs(det) < 1e-9 * a2 * length):
        raise ValueError("inverse_kinematics_xz_rates: singular arm pose (sin(theta3 + phi) = 0)")

    def solve(b0: np.ndarray, b1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (j22 * b0 - j12 * b1) / det, (-j21 * b0 + j11 * b1) / det

    w2, w3 = solve(pd[..., 0], pd[..., 1])
    w23 = w2 + w3
    # J_dot theta_dot: the centripetal terms -a2 w2^2 e(theta2) - L w23^2 e(theta23 + phi)
    b0 = pdd[..., 0] + a2 * w2 * w2 * c2 + length * w23 * w23 * c23
    b1 = pdd[..., 1] + a2 * w2 * w2 * s2 + length * w23 * w23 * s23
    a2dd, a3dd = solve(b0, b1)
    return np.stack([w2, w3], axis=-1), np.stack([a2dd, a3dd], axis=-1)
