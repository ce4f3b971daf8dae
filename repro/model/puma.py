"""Controller-side PUMA 560 model on a fixed base (numpy and plain Python, no Exudyn).

Standard Denavit-Hartenberg convention (Corke): the pose of link frame i is
``T_i = T_{i-1} Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; joint i turns about z_{i-1}. Link
data (COM, principal inertia about the COM) are given in link frame i, as in the Robotics
Toolbox's ``DHRobot``. Gravity acts along world -z; the base frame is the world frame.

The paper's eq. 2 uses ``M(theta)`` (:func:`mass_matrix`) and ``h2(theta, theta_dot)``
(:func:`bias_torques`: Coriolis, centrifugal and gravity torques). Torques are those the motors
must apply, e.g. :func:`gravity_torques` holds the arm static.

:func:`rnea` runs once per controller sample, so it and :func:`mass_matrix` work on plain
Python floats with per-link constants precomputed at model construction: for 3-vectors this is
several times faster than numpy, whose per-call overhead dominates at this size.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from repro.model.params import Params

#: Number of joints.
N_JOINTS = 6

_cos = math.cos
_sin = math.sin

ArrayLike = np.ndarray | Sequence[float]


def _frozen_array(x: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.array(x, dtype=float)  # a copy: the caches below must not go stale
    if arr.shape != shape:
        raise ValueError(f"ArmModel.{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"ArmModel.{name}: must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class ArmModel:
    """Rigid-body data of a 6-joint revolute arm in standard DH form (SI units).

    Arrays are copied and made read-only, so the precomputed per-link constants stay valid.
    """

    dh_a: np.ndarray  #: (6,) m, link length a_i
    dh_d: np.ndarray  #: (6,) m, link offset d_i
    dh_alpha: np.ndarray  #: (6,) rad, link twist alpha_i
    mass: np.ndarray  #: (6,) kg
    com: np.ndarray  #: (6, 3) m, COM of link i in DH link frame i
    inertia: np.ndarray  #: (6, 3) kg m^2, principal inertia about the COM, link frame i axes
    g: float  #: m/s^2, gravity along world -z
    # Per-link constants for the plain-float kernels (derived, so excluded from eq/repr).
    _links: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name, shape in (("dh_a", (6,)), ("dh_d", (6,)), ("dh_alpha", (6,)), ("mass", (6,)),
                            ("com", (6, 3)), ("inertia", (6, 3))):
            object.__setattr__(self, name, _frozen_array(getattr(self, name), shape, name))
        g = float(self.g)
        if not math.isfinite(g):
            raise ValueError("ArmModel.g: must be finite")
        object.__setattr__(self, "g", g)
        links = []
        for i in range(N_JOINTS):
            alpha = float(self.dh_alpha[i])
            ca, sa = _cos(alpha), _sin(alpha)
            a, d = float(self.dh_a[i]), float(self.dh_d[i])
            rx, ry, rz = (float(v) for v in self.com[i])
            ixx, iyy, izz = (float(v) for v in self.inertia[i])
            # (px, py, pz) = origin of frame i relative to origin i-1, in frame i axes: constant
            # for revolute joints, as is z_{i-1} in frame i = (0, sin alpha, cos alpha).
            links.append((ca, sa, a, d, a, d * sa, d * ca, rx, ry, rz, float(self.mass[i]),
                          ixx, iyy, izz))
        object.__setattr__(self, "_links", tuple(links))

    @classmethod
    def from_params(cls, params: Params, mass_scale: ArrayLike | None = None,
                    inertia_scale: ArrayLike | None = None) -> ArmModel:
        """Model from ``params.arm`` and ``params.gravity``.

        ``mass_scale`` and ``inertia_scale`` (6,) multiply the link masses and inertias (the
        controller's model mismatch); COMs and kinematics are left unchanged.
        """
        arm = params.arm
        mass = np.array(arm.mass, dtype=float)
        inertia = np.array(arm.inertia, dtype=float)
        if mass_scale is not None:
            mass = mass * _frozen_array(mass_scale, (6,), "mass_scale")
        if inertia_scale is not None:
            inertia = inertia * _frozen_array(inertia_scale, (6,), "inertia_scale")[:, None]
        return cls(dh_a=arm.dh_a, dh_d=arm.dh_d, dh_alpha=arm.dh_alpha, mass=mass,
                   com=arm.com, inertia=inertia, g=params.gravity.g)

    @classmethod
    def controller_model(cls, params: Params) -> ArmModel:
        """The controller's (mismatched) model: ``params.controller.model_*_scale`` applied."""
        return cls.from_params(params, mass_scale=params.controller.model_mass_scale,
                               inertia_scale=params.controller.model_inertia_scale)


def _as6(x: ArrayLike, name: str) -> list[float]:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"{name}: expected shape (6,), got {arr.shape}")
    return arr.tolist()


# ---------------------------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------------------------

def link_transforms(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(7, 4, 4) homogeneous poses: ``[0]`` = identity (base), ``[i]`` = link frame i in base.

    Translations in m; ``q`` in rad.
    """
    qs = _as6(q, "q")
    out = np.zeros((N_JOINTS + 1, 4, 4))
    out[:, 3, 3] = 1.0
    out[0, :3, :3] = np.eye(3)
    t = np.eye(4)
    for i, (ca, sa, a, d, *_rest) in enumerate(model._links):
        c, s = _cos(qs[i]), _sin(qs[i])
        # Rz(theta) Tz(d) Tx(a) Rx(alpha) as one matrix
        step = np.array([[c, -s * ca, s * sa, a * c],
                         [s, c * ca, -c * sa, a * s],
                         [0.0, sa, ca, d],
                         [0.0, 0.0, 0.0, 1.0]])
        t = t @ step
        out[i + 1] = t
    return out


def forward_kinematics(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(4, 4) pose of link frame 6 (end effector, no tool) in the base frame; m, ``q`` in rad."""
    return link_transforms(model, q)[-1]


def end_effector_position(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(3,) origin of link frame 6 in the base frame, m."""
    return link_transforms(model, q)[-1, :3, 3].copy()


def jacobian(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(6, 6) geometric Jacobian of the end-effector origin in the base frame.

    Rows ``[v; w]``: linear velocity (m/s) and angular velocity (rad/s) per unit joint rate.
    """
    t = link_transforms(model, q)
    z = t[:-1, :3, 2]  # joint i+1 turns about z_i
    o = t[:-1, :3, 3]
    j = np.empty((6, N_JOINTS))
    j[:3] = np.cross(z, t[-1, :3, 3] - o).T
    j[3:] = z.T
    return j


# ---------------------------------------------------------------------------------------------
# Dynamics
# ---------------------------------------------------------------------------------------------

def _rnea(links: tuple[tuple[float, ...], ...], g: float, q: list[float], qd: list[float],
          qdd: list[float]) -> list[float]:
    """Recursive Newton-Euler in link-frame coordinates (standard DH, revolute joints).

    Forward pass: angular velocity w, angular acceleration b and origin acceleration a of each
    link in its own frame; the base accelerates upwards at g so gravity needs no separate term.
    Backward pass: force f and moment n (about origin i-1, on the joint axis) that link i-1
    exerts on link i. Everything is unrolled into scalars: far faster than numpy 3-vectors.
    """
    wx = wy = wz = 0.0
    bx = by = bz = 0.0
    ax = ay = 0.0
    az = g
    fwd = []
    for (ca, sa, _a, _d, px, py, pz, rx, ry, rz, m, ixx, iyy, izz), qi, vi, ai in zip(
            links, q, qd, qdd, strict=True):
        c = _cos(qi)
        s = _sin(qi)
        # Previous link's w into frame i: (Rz(q) Rx(alpha))^T w = Rx^T (Rz^T w)
        t = c * wx + s * wy
        u = c * wy - s * wx
        wx0 = t
        wy0 = ca * u + sa * wz
        wz0 = ca * wz - sa * u
        # b_i = R^T b_{i-1} + z qdd + (R^T w_{i-1}) x z qd, with z = (0, sa, ca) in frame i
        t = c * bx + s * by
        u = c * by - s * bx
        bx = t + (wy0 * ca - wz0 * sa) * vi
        t = ca * u + sa * bz + sa * ai - wx0 * ca * vi
        bz = ca * bz - sa * u + ca * ai + wx0 * sa * vi
        by = t
        wx = wx0
        wy = wy0 + sa * vi
        wz = wz0 + ca * vi
        # a_i = R^T a_{i-1} + b x p + w x (w x p)
        t = c * ax + s * ay
        u = c * ay - s * ax
        ax0 = t
        ay0 = ca * u + sa * az
        az0 = ca * az - sa * u
        cx = wy * pz - wz * py
        cy = wz * px - wx * pz
        cz = wx * py - wy * px
        ax = ax0 + by * pz - bz * py + wy * cz - wz * cy
        ay = ay0 + bz * px - bx * pz + wz * cx - wx * cz
        az = az0 + bx * py - by * px + wx * cy - wy * cx
        # COM acceleration a + b x r + w x (w x r) times m; Euler N = I b + w x (I w)
        cx = wy * rz - wz * ry
        cy = wz * rx - wx * rz
        cz = wx * ry - wy * rx
        lx = ixx * wx
        ly = iyy * wy
        lz = izz * wz
        fwd.append((c, s, ca, sa, px, py, pz, rx, ry, rz,
                    m * (ax + by * rz - bz * ry + wy * cz - wz * cy),
                    m * (ay + bz * rx - bx * rz + wz * cx - wx * cz),
                    m * (az + bx * ry - by * rx + wx * cy - wy * cx),
                    ixx * bx + wy * lz - wz * ly,
                    iyy * by + wz * lx - wx * lz,
                    izz * bz + wx * ly - wy * lx))
    fx = fy = fz = nx = ny = nz = 0.0
    # rotation from frame i+1 into frame i; identity for the tip, where f = n = 0 anyway
    c1, s1, ca1, sa1 = 1.0, 0.0, 1.0, 0.0
    tau = [0.0] * N_JOINTS
    for i in range(N_JOINTS - 1, -1, -1):
        c, s, ca, sa, px, py, pz, rx, ry, rz, gx, gy, gz, mx, my, mz = fwd[i]
        # f, n of link i+1 into frame i: Rz(q_{i+1}) Rx(alpha_{i+1}) v
        y = ca1 * fy - sa1 * fz
        fz = sa1 * fy + ca1 * fz
        fx, fy = c1 * fx - s1 * y, s1 * fx + c1 * y
        y = ca1 * ny - sa1 * nz
        nz = sa1 * ny + ca1 * nz
        nx, ny = c1 * nx - s1 * y, s1 * nx + c1 * y
        # f_i = F_i + f_{i+1};  n_i = N_i + n_{i+1} + p x f_i + r x F_i
        fx += gx
        fy += gy
        fz += gz
        nx += mx + py * fz - pz * fy + ry * gz - rz * gy
        ny += my + pz * fx - px * fz + rz * gx - rx * gz
        nz += mz + px * fy - py * fx + rx * gy - ry * gx
        tau[i] = sa * ny + ca * nz  # n . z_{i-1}
        c1, s1, ca1, sa1 = c, s, ca, sa
    return tau


def rnea(model: ArmModel, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> np.ndarray:
    """(6,) joint torques, N m: ``M(q) qdd + h2(q, qd)`` (gravity included).

    ``q`` rad, ``qd`` rad/s, ``qdd`` rad/s^2. Inverse dynamics by recursive Newton-Euler.
    """
    return np.array(_rnea(model._links, model.g, _as6(q, "q"), _as6(qd, "qd"),
                          _as6(qdd, "qdd")))


def bias_torques(model: ArmModel, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
    """(6,) ``h2(q, qd)``, N m: Coriolis, centrifugal and gravity torques (= rnea with qdd=0)."""
    return np.array(_rnea(model._links, model.g, _as6(q, "q"), _as6(qd, "qd"), [0.0] * 6))


def gravity_torques(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(6,) torques holding the arm static at ``q`` (rad), N m (= rnea with qd = qdd = 0)."""
    zero = [0.0] * 6
    return np.array(_rnea(model._links, model.g, _as6(q, "q"), zero, zero))


def _mass_matrix(links: tuple[tuple[float, ...], ...], q: list[float]) -> list[list[float]]:
    """Composite-rigid-body algorithm with base-frame quantities (plain floats).

    Joint j's unit motion is the twist S_j = (z, o x z) (axis z through o, velocity of the
    point at the base origin); the composite of links j..5 is kept as mass m, first moment h
    and inertia J about the base origin, so no division by a (possibly zero) mass is needed.
    Then M_ij = S_i . (I_j^c S_j) for i <= j.
    """
    # Forward kinematics: columns X, Y, Z of R_i and origin o_i, joint axes S_j.
    x0, x1, x2 = 1.0, 0.0, 0.0
    y0, y1, y2 = 0.0, 1.0, 0.0
    z0, z1, z2 = 0.0, 0.0, 1.0
    o0 = o1 = o2 = 0.0
    axes = []
    bodies = []
    for (ca, sa, a, d, _px, _py, _pz, rx, ry, rz, m, ixx, iyy, izz), qi in zip(links, q,
                                                                               strict=True):
        # S of this joint: axis z_{i-1} through o_{i-1}
        axes.append((z0, z1, z2, o1 * z2 - o2 * z1, o2 * z0 - o0 * z2, o0 * z1 - o1 * z0))
        c = _cos(qi)
        s = _sin(qi)
        # R_i = R_{i-1} Rz(q) Rx(alpha), by columns; u = -s X + c Y
        u0 = c * y0 - s * x0
        u1 = c * y1 - s * x1
        u2 = c * y2 - s * x2
        x0 = c * x0 + s * y0
        x1 = c * x1 + s * y1
        x2 = c * x2 + s * y2
        y0 = ca * u0 + sa * z0
        y1 = ca * u1 + sa * z1
        y2 = ca * u2 + sa * z2
        o0 += a * x0 + d * z0
        o1 += a * x1 + d * z1
        o2 += a * x2 + d * z2
        z0, z1, z2 = ca * z0 - sa * u0, ca * z1 - sa * u1, ca * z2 - sa * u2
        # COM and first moment; inertia about the base origin = R I R^T + m (|c|^2 E - c c^T)
        k0 = o0 + rx * x0 + ry * y0 + rz * z0
        k1 = o1 + rx * x1 + ry * y1 + rz * z1
        k2 = o2 + rx * x2 + ry * y2 + rz * z2
        h0 = m * k0
        h1 = m * k1
        h2 = m * k2
        j00 = ixx * x0 * x0 + iyy * y0 * y0 + izz * z0 * z0 + h1 * k1 + h2 * k2
        j11 = ixx * x1 * x1 + iyy * y1 * y1 + izz * z1 * z1 + h0 * k0 + h2 * k2
        j22 = ixx * x2 * x2 + iyy * y2 * y2 + izz * z2 * z2 + h0 * k0 + h1 * k1
        j01 = ixx * x0 * x1 + iyy * y0 * y1 + izz * z0 * z1 - h0 * k1
        j02 = ixx * x0 * x2 + iyy * y0 * y2 + izz * z0 * z2 - h0 * k2
        j12 = ixx * x1 * x2 + iyy * y1 * y2 + izz * z1 * z2 - h1 * k2
        bodies.append((m, h0, h1, h2, j00, j11, j22, j01, j02, j12))
    mm = [[0.0] * N_JOINTS for _ in range(N_JOINTS)]
    cm = ch0 = ch1 = ch2 = cj00 = cj11 = cj22 = cj01 = cj02 = cj12 = 0.0
    for j in range(N_JOINTS - 1, -1, -1):
        m, h0, h1, h2, j00, j11, j22, j01, j02, j12 = bodies[j]
        cm += m
        ch0 += h0
        ch1 += h1
        ch2 += h2
        cj00 += j00
        cj11 += j11
        cj22 += j22
        cj01 += j01
        cj02 += j02
        cj12 += j12
        w0, w1, w2, v0, v1, v2 = axes[j]
        # spatial momentum of the composite moving with S_j: p = m v + w x h, L = J w + h x v
        p0 = cm * v0 + w1 * ch2 - w2 * ch1
        p1 = cm * v1 + w2 * ch0 - w0 * ch2
        p2 = cm * v2 + w0 * ch1 - w1 * ch0
        l0 = cj00 * w0 + cj01 * w1 + cj02 * w2 + ch1 * v2 - ch2 * v1
        l1 = cj01 * w0 + cj11 * w1 + cj12 * w2 + ch2 * v0 - ch0 * v2
        l2 = cj02 * w0 + cj12 * w1 + cj22 * w2 + ch0 * v1 - ch1 * v0
        row = mm[j]
        for i in range(j + 1):
            a0, a1, a2, b0, b1, b2 = axes[i]
            val = a0 * l0 + a1 * l1 + a2 * l2 + b0 * p0 + b1 * p1 + b2 * p2
            mm[i][j] = val
            row[i] = val
    return mm


def mass_matrix(model: ArmModel, q: ArrayLike) -> np.ndarray:
    """(6, 6) joint-space inertia ``M(q)``, kg m^2 (symmetric positive definite); ``q`` rad."""
    return np.array(_mass_matrix(model._links, _as6(q, "q")))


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


def inverse_kinematics_xz(model: ArmModel, x: ArrayLike, z: ArrayLike, elbow: float = 1.0
                          ) -> tuple[np.ndarray, np.ndarray]:
    """theta_2, theta_3 (rad) that put the end-effector origin at (x, z) (m) of the arm's
    vertical plane (the base frame's x-z plane when theta_1 = 0), analytically.

    A two-link problem: the upper arm a_2 and the forearm L = |(a_3, d_4)| at the fixed angle
    phi = atan2(d_4, a_3). ``elbow`` = +1 takes sin(theta_3 + phi) >= 0 (the PUMA's "elbow up",
    which contains the zero pose), -1 the other branch. Vectorised; raises ``ValueError`` for a
    point out of reach. Angles are returned in (-pi, pi] before any joint-limit check.
    """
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
                                xz_dot: ArrayLike, xz_ddot: ArrayLike
                                ) -> tuple[np.ndarray, np.ndarray]:
    """Joint rates (rad/s) and accelerations (rad/s^2) of joints 2 and 3, shape (..., 2), that
    give the planar end-effector velocity ``xz_dot`` (m/s) and acceleration ``xz_ddot``
    (m/s^2), shape (..., 2), at the angles theta_2, theta_3 (rad).

    theta_dot = J^-1 p_dot and theta_ddot = J^-1 (p_ddot - J_dot theta_dot) with the planar
    Jacobian J of :func:`planar_position`; singular where sin(theta_3 + phi) = 0 (arm stretched
    or folded), reported as ``ValueError``.
    """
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
