"""End-point (end-effector) position in the world frame, with and without the base deflection
(paper section V: "End-point calculations were performed using the kinematic model for the PUMA
560 and including the compliant base"; Fig. 10).

All positions are in the plant's world frame {0} (origin at the platform's rotation centre,
z up) in m, and mean the origin of the arm's DH frame 6 (no tool).

- :func:`end_effector_world` uses the plant's own kinematic tree
(:func:`repro.model.plant.build_tree`,
  joint frame 8 = joint theta_6), so fed the true deflection delta = [gamma, alpha, beta] (m,
  rad, rad) it is the plant's true end point, and fed the sensed estimate delta_hat it is the
  end point as the sensors see it. The arm's part is evaluated once per joint state at delta = 0
  (:func:`arm_end_points`) and moved with the platform for each deflection, true or sensed, at
  once (:func:`deflect`); the tests compare it with the whole tree to 1e-12 m.
- :func:`desired_end_effector_world` is the "no-deflection" end point of the desired joint
  angles: the fixed-base PUMA model (:func:`repro.model.puma.end_effector_position`) with the arm's
  base where it is when the platform is at rest, ``params.arm.mount_offset`` with its axes
  along the world's. With delta = 0 both functions agree (to rounding).

The deflection moves the arm rigidly with the platform: p = [0, 0, gamma] + Ry(-alpha) Rx(-beta)
p_0 with p_0 the undeflected end point (alpha about world -y, then beta about the turned -x
axis, as in :mod:`repro.model.plant`); the tests check this against the tree. Note that the static
sag under the arm's weight (delta of about 17 mm, 7 and 8 mrad with the reference parameters)
alone puts the true end point about 2 cm from the undeflected one.
"""

from __future__ import annotations

import numpy as np

from repro.model.memo import Memo, params_key
from repro.model.params import Params
from repro.model.plant import N_BASE, Tree, build_tree
from repro.model.puma import ArmModel, end_effector_positions

#: Index of the tree's joint frame of theta_6 (after gamma, alpha, beta, theta_1..theta_5).
EE_LINK = N_BASE + 5


def _ee_local(params: Params) -> np.ndarray:
    """DH frame 6's origin in joint frame 6 (right after Rz(theta_6)): Tz(d_6) Tx(a_6)."""
    return np.array([float(params.arm.dh_a[5]), 0.0, float(params.arm.dh_d[5])])


def _rows(x: np.ndarray, width: int, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape[-1:] != (width,) or arr.ndim > 2:
        raise ValueError(f"{name}: expected shape ({width},) or (N, {width}), got {arr.shape}")
    return np.atleast_2d(arr)


def end_effector_world(params: Params, delta: np.ndarray, theta: np.ndarray,
                       tree: Tree | None = None) -> np.ndarray:
    """End-effector position (m) in the world frame, base deflection included.

    ``delta`` (3,) or (N, 3): gamma (m), alpha, beta (rad), true or estimated; ``theta`` (6,) or
    (N, 6) joint angles (rad). Returns (3,) or (N, 3). ``tree`` may pass a prebuilt
    ``build_tree(params)`` to save rebuilding it.
    """
    single = np.ndim(delta) == 1 and np.ndim(theta) == 1
    d = _rows(delta, N_BASE, "delta")
    th = _rows(theta, 6, "theta")
    if len(d) != len(th) and 1 not in (len(d), len(th)):
        raise ValueError(f"delta and theta: {len(d)} and {len(th)} rows do not match")
    n = max(len(d), len(th))  # one row of either is used for every row of the other
    p0 = arm_end_points(params, th, tree)
    out = deflect(np.broadcast_to(d, (n, N_BASE)), np.broadcast_to(p0, (n, 3)))
    return out[0] if single else out


def arm_end_points(params: Params, theta: np.ndarray, tree: Tree | None = None) -> np.ndarray:
    """(N, 3) undeflected end points p_0 (m, world frame) of joint angles ``theta`` (N, 6),
    by the plant's own tree at delta = 0: what :func:`deflect` moves with the platform."""
    th = _rows(theta, 6, "theta")
    tree = tree if tree is not None else build_tree(params)
    q = np.zeros((len(th), N_BASE + 6))
    q[:, N_BASE:] = th
    return tree.points_world(q, EE_LINK, _ee_local(params))


def deflect(delta: np.ndarray, p0: np.ndarray) -> np.ndarray:
    """p = [0, 0, gamma] + Ry(-alpha) Rx(-beta) p_0 (m), row by row: points ``p0`` (N, 3) of
    the undeflected arm moved rigidly with the platform at ``delta`` (N, 3) (the plant's frames,
    :mod:`repro.model.plant`; the tests compare it with the tree)."""
    d = np.asarray(delta, dtype=float).reshape(-1, 3)
    p0 = np.asarray(p0, dtype=float).reshape(-1, 3)
    ca, sa, cb, sb = np.cos(d[:, 1]), np.sin(d[:, 1]), np.cos(d[:, 2]), np.sin(d[:, 2])
    x, y, z = p0[:, 0], p0[:, 1], p0[:, 2]
    y1, z1 = cb * y + sb * z, cb * z - sb * y          # Rx(-beta)
    return np.column_stack([ca * x - sa * z1, y1, d[:, 0] + sa * x + ca * z1])  # Ry(-alpha)


def desired_end_effector_world(params: Params, theta: np.ndarray,
                               model: ArmModel | None = None) -> np.ndarray:
    """End-effector position (m) in the world frame of joint angles ``theta`` (6,) or (N, 6)
    (rad) on the undeflected base: the arm's base at ``params.arm.mount_offset``, axes along the
    world's. Returns (3,) or (N, 3). With the default model, found once per thread for the
    same ``arm``, ``gravity`` and angles (the runs of a study share their desired motion)."""
    th = _rows(theta, 6, "theta")
    if model is None:
        key = (params_key(params, "arm", "gravity"), th.shape, th.tobytes())
        out = _DESIRED.get(key, lambda: _desired(params, th, ArmModel.from_params(params)))
        out = out.copy()
    else:
        out = _desired(params, th, model)
    return out[0] if np.ndim(theta) == 1 else out


#: Desired end-effector paths by the values and angles they are computed from.
_DESIRED = Memo("endpoint.desired", size=16)


def _desired(params: Params, th: np.ndarray, model: ArmModel) -> np.ndarray:
    return end_effector_positions(model, th) + np.asarray(params.arm.mount_offset, dtype=float)
