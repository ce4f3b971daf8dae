"""The tree's forward kinematics compiled (numba): the world position (m) of one point of a
joint frame at every row of joint coordinates, Pinocchio's ``forwardKinematics`` followed by
``oMi[link].act(point)`` (:meth:`repro.model.plant.Tree.point_world`) in one call for a whole
run instead of one Python call a row (0.74 -> 0.12 ms for a contest run's 513 rows: issue 25).

The arithmetic is Pinocchio's (4.x), step for step, so the numbers are its numbers to the bit
(``tests/test_compiled_kernels.py``: the plant's tree, one with general DH twists and one of
random placements, every joint frame, signed zeros included): joint i's placement times its
motion (a revolute joint about axis k: column k+1 is c P_k+1 + s P_k+2 of the placement's,
column k+2 then the cross product of columns k and k+1, axes counted modulo 3; a prismatic
joint's coordinate moves the translation along the placement's z), the parent's frame times
that (R = R_p R_i, t = t_p + R_p t_i), and at the end R p + t. The sums of three products are
taken as Eigen takes them in its 3 x 3 products: rows 1 and 2 as one SIMD pair,
(a0 b0 + a1 b1) + a2 b2, row 3 alone, a0 b0 + (a1 b1 + a2 b2).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Joint kinds as the kernel numbers them (``Tree.joints`` letters).
KINDS = {"Pz": 0, "Rx": 1, "Ry": 2, "Rz": 3}  # a revolute joint: 1 + its axis


@njit(cache=True, nogil=True)
def _sum3(a0: float, b0: float, a1: float, b1: float, a2: float, b2: float,
          row: int) -> float:
    if row < 2:  # Eigen's SIMD pair (rows 1 and 2): the products summed left to right
        return (a0 * b0 + a1 * b1) + a2 * b2
    return a0 * b0 + (a1 * b1 + a2 * b2)  # row 3: Eigen's scalar reduction halves the sum


@njit(cache=True, nogil=True)
def points_world(qs: np.ndarray, kinds: np.ndarray, rotations: np.ndarray,
                 translations: np.ndarray, link: int, local: np.ndarray) -> np.ndarray:
    """(N, 3) world positions (m) of the point ``local`` (3,) of joint frame ``link`` (0-based)
    at each row of ``qs`` (N, n) (m or rad). ``kinds`` (n,) numbers the joints as
    :data:`KINDS`; ``rotations`` (n, 3, 3) and ``translations`` (n, 3) are the joints'
    placements in their parents' frames (Pinocchio's ``jointPlacements``)."""
    out = np.empty((qs.shape[0], 3))
    rot = np.empty((3, 3))
    pos = np.empty(3)
    lrot = np.empty((3, 3))
    lpos = np.empty(3)
    nrot = np.empty((3, 3))
    npos = np.empty(3)
    for r in range(qs.shape[0]):
        for j in range(link + 1):
            q = qs[r, j]
            p = rotations[j]
            kind = kinds[j]
            for a in range(3):
                for b in range(3):
                    lrot[a, b] = p[a, b]
                lpos[a] = translations[j, a]
            if kind == 0:  # prismatic along z: the translation moves along the placement's z
                for a in range(3):
                    lpos[a] = translations[j, a] + p[a, 2] * q
            else:  # revolute about axis k: column k+1 turned, column k+2 = k x (k+1)
                k = kind - 1
                i, o = (k + 1) % 3, (k + 2) % 3
                c, s = math.cos(q), math.sin(q)
                for a in range(3):
                    lrot[a, i] = c * p[a, i] + s * p[a, o]
                x0, x1, x2 = lrot[0, k], lrot[1, k], lrot[2, k]
                y0, y1, y2 = lrot[0, i], lrot[1, i], lrot[2, i]
                lrot[0, o] = x1 * y2 - x2 * y1
                lrot[1, o] = x2 * y0 - x0 * y2
                lrot[2, o] = x0 * y1 - x1 * y0
            if j == 0:  # the universe's child: its frame is its placement times its motion
                for a in range(3):
                    for b in range(3):
                        rot[a, b] = lrot[a, b]
                    pos[a] = lpos[a]
                continue
            for a in range(3):
                for b in range(3):
                    nrot[a, b] = _sum3(rot[a, 0], lrot[0, b], rot[a, 1], lrot[1, b],
                                       rot[a, 2], lrot[2, b], a)
                npos[a] = pos[a] + _sum3(rot[a, 0], lpos[0], rot[a, 1], lpos[1],
                                         rot[a, 2], lpos[2], a)
            for a in range(3):
                for b in range(3):
                    rot[a, b] = nrot[a, b]
                pos[a] = npos[a]
        for a in range(3):
            out[r, a] = _sum3(rot[a, 0], local[0], rot[a, 1], local[1], rot[a, 2], local[2],
                              a) + pos[a]
    return out
