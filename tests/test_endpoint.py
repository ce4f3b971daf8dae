"""Tests of repro.model.endpoint (section V, Fig. 10): the end point with the base deflection from
the
plant's tree, without it from the controller-side PUMA model, in one world frame."""

from __future__ import annotations

import numpy as np
import pytest

from repro.model.endpoint import desired_end_effector_world, end_effector_world
from repro.model.params import load_params
from repro.model.plant import build_tree, rot_x, rot_y

P = load_params()
# an off-centre mount, so that a mix-up of the arm's base frame and the world frame shows
P_OFF = P.replace(**{"arm.mount_offset": [0.07, -0.04, 0.12]})
RNG = np.random.default_rng(11)
THETA = RNG.uniform(P.arm.joint_lower, P.arm.joint_upper, size=(40, 6))


@pytest.mark.parametrize("params", [P, P_OFF], ids=["centre", "offset"])
def test_no_deflection_agrees_with_the_fixed_base_model(params):
    true = end_effector_world(params, np.zeros(3), THETA)
    desired = desired_end_effector_world(params, THETA)
    assert true.shape == desired.shape == (len(THETA), 3)
    np.testing.assert_allclose(true, desired, rtol=0, atol=1e-12)


def test_deflection_moves_the_end_point_as_a_rigid_base_motion():
    # gamma lifts the base along world z; alpha turns it about world -y and then beta about the
    # turned -x axis (plant frames, eq. 6), both about the origin of frame {0}
    delta = np.array([0.012, 0.02, -0.015])
    gamma, alpha, beta = delta
    expected = (np.array([0.0, 0.0, gamma])
                + desired_end_effector_world(P_OFF, THETA) @ (rot_y(-alpha) @ rot_x(-beta)).T)
    np.testing.assert_allclose(end_effector_world(P_OFF, delta, THETA), expected, atol=1e-12)
    # a 1 cm heave is a 1 cm shift, whatever the pose
    shift = end_effector_world(P, [0.01, 0, 0], THETA) - end_effector_world(P, np.zeros(3), THETA)
    np.testing.assert_allclose(shift, np.tile([0.0, 0.0, 0.01], (len(THETA), 1)), atol=1e-12)


def test_vectorised_over_time_and_single_samples():
    deltas = RNG.normal(scale=[0.005, 0.01, 0.01], size=(len(THETA), 3))
    tree = build_tree(P)
    many = end_effector_world(P, deltas, THETA, tree=tree)
    one = [end_effector_world(P, d, q) for d, q in zip(deltas, THETA, strict=True)]
    assert np.shape(one[0]) == (3,)
    np.testing.assert_array_equal(many, np.array(one))
    # the estimate is fed the same way: a wrong estimate gives a different end point
    est = end_effector_world(P, deltas + [0.001, 0.0, 0.0], THETA, tree=tree)
    np.testing.assert_allclose(est - many, np.tile([0, 0, 0.001], (len(THETA), 1)), atol=1e-12)
    # one deflection for all poses broadcasts
    np.testing.assert_array_equal(end_effector_world(P, deltas[0], THETA[:3]),
                                  end_effector_world(P, np.tile(deltas[0], (3, 1)), THETA[:3]))
    assert desired_end_effector_world(P, THETA[0]).shape == (3,)


def test_bad_shapes():
    with pytest.raises(ValueError, match="delta"):
        end_effector_world(P, np.zeros(2), np.zeros(6))
    with pytest.raises(ValueError, match="theta"):
        end_effector_world(P, np.zeros(3), np.zeros(5))
    with pytest.raises(ValueError, match="do not match"):
        end_effector_world(P, np.zeros((2, 3)), np.zeros((3, 6)))


def test_the_moved_arm_is_the_plant_tree_itself():
    # end_effector_world moves the undeflected arm's end point with the platform (deflect);
    # the plant's tree, evaluated whole at each deflected state, must give the same point
    from repro.model.endpoint import EE_LINK, _ee_local
    from repro.model.plant import build_tree

    rng = np.random.default_rng(11)
    deltas = rng.uniform([-0.03, -0.05, -0.05], [0.03, 0.05, 0.05], (20, 3))
    thetas = rng.uniform(-1.5, 1.5, (20, 6))
    tree = build_tree(P)
    whole = np.array([tree.point_world(np.concatenate([d, q]), EE_LINK, _ee_local(P))
                      for d, q in zip(deltas, thetas, strict=True)])
    np.testing.assert_allclose(end_effector_world(P, deltas, thetas, tree=tree), whole,
                               rtol=0, atol=1e-12)
