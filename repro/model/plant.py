"""The plant of eq. 1: a PUMA 560 on a spring-supported platform, simulated with Exudyn.

The system is one Exudyn ``ObjectKinematicTree`` in minimal coordinates
``q = [gamma, alpha, beta, theta_1 .. theta_6]`` (m, rad): a vertical prismatic joint gamma and
two revolute joints alpha, beta with zero link lengths (paper section II, Fig. 3), each with a
linear spring and light damping, the platform (with the arm's pedestal) on the third base link,
then the six PUMA 560 joints in standard DH.

Frames follow section IV.A: the platform frame {3} is oriented so that a point (Sx, 0, Sz) of
{3} is at eq. 6 in the world frame {0}. That is, alpha turns about world -y, beta about the
(turned) -x axis, and at rest {3}'s x axis is world y and its z axis world -x.

Exudyn stays behind this module: nothing else imports it. The module also holds a description
of the same tree (:class:`Tree`) whose kinematics, mass matrix and forces come from Pinocchio, an
implementation independent of Exudyn's, used for the static equilibrium, the damping
coefficients, the linearised natural frequencies, the energy and the tests.

Motors (link side, from ``params.arm``'s motor-side data, see
:func:`repro.model.puma.link_side_motors`):
the armature ``Jm G^2`` is a constant diagonal mass matrix on the tree's own coordinates (an
``ObjectGenericODE2`` on the tree's node); each arm joint's viscous ``B G^2`` and smoothly
regularised Coulomb friction ``Tc |G| tanh(rate / zone)`` is an
``ObjectConnectorCoordinateSpringDamper`` between ground and the joint's coordinate whose force
law is an Exudyn symbolic user function. All of it runs in Exudyn's C++, no Python callback.

A run advances one Exudyn solver sample by sample (``SolveSteps``): Python runs once per
sample, for the controllers, not once per integration step.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pinocchio as pin

from repro.model import tree_kernel
from repro.model.memo import Memo, params_key
from repro.model.params import Params
from repro.model.puma import link_side_motors, regularised_coulomb

#: Names of the plant's generalized coordinates, in order (units m, rad x 8).
COORDINATES = ("gamma", "alpha", "beta", "theta1", "theta2", "theta3", "theta4", "theta5",
               "theta6")
N_BASE = 3  # deflection coordinates gamma, alpha, beta
N_ARM = 6


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_ROT = {"x": rot_x, "y": rot_y, "z": rot_z}
_AXIS = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]),
         "z": np.array([0.0, 0.0, 1.0])}
# Turning joint alpha's frame by pi about z makes Exudyn's RevoluteY turn about world -y and the
# following RevoluteX about -x, as eq. 6 requires; the arm's first joint turns back by pi.
_FLIP = rot_z(math.pi).round(15)


_PIN_JOINTS = {"Pz": pin.JointModelPZ, "Rx": pin.JointModelRX, "Ry": pin.JointModelRY,
               "Rz": pin.JointModelRZ}


@dataclass(frozen=True)
class Tree:
    """Description of a serial kinematic tree in Exudyn's convention, with its rigid-body
    dynamics from Pinocchio (an implementation independent of Exudyn's).

    Joint i's frame is ``parent * Trans(offsets[i]) * rotations[i] * motion(q_i)``; link i's mass
    properties are given in joint i's frame. ``joints[i]`` is "P" or "R" plus the axis letter.
    The arm joints carry the motors' armature and friction at the link side.
    """

    joints: tuple[str, ...]
    rotations: np.ndarray   # (n,3,3) constant joint transformations
    offsets: np.ndarray     # (n,3) m, in the parent joint frame
    masses: np.ndarray      # (n,) kg
    coms: np.ndarray        # (n,3) m, in joint frame i
    inertias: np.ndarray    # (n,3,3) kg m^2 about the COM, joint frame i axes
    gravity: np.ndarray     # (3,) m/s^2, world
    stiffness: np.ndarray   # (n,) N/m or N m/rad, springs referenced to q = 0
    damping: np.ndarray     # (n,) N s/m or N m s/rad
    armature: np.ndarray | None = None  # (n,) kg or kg m^2 on M's diagonal (Jm G^2); None = 0
    viscous: np.ndarray | None = None   # (n,) N m s/rad, joint viscous friction (B G^2)
    coulomb: np.ndarray | None = None   # (n,) N m, joint Coulomb friction level (Tc |G|)
    friction_zone: np.ndarray | None = None  # (n,) rad/s, Coulomb regularisation zone
    _pin: Any = field(init=False, repr=False, compare=False)
    _data: Any = field(init=False, repr=False, compare=False)
    _placements: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.joints)
        for name, default in (("armature", 0.0), ("viscous", 0.0), ("coulomb", 0.0),
                              ("friction_zone", 1.0)):
            value = getattr(self, name)
            object.__setattr__(self, name, np.full(n, default) if value is None
                               else np.array(value, dtype=float))
        model = pin.Model()
        model.gravity = pin.Motion(np.asarray(self.gravity, dtype=float), np.zeros(3))
        for i, kind in enumerate(self.joints):
            joint = model.addJoint(i, _PIN_JOINTS[kind](),
                                   pin.SE3(np.asarray(self.rotations[i]),
                                           np.asarray(self.offsets[i])), f"q{i}")
            model.appendBodyToJoint(joint, pin.Inertia(float(self.masses[i]),
                                                       np.asarray(self.coms[i]),
                                                       np.asarray(self.inertias[i])),
                                    pin.SE3.Identity())
        model.armature = np.array(self.armature)
        object.__setattr__(self, "_pin", model)
        object.__setattr__(self, "_data", model.createData())
        # the joints' kinds and placements as the compiled forward kinematics reads them
        placements = [model.jointPlacements[i + 1] for i in range(n)]
        object.__setattr__(self, "_placements", (
            np.array([tree_kernel.KINDS[kind] for kind in self.joints], dtype=np.int64),
            np.ascontiguousarray([pl.rotation for pl in placements], dtype=float),
            np.ascontiguousarray([pl.translation for pl in placements], dtype=float)))

    @property
    def n(self) -> int:
        return len(self.joints)

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World rotation (n,3,3), origin (n,3) and joint axis (n,3) of every joint frame."""
        d = self._data
        pin.forwardKinematics(self._pin, d, np.asarray(q, dtype=float))
        rots = np.array([d.oMi[i + 1].rotation for i in range(self.n)])
        origins = np.array([d.oMi[i + 1].translation for i in range(self.n)])
        # a joint's own motion leaves its axis fixed in its frame
        axes = np.array([rots[i] @ _AXIS[j[1]] for i, j in enumerate(self.joints)])
        return rots, origins, axes

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) of eq. 1 with the motors' armature, (n,n): Pinocchio's CRBA."""
        m = np.array(pin.crba(self._pin, self._data, np.asarray(q, dtype=float)))
        return np.triu(m) + np.triu(m, 1).T

    def gravity_forces(self, q: np.ndarray) -> np.ndarray:
        """Generalized gravity force on the right-hand side of the EOM, (n,) N or N m."""
        return -np.array(pin.computeGeneralizedGravity(self._pin, self._data,
                                                       np.asarray(q, dtype=float)))

    def velocity_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis and centrifugal forces on the right-hand side, -C(q, qd) qd, (n,)."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        # nonLinearEffects = C qd + g with g = -gravity_forces
        return -self.gravity_forces(q) - np.array(pin.nonLinearEffects(self._pin, self._data,
                                                                       q, qd))

    def friction_forces(self, qd: np.ndarray) -> np.ndarray:
        """Joint friction on the right-hand side, (n,): viscous and regularised Coulomb
        (:func:`repro.model.puma.regularised_coulomb`, the law the Exudyn plant applies)."""
        qd = np.asarray(qd, dtype=float)
        return -self.viscous * qd - regularised_coulomb(self.coulomb, self.friction_zone, qd)

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravity plus spring energy (J); zero of gravity at z = 0."""
        q = np.asarray(q, dtype=float)
        grav = float(pin.computePotentialEnergy(self._pin, self._data, q))
        return grav + 0.5 * float(np.sum(self.stiffness * q * q))

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """1/2 qd' M(q) qd (J), the motors' rotors included."""
        qd = np.asarray(qd, dtype=float)
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def point_world(self, q: np.ndarray, link: int, local: np.ndarray) -> np.ndarray:
        """World position (m) of a point given in joint frame ``link``."""
        pin.forwardKinematics(self._pin, self._data, np.asarray(q, dtype=float))
        return np.array(self._data.oMi[link + 1].act(np.asarray(local, dtype=float)))

    def points_world(self, qs: np.ndarray, link: int, local: np.ndarray) -> np.ndarray:
        """World positions (N, 3) m of a point given in joint frame ``link`` at each row of
        ``qs`` (N, n): :meth:`point_world` for every row at once, compiled
        (:func:`repro.model.tree_kernel.points_world`: Pinocchio's arithmetic, its numbers to
        the bit)."""
        if not 0 <= link < self.n:
            raise IndexError(f"link {link} out of range for a tree of {self.n} joints")
        rows = np.ascontiguousarray(np.asarray(qs, dtype=float).reshape(-1, self.n))
        local = np.ascontiguousarray(np.asarray(local, dtype=float).reshape(3))
        kinds, rotations, translations = self._placements
        return tree_kernel.points_world(rows, kinds, rotations, translations, link, local)

    @property
    def total_mass(self) -> float:
        return float(np.sum(self.masses))


def _dh_link_in_joint_frame(a: float, d: float, alpha: float, com: np.ndarray,
                            inertia_diag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Standard DH link data (link frame i, at the end of Rz Tz Tx Rx) in the tree's joint frame
    i (right after Rz(theta_i)): COM and inertia tensor."""
    r = rot_x(alpha)
    return np.array([a, 0.0, d]) + r @ com, r @ np.diag(inertia_diag) @ r.T


def _composite(bodies: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray,
                                                                           np.ndarray]:
    """Mass, COM and inertia about the COM of rigid bodies given as (m, com, I_com)."""
    m = sum(b[0] for b in bodies)
    com = sum(b[0] * b[1] for b in bodies) / m
    inertia = np.zeros((3, 3))
    for mi, ci, ii in bodies:
        r = ci - com
        inertia += ii + mi * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return m, com, inertia


#: What a tree and a plant are built from: the groups :func:`build_tree` reads.
TREE_GROUPS = ("gravity", "platform", "arm")
#: ... and :class:`ExudynPlant` (its step, sampling rate and integrator).
PLANT_GROUPS = (*TREE_GROUPS, "simulation")
#: Trees by the values they are built from (the tree is immutable; its methods copy what they
#: read from Pinocchio's workspace).
_TREES = Memo("plant.trees", size=16)


def build_tree(params: Params, locked_arm: bool = False) -> Tree:
    """The plant's tree from the parameters: 9 joints, or 3 with the arm rigidly locked at
    ``params.arm.rest_pose`` (for the natural frequencies "with the arm at rest"). Built once
    per thread for the same values of :data:`TREE_GROUPS`."""
    return _TREES.get((params_key(params, *TREE_GROUPS), bool(locked_arm)),
                      lambda: _build_tree(params, locked_arm))


def _build_tree(params: Params, locked_arm: bool) -> Tree:
    pf, arm = params.platform, params.arm
    pedestal_com = arm.mount_offset + np.array([0.0, 0.0, arm.pedestal_com_height])
    # The platform link's frame is _FLIP-ed with respect to world axes at rest.
    platform_body = (pf.mass, _FLIP.T @ np.array([0.0, 0.0, pf.com_height]),
                     _FLIP.T @ np.diag(pf.inertia) @ _FLIP)
    pedestal_body = (arm.pedestal_mass, _FLIP.T @ pedestal_com,
                     _FLIP.T @ np.diag(arm.pedestal_inertia) @ _FLIP)

    joints = ["Pz", "Ry", "Rx"]
    rotations = [np.eye(3), _FLIP, np.eye(3)]
    offsets = [np.zeros(3)] * 3
    masses, coms, inertias = [0.0, 0.0], [np.zeros(3)] * 2, [np.zeros((3, 3))] * 2

    arm_links = []
    for i in range(N_ARM):
        c, inertia = _dh_link_in_joint_frame(arm.dh_a[i], arm.dh_d[i], arm.dh_alpha[i],
                                             arm.com[i], arm.inertia[i])
        arm_links.append((arm.mass[i], c, inertia))
    # joint i+1 sits at (a_i, 0, d_i) in joint frame i, turned by Rx(alpha_i)
    arm_rot = [_FLIP.T] + [rot_x(arm.dh_alpha[i]) for i in range(N_ARM - 1)]
    arm_off = [_FLIP.T @ arm.mount_offset] + [np.array([arm.dh_a[i], 0.0, arm.dh_d[i]])
                                              for i in range(N_ARM - 1)]

    if locked_arm:
        # Express every arm link in the platform link's frame at the rest pose and merge.
        full = build_tree(params)
        q = np.concatenate([np.zeros(N_BASE), arm.rest_pose])
        rots, origins, _ = full.frames(q)
        bodies = [platform_body, pedestal_body]
        for i in range(N_ARM):
            k = N_BASE + i
            # platform frame at q_base = 0 is _FLIP with origin 0
            r_rel = _FLIP.T @ rots[k]
            m_i, c_i, i_i = arm_links[i]
            bodies.append((m_i, _FLIP.T @ (origins[k] + rots[k] @ c_i), r_rel @ i_i @ r_rel.T))
        m, c, inertia = _composite(bodies)
        masses.append(m)
        coms.append(c)
        inertias.append(inertia)
    else:
        m, c, inertia = _composite([platform_body, pedestal_body])
        masses.append(m)
        coms.append(c)
        inertias.append(inertia)
        joints += ["Rz"] * N_ARM
        rotations += arm_rot
        offsets += arm_off
        for m_i, c_i, i_i in arm_links:
            masses.append(m_i)
            coms.append(c_i)
            inertias.append(i_i)

    n = len(joints)
    stiffness = np.zeros(n)
    stiffness[:N_BASE] = pf.stiffness
    # Motors at the link side on the arm joints; a locked arm's rotors turn with their links
    # (their own Jm, 2e-4 kg m^2, is negligible and their mass is in the links').
    motor = {key: np.zeros(n) for key in ("armature", "viscous", "coulomb")}
    zone = np.ones(n)
    if not locked_arm:
        link_side = link_side_motors(params)
        for key in motor:
            motor[key][N_BASE:] = link_side[key]
        zone[N_BASE:] = link_side["zone"]
    tree = Tree(joints=tuple(joints), rotations=np.array(rotations), offsets=np.array(offsets),
                masses=np.array(masses), coms=np.array(coms), inertias=np.array(inertias),
                gravity=np.array([0.0, 0.0, -params.gravity.g]), stiffness=stiffness,
                damping=np.zeros(n), friction_zone=zone, **motor)
    return replace(tree, damping=_damping_coefficients(params, tree))


def _damping_coefficients(params: Params, tree: Tree) -> np.ndarray:
    """Viscous coefficients c_i = 2 zeta_i sqrt(K_i M_ii) of the spring joints, with M_ii the
    diagonal of the mass matrix at the rest pose (arm included); zero on the arm joints."""
    q = np.zeros(tree.n)
    if tree.n > N_BASE:
        q[N_BASE:] = params.arm.rest_pose
    m_diag = np.diag(tree.mass_matrix(q))[:N_BASE]
    c = np.zeros(tree.n)
    c[:N_BASE] = 2.0 * params.platform.damping_ratio * np.sqrt(params.platform.stiffness * m_diag)
    return c


def static_deflection(tree: Tree, theta: np.ndarray, tol: float = 1e-13,
                      max_iter: int = 50) -> np.ndarray:
    """Deflections delta = [gamma, alpha, beta] (m, rad) at which the springs carry gravity with
    the arm held at ``theta`` (rad): K delta = Q_gravity(delta, theta). Newton's method."""
    delta = np.zeros(N_BASE)

    def residual(d: np.ndarray) -> np.ndarray:
        q = np.concatenate([d, theta])
        return tree.gravity_forces(q)[:N_BASE] - tree.stiffness[:N_BASE] * d

    for _ in range(max_iter):
        r = residual(delta)
        scale = tree.stiffness[:N_BASE]
        if np.all(np.abs(r) <= tol * scale):
            return delta
        jac = np.empty((N_BASE, N_BASE))
        for k in range(N_BASE):
            h = 1e-7
            e = np.zeros(N_BASE)
            e[k] = h
            jac[:, k] = (residual(delta + e) - residual(delta - e)) / (2 * h)
        delta = delta - np.linalg.solve(jac, r)
    raise RuntimeError("static deflection: Newton iteration did not converge")


def natural_frequencies(tree: Tree, theta: np.ndarray | None = None) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Undamped natural frequencies (Hz, ascending) and mode shapes of the deflections,
    linearised about the static equilibrium with the arm locked (a ``locked_arm`` tree, or a
    full tree with the arm at ``theta``). Stiffness includes gravity's geometric stiffness."""
    theta = np.zeros(0) if tree.n == N_BASE else np.asarray(theta, dtype=float)
    delta0 = static_deflection(tree, theta)
    q0 = np.concatenate([delta0, theta])
    m = tree.mass_matrix(q0)[:N_BASE, :N_BASE]
    k = np.empty((N_BASE, N_BASE))
    h = 1e-6
    for j in range(N_BASE):
        e = np.zeros(tree.n)
        e[j] = h
        f_plus = tree.gravity_forces(q0 + e)[:N_BASE] - tree.stiffness[:N_BASE] * (q0 + e)[:N_BASE]
        f_minus = (tree.gravity_forces(q0 - e)[:N_BASE]
                   - tree.stiffness[:N_BASE] * (q0 - e)[:N_BASE])
        k[:, j] = -(f_plus - f_minus) / (2 * h)
    k = 0.5 * (k + k.T)
    # generalized symmetric eigenproblem via Cholesky of M
    chol = np.linalg.cholesky(m)
    li = np.linalg.inv(chol)
    w2, v = np.linalg.eigh(li @ k @ li.T)
    shapes = li.T @ v
    return np.sqrt(w2) / (2 * math.pi), shapes


def servo_frequencies(params: Params, armature: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Undamped natural frequencies (Hz, ascending, all 9) of the plant with the arm held at
    ``params.arm.rest_pose`` by the computed-torque servo of eq. 2 (the controller's model and
    Kp), linearised in continuous time about the closed loop's static equilibrium; Kv, the
    platform's damping, friction and the sampling are left out. Also each mode's share of its
    kinetic energy in the platform's coordinates (1 = a pure platform mode).

    ``armature=False`` removes the motors' armature from the plant and the controller's model.
    """
    from repro.model.puma import (  # the controller's side, only for this linearisation
        ArmModel,
        rnea,
    )

    tree = build_tree(params)
    scale = np.asarray(params.controller.model_armature_scale, dtype=float)
    if not armature:
        tree = replace(tree, armature=np.zeros(tree.n))
        scale = np.zeros(N_ARM)
    model = ArmModel.from_params(params, mass_scale=params.controller.model_mass_scale,
                                 inertia_scale=params.controller.model_inertia_scale,
                                 armature_scale=scale)
    rest = np.asarray(params.arm.rest_pose, dtype=float)
    kp = np.asarray(params.controller.kp, dtype=float)
    zero = np.zeros(N_ARM)

    def force(q: np.ndarray) -> np.ndarray:
        f = tree.gravity_forces(q) - tree.stiffness * q
        f[N_BASE:] += rnea(model, q[N_BASE:], zero, kp * (rest - q[N_BASE:]))
        return f

    def jac(q: np.ndarray) -> np.ndarray:
        out = np.empty((tree.n, tree.n))
        for k in range(tree.n):
            e = np.zeros(tree.n)
            e[k] = 1e-6
            out[:, k] = (force(q + e) - force(q - e)) / 2e-6
        return out

    q = np.concatenate([static_deflection(tree, rest), rest])
    for _ in range(20):  # Newton: the mismatched model lets the arm sag a little
        step = np.linalg.solve(jac(q), force(q))
        q = q - step
        if np.max(np.abs(step)) < 1e-13:
            break
    m = tree.mass_matrix(q)
    w2, shapes = np.linalg.eig(np.linalg.solve(m, -jac(q)))
    order = np.argsort(w2.real)
    w2, shapes = w2.real[order], shapes.real[:, order]
    base = np.array([s[:N_BASE] @ m[:N_BASE, :N_BASE] @ s[:N_BASE] / (s @ m @ s)
                     for s in shapes.T])
    return np.sqrt(np.maximum(w2, 0.0)) / (2 * math.pi), base


@dataclass(frozen=True)
class PlantSummary:
    """Headline numbers of the plant for a parameter set."""

    total_mass: float          # kg carried by the springs
    static_delta: np.ndarray   # (3,) gamma m, alpha rad, beta rad at the rest pose
    analytic_sag: float        # m, -m g / K_gamma
    frequencies: np.ndarray    # (3,) Hz, arm locked at the rest pose
    damping: np.ndarray        # (3,) N s/m, N m s/rad, N m s/rad
    servo_frequencies: np.ndarray  # (3,) Hz, platform modes with the arm held by its servo
    servo_frequencies_rigid: np.ndarray  # (3,) Hz, the same without the motors' armature
    motors: dict[str, np.ndarray]  # link-side armature, viscous, coulomb, zone (6,) each


def _platform_modes(freqs: np.ndarray, base_share: np.ndarray) -> np.ndarray:
    """The three modes with the largest kinetic-energy share in the platform, ascending."""
    return np.sort(freqs[np.argsort(base_share)[-N_BASE:]])


def describe_plant(params: Params) -> PlantSummary:
    """Total mass, static sag, natural frequencies (arm locked; arm held by its servo, with
    and without the motors' armature), damping coefficients and the motors of the plant."""
    tree = build_tree(params)
    freqs, _ = natural_frequencies(build_tree(params, locked_arm=True))
    return PlantSummary(total_mass=tree.total_mass,
                        static_delta=static_deflection(tree, params.arm.rest_pose),
                        analytic_sag=-tree.total_mass * params.gravity.g
                        / params.platform.stiffness[0],
                        frequencies=freqs, damping=tree.damping[:N_BASE],
                        servo_frequencies=_platform_modes(*servo_frequencies(params)),
                        servo_frequencies_rigid=_platform_modes(
                            *servo_frequencies(params, armature=False)),
                        motors=link_side_motors(params))


# --------------------------------------------------------------------------------------------
# Exudyn


def _import_exudyn():  # noqa: ANN202 - returns the exudyn module
    """Import Exudyn, preferring its 'fast' build (no range checks, about 25 % faster here);
    REPRO_EXUDYN_CHECKED=1 selects the range-checked build, for debugging a model."""
    if "exudyn" not in sys.modules and os.environ.get("REPRO_EXUDYN_CHECKED") != "1":
        sys.exudynFast = True  # read by exudyn/__init__.py; falls back without AVX2
    with contextlib.redirect_stdout(io.StringIO()):  # it announces the fast build on stdout
        import exudyn
        import exudyn.itemInterface
    return exudyn


def _friction_law(esym: Any, coulomb: float, zone: float) -> Callable[..., Any]:
    """The connector's force law ``damping qd + coulomb tanh(qd / zone)`` (its sign: the force
    on the joint is minus this) as a function Exudyn records symbolically (its signature is
    the one Exudyn's CoordinateSpringDamper requires)."""
    def spring_force(mbs: Any, t: Any, itemNumber: Any, displacement: Any,  # noqa: N803
                     velocity: Any, stiffness: Any, damping: Any, offset: Any) -> Any:
        return damping * velocity + coulomb * esym.tanh(velocity / zone)

    return spring_force


@dataclass
class SampleLog:
    """States at the sample instants t_k = k Ts and the torque held over [t_k, t_k+1)."""

    t: np.ndarray    # (N+1,) s
    q: np.ndarray    # (N+1, n) m, rad
    qd: np.ndarray   # (N+1, n) m/s, rad/s
    u: np.ndarray    # (N+1, 6) N m, saturated joint torques applied after t_k (last row repeats)


#: Called at every sample with (k, t, q, qd); returns the 6 arm joint torques (N m) to hold, or
#: None to stop the run.
SampleCallback = Callable[[int, float, np.ndarray, np.ndarray], np.ndarray | None]


class ExudynPlant:
    """The plant as an Exudyn system with a zero-order hold on the arm's joint torques.

    Torques requested by the controller are saturated at ``params.arm.torque_limit`` and held
    constant between samples. The integrator steps h = Ts / substeps so that samples fall exactly
    on steps (explicit RK44 is then 4th order despite the torque jumps).
    """

    def __init__(self, params: Params, tree: Tree | None = None, damping: bool = True,
                 springs: bool = True, gravity: bool = True, friction: bool = True) -> None:
        exu = _import_exudyn()  # imported here: only this class needs it
        items = exu.itemInterface

        self._exu = exu
        self._items = items
        self.params = params
        self.tree = tree if tree is not None else build_tree(params)
        self.n = self.tree.n
        self.torque_limit = np.asarray(params.arm.torque_limit, dtype=float)
        self.sample_time = 1.0 / params.simulation.sample_rate
        self.substeps = params.simulation.substeps
        t = self.tree
        self._sc = exu.SystemContainer()
        mbs = self._sc.AddSystem()
        self._mbs = mbs
        self._node = mbs.AddNode(items.NodeGenericODE2(referenceCoordinates=[0.0] * self.n,
                                                     initialCoordinates=[0.0] * self.n,
                                                     initialCoordinates_t=[0.0] * self.n,
                                                     numberOfODE2Coordinates=self.n))
        joint_types = {"Pz": exu.JointType.PrismaticZ, "Rx": exu.JointType.RevoluteX,
                       "Ry": exu.JointType.RevoluteY, "Rz": exu.JointType.RevoluteZ}
        rot_list = exu.Matrix3DList()
        off_list = exu.Vector3DList()
        inertia_list = exu.Matrix3DList()
        com_list = exu.Vector3DList()
        for i in range(self.n):
            rot_list.Append(t.rotations[i])
            off_list.Append(t.offsets[i])
            inertia_list.Append(t.inertias[i])
            com_list.Append(t.coms[i])
        self._tree_obj = mbs.AddObject(items.ObjectKinematicTree(
            nodeNumber=self._node,
            jointTypes=[joint_types[j] for j in t.joints],
            linkParents=list(range(-1, self.n - 1)),
            jointTransformations=rot_list,
            jointOffsets=off_list,
            linkInertiasCOM=inertia_list,
            linkCOMs=com_list,
            linkMasses=list(t.masses),
            gravity=list(t.gravity) if gravity else [0.0, 0.0, 0.0],
            # springs as the tree's P/D "control" with zero offsets: force -K q - D qd
            jointPControlVector=list(t.stiffness) if springs else [0.0] * self.n,
            jointDControlVector=list(t.damping) if damping else [0.0] * self.n,
            jointPositionOffsetVector=[0.0] * self.n,
            jointVelocityOffsetVector=[0.0] * self.n,
            jointForceVector=[0.0] * self.n,
        ))
        if np.any(t.armature != 0.0):
            # the rotors' reflected inertia: a constant diagonal mass matrix on the tree's own
            # coordinates, added by Exudyn to the tree's M(q)
            # (stored sparse: its 9 entries, not 81; the same numbers, about 1 % less time
            # a step, issue 25)
            armature = exu.MatrixContainer()
            armature.SetWithDenseMatrix(np.diag(t.armature), useDenseMatrix=False)
            mbs.AddObject(items.ObjectGenericODE2(nodeNumbers=[self._node],
                                                  massMatrix=armature))
        # the symbolic friction laws: kept alive with the plant (Exudyn evaluates their
        # expression trees in C++ and does not own them when they are handed over)
        self._friction_laws: list[Any] = []
        if friction and (np.any(t.viscous != 0.0) or np.any(t.coulomb != 0.0)):
            from exudyn.advancedUtilities import CreateSymbolicUserFunction

            ground = mbs.AddNode(items.NodePointGround())
            fixed = mbs.AddMarker(items.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
            for i in range(self.n):
                if t.viscous[i] == 0.0 and t.coulomb[i] == 0.0:
                    continue
                joint = mbs.AddMarker(items.MarkerNodeCoordinate(nodeNumber=self._node,
                                                                 coordinate=i))
                # force on the joint: -viscous qd_i - coulomb tanh(qd_i / zone_i), the law of
                # repro.model.puma.regularised_coulomb as an Exudyn symbolic user function
                # (recorded once, evaluated in C++ at every stage: no Python callback)
                connector = mbs.AddObject(items.ObjectConnectorCoordinateSpringDamper(
                    markerNumbers=[fixed, joint], stiffness=0.0, damping=float(t.viscous[i])))
                law = CreateSymbolicUserFunction(
                    mbs, _friction_law(exu.symbolic, float(t.coulomb[i]),
                                       float(t.friction_zone[i])),
                    "springForceUserFunction", connector)
                mbs.SetObjectParameter(connector, "springForceUserFunction", law)
                self._friction_laws.append(law)
        mbs.Assemble()
        s = exu.SimulationSettings()
        s.timeIntegration.verboseMode = 0
        s.solution.file.write = False
        s.solution.sensors.writePeriod = 1e10
        s.show.computationTime = False
        s.show.statistics = False
        s.timeIntegration.explicit.computeEndOfStepAccelerations = False
        self._settings = s
        integrators = {"RK44": exu.DynamicSolverType.RK44, "RK67": exu.DynamicSolverType.RK67,
                       "GeneralizedAlpha": exu.DynamicSolverType.GeneralizedAlpha}
        self._solver_type = integrators[params.simulation.integrator]

    def stepper(self, n_samples: int, substeps: int | None = None,
                on_step: Callable[[float, np.ndarray], None] | None = None) -> PlantStepper:
        """A :class:`PlantStepper` over ``n_samples`` sample periods of this plant: the plant
        advanced one sample at a time from outside (what :meth:`run` does in its loop)."""
        return PlantStepper(self, n_samples, substeps, on_step)

    def run(self, q0: np.ndarray, qd0: np.ndarray, n_samples: int,
            on_sample: SampleCallback, substeps: int | None = None,
            on_step: Callable[[float, np.ndarray], None] | None = None) -> SampleLog:
        """Integrate ``n_samples`` sample periods from (q0, qd0), calling ``on_sample`` at every
        sample instant (including t = 0 and the last one, whose torque is not applied).

        If ``on_sample`` returns None the run stops there: the log ends with that sample (its
        torque row is zero, nothing was applied after it). ``on_step(t_start, torques)``, if
        given, sees the torques Exudyn applies over every integration step (for tests).
        A :class:`PlantStepper` advances the plant; this is its loop.
        """
        ts = self.sample_time
        n = self.n
        t_log = np.arange(n_samples + 1) * ts
        # the sampled states as the fresh arrays Exudyn returns, stacked after the run (an
        # append costs less than a row write)
        q_rows: list[np.ndarray] = []
        qd_rows: list[np.ndarray] = []
        u_log = np.zeros((n_samples + 1, N_ARM))
        stepper = PlantStepper(self, n_samples, substeps, on_step)
        hold, advance, saturate = stepper.hold, stepper.advance, stepper.saturate
        q, qd = stepper.start(q0, qd0)
        try:
            for k in range(n_samples):
                q_rows.append(q)
                qd_rows.append(qd)
                requested = on_sample(k, k * ts, q, qd)
                if requested is None:
                    # the log ends with the stopping sample (its torque row stays zero)
                    return SampleLog(t=t_log[:k + 1], q=_stack(q_rows, n),
                                     qd=_stack(qd_rows, n), u=u_log[:k + 1])
                u_log[k] = hold(requested)
                q, qd = advance()
        finally:
            stepper.close()
        # the final state: sampled without applying its torque
        q_rows.append(q)
        qd_rows.append(qd)
        requested = on_sample(n_samples, n_samples * ts, q, qd)
        if requested is not None:
            u_log[n_samples] = saturate(requested)
        return SampleLog(t=t_log, q=_stack(q_rows, n), qd=_stack(qd_rows, n), u=u_log)

    def mass_matrix_and_forces(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray,
                                                                             np.ndarray]:
        """Exudyn's own M(q) (armature included) and right-hand side (gravity, springs,
        damping, friction, Coriolis and centrifugal forces; no joint torques) at a state, for
        cross-checks with :class:`Tree`."""
        exu = self._exu
        mbs = self._mbs
        mbs.SetObjectParameter(self._tree_obj, "jointForceVector", [0.0] * self.n)
        mbs.systemData.SetODE2Coordinates(list(q), exu.ConfigurationType.Initial)
        mbs.systemData.SetODE2Coordinates_t(list(qd), exu.ConfigurationType.Initial)
        s = exu.SimulationSettings()
        s.timeIntegration.verboseMode = 0
        s.solution.file.write = False
        s.timeIntegration.solverType = exu.DynamicSolverType.RK44
        solver = exu.MainSolverExplicit()
        solver.InitializeSolver(mbs, s)
        solver.ComputeMassMatrix(mbs)
        m = np.array(solver.GetSystemMassMatrix())
        solver.ComputeODE2RHS(mbs)
        rhs = np.array(solver.GetSystemResidual())
        solver.FinalizeSolver(mbs, s)
        return m, rhs

    def point_world(self, q: np.ndarray, link: int, local: np.ndarray) -> np.ndarray:
        """World position (m) of a point fixed in ``link``'s joint frame, evaluated by Exudyn
        (for cross-checks of :meth:`Tree.point_world`)."""
        exu = self._exu
        mbs = self._mbs
        sensor = mbs.AddSensor(self._items.SensorKinematicTree(objectNumber=self._tree_obj,
                                                       linkNumber=link,
                                                       localPosition=list(local),
                                                       storeInternal=False, writeToFile=False,
                                                       outputVariableType=exu.OutputVariableType.
                                                       Position))
        mbs.Assemble()
        mbs.systemData.SetODE2Coordinates(list(q), exu.ConfigurationType.Current)
        return np.array(mbs.GetSensorValues(sensor))


class PlantStepper:
    """An :class:`ExudynPlant` advanced one sample at a time from outside: ``start(q0, qd0)``,
    then per sample ``hold(torques)`` (the 6 arm joint torques, N m, saturated at
    ``params.arm.torque_limit`` and held over the sample) and ``advance()`` (integrate one
    sample period Ts), then ``close()``. One Exudyn solver for the whole run, as
    :meth:`ExudynPlant.run` (which is this object's loop): ``n_samples`` fixes the solver's
    step h = n_samples Ts / (n_samples substeps), so a stepper over the same number of samples
    gives that run's numbers to the bit. The plant is the stepper's until ``close``.

    The states it returns are the fresh arrays Exudyn gives, (n,) m, rad and m/s, rad/s."""

    def __init__(self, plant: ExudynPlant, n_samples: int, substeps: int | None = None,
                 on_step: Callable[[float, np.ndarray], None] | None = None) -> None:
        if n_samples < 1:
            raise ValueError(f"a stepper needs at least one sample period, got {n_samples}")
        self.plant = plant
        self.n_samples = int(n_samples)
        self.substeps = substeps or plant.substeps
        self.sample_time = plant.sample_time
        self.k = 0  # sample periods integrated so far
        self._on_step = on_step
        self._solver: Any = None
        n = plant.n
        self._force = np.zeros(n)
        self._arm_force = self._force[N_BASE:]  # the arm joints' entries (a locked arm: none)
        self._limit = plant.torque_limit
        self._low = -plant.torque_limit

    def saturate(self, requested: np.ndarray) -> np.ndarray:
        """The torques (6,) N m ``requested`` saturated at the plant's limits (a new array)."""
        return np.minimum(np.maximum(requested, self._low), self._limit)

    def start(self, q0: np.ndarray, qd0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Set the state (q0, qd0) and a fresh solver at t = 0; the state as Exudyn holds it."""
        plant = self.plant
        exu, mbs = plant._exu, plant._mbs
        ts, h = self.sample_time, self.sample_time / self.substeps
        s = plant._settings
        s.timeIntegration.solverType = plant._solver_type
        s.timeIntegration.startTime = 0.0
        s.timeIntegration.endTime = self.n_samples * ts
        s.timeIntegration.numberOfSteps = self.n_samples * self.substeps  # h = Ts / substeps
        mbs.systemData.SetODE2Coordinates(list(q0), exu.ConfigurationType.Initial)
        mbs.systemData.SetODE2Coordinates_t(list(qd0), exu.ConfigurationType.Initial)
        tree_obj, on_step = plant._tree_obj, self._on_step
        if on_step is not None:
            def pre_step(mbs_: object, t_end: float) -> bool:
                # Exudyn calls this before each step with the time at the step's END
                on_step(t_end - h, np.array(mbs.GetObjectParameter(tree_obj,
                                                                   "jointForceVector")))
                return True

            mbs.SetPreStepUserFunction(pre_step)
        # One solver for the whole run, advanced sample by sample: Python runs once per sample
        # (the torque is held constant over the sample's substeps), not once per step
        solver = (exu.MainSolverImplicitSecondOrder() if plant._solver_type
                  == exu.DynamicSolverType.GeneralizedAlpha else exu.MainSolverExplicit())
        solver.InitializeSolver(mbs, s)
        self._solver = solver
        # the solver's iteration settings (a reference: setting its end time here sets the
        # solver's) and its step method, looked up once
        self._iteration, self._solve_steps = solver.it, solver.SolveSteps
        self._set_parameter = mbs.SetObjectParameter
        # the state: the system's coordinates are the tree node's (the only node with any),
        # read without the node output's lookup
        system = mbs.systemData
        if system.ODE2Size() == plant.n:
            self._get_q, self._get_qd = system.GetODE2Coordinates, system.GetODE2Coordinates_t
        else:  # pragma: no cover - a system with other coordinates
            node = plant._node
            coord = exu.OutputVariableType.Coordinates
            coord_t = exu.OutputVariableType.Coordinates_t
            self._get_q = lambda: mbs.GetNodeOutput(node, coord)
            self._get_qd = lambda: mbs.GetNodeOutput(node, coord_t)
        self.k = 0
        return self._get_q(), self._get_qd()

    def hold(self, requested: np.ndarray) -> np.ndarray:
        """Hold ``requested`` (6,) N m, saturated, over the next sample; the saturated torques
        (a new array). A locked-arm tree has no arm joints to drive: only saturated."""
        if self.plant.n > N_BASE:
            # saturated into the force vector: np.clip's numbers without its overhead
            arm = self._arm_force
            np.maximum(requested, self._low, out=arm)
            np.minimum(arm, self._limit, out=arm)
            self._set_parameter(self.plant._tree_obj, "jointForceVector", self._force.tolist())
            return arm.copy()
        return self.saturate(requested)

    def advance(self) -> tuple[np.ndarray, np.ndarray]:
        """Integrate one sample period with the torques held; the state at its end."""
        if self._solver is None:
            raise RuntimeError("PlantStepper.advance before start (or after close)")
        if self.k >= self.n_samples:
            raise RuntimeError(f"PlantStepper: all {self.n_samples} sample periods done")
        self.k += 1
        # SolveSteps goes on from where the last call ended, at the step size fixed by
        # InitializeSolver: only its end is set (the runs are the same to the bit as with
        # it.startTime set too, and the tests count the steps per sample)
        self._iteration.endTime = self.k * self.sample_time
        self._solve_steps(self.plant._mbs, self.plant._settings)
        return self._get_q(), self._get_qd()

    def close(self) -> None:
        """End the solver (the plant is free for another run); again: nothing."""
        if self._solver is None:
            return
        solver, self._solver = self._solver, None
        mbs = self.plant._mbs
        try:
            solver.FinalizeSolver(mbs, self.plant._settings)
        finally:
            if self._on_step is not None:
                mbs.SetPreStepUserFunction(0)  # else each run leaks the closure (about 3 MB)


#: Each thread's plants by the values they are built from (:data:`PLANT_GROUPS`), with
#: whether one is in use: a few, each an Exudyn system of its own.
_PLANTS = Memo("plant.exudyn", size=4)


@contextlib.contextmanager
def shared_plant(params: Params) -> Iterator[ExudynPlant]:
    """This thread's plant for the values of :data:`PLANT_GROUPS` of ``params``, built once
    and reused by every run that shares them ("build once per worker, reset per run":
    :meth:`ExudynPlant.run` sets the whole state and the solver afresh each time; the runs are
    the same to the bit as on a new plant, tests/test_memo.py). A plant in use (a run inside a
    run) is not shared: the inner one gets a new plant. Use it only to run (``run``), not for
    :meth:`ExudynPlant.point_world`, which adds a sensor to the system."""
    slot = _PLANTS.get(params_key(params, *PLANT_GROUPS),
                       lambda: [ExudynPlant(params, tree=build_tree(params)), False])
    if slot[1]:
        yield ExudynPlant(params)
        return
    plant = slot[0]
    plant.params = params  # the run's own set (equal to the builder's in PLANT_GROUPS)
    slot[1] = True
    try:
        yield plant
    finally:
        slot[1] = False


def _stack(rows: list[np.ndarray], n: int) -> np.ndarray:
    """The sampled states (each (n,)) as one float array (len(rows), n)."""
    return np.array(rows, dtype=float).reshape(len(rows), n)


def platform_point_local(sx: float, sz: float) -> np.ndarray:
    """A point (Sx, 0, Sz) of the paper's platform frame {3} (eq. 4) in the coordinates of the
    plant's platform link (joint frame 2): at rest it is at world (-Sz, Sx, 0)."""
    return _FLIP.T @ np.array([-sz, sx, 0.0])
