"""The Gymnasium environment (issue 36 items 2 and 3): its API (gymnasium's own checker), its
loop against simulate's to the bit, its seeding, its reward against the contest's metrics
computed independently from a simulate run, and a policy as a damper."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from repro.control.observation import OBSERVATIONS, Observer
from repro.control.policy_damper import PolicyDamper
from repro.env import ENV_ID, UNSTABLE_REWARD, LinearPolicy, PlatformEnv, zero_policy
from repro.loop.simulate import simulate
from repro.model.sensors import Layout, RopeSensors, exact_readings

#: s: past T1-fast's motion (it ends at 2.296 s): a residual window of 46 samples at 64 Hz.
DURATION = 3.0
#: Fixed reward scales (m, rad) for the tests that do not read them: no rigid run at init.
SCALES = (1e-3, 1e-2)


@pytest.fixture(scope="module")
def env():
    e = PlatformEnv(duration=DURATION)
    yield e
    e.close()


def _episode(env, actions=None, seed=None):
    """Run an episode; (observations, rewards, last info). ``actions(k, obs)`` or zeros."""
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    k = 0
    while True:
        a = np.zeros(2) if actions is None else actions(k, obs)
        obs, r, term, trunc, info = env.step(a)
        observations.append(obs)
        rewards.append(r)
        k += 1
        if term or trunc:
            return np.array(observations), np.array(rewards), info


def test_gymnasium_checker_passes_on_the_env_and_the_registered_one():
    with warnings.catch_warnings():
        # gymnasium recommends a normalised action space; this one is the damper's torque in
        # N m on purpose (its bounds are the motors' limits), and the observation unbounded
        warnings.simplefilter("ignore", UserWarning)
        check_env(PlatformEnv(duration=0.5, reward_scales=SCALES), skip_render_check=True)
        made = gymnasium.make(ENV_ID, duration=0.5, reward_scales=SCALES)
        check_env(made.unwrapped, skip_render_check=True)
    assert made.spec.id == "repro/CompliantPuma-v0"
    assert made.unwrapped.action_space.shape == (2,)


def test_zero_action_is_the_rigid_run_to_the_bit(env):
    # the same seed as simulate's default sensors: q, qd and the estimate the sensors give
    seed = env.params.sensors.seed
    observations, _, info = _episode(env, seed=seed)
    rigid = simulate(env.params, env.trajectory, DURATION)
    assert info["status"] == "ok" and len(env.q) == env.n_samples + 1 == len(rigid.t)
    assert np.array_equal(env.q, rigid.q) and np.array_equal(env.qd, rigid.qd)
    assert np.array_equal(observations, np.hstack([rigid.delta_hat, rigid.delta_dot_hat]))


def test_another_seed_is_another_noise_realisation_with_the_same_plant(env):
    seed = env.params.sensors.seed + 3
    observations, _, _ = _episode(env, seed=seed)
    run = simulate(env.params, env.trajectory, DURATION,
                   sensors=RopeSensors.from_params(env.params, seed=seed))
    assert np.array_equal(observations, np.hstack([run.delta_hat, run.delta_dot_hat]))
    other, _, _ = _episode(env, seed=seed + 1)
    assert not np.array_equal(other, observations)


def test_same_seed_same_episode_under_a_seeded_random_policy(env):
    def runner():
        rng = np.random.default_rng(11)
        return _episode(env, lambda k, obs: rng.uniform(-5.0, 5.0, 2), seed=123)

    a, b = runner(), runner()
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    # and an unseeded reset after a seeded one continues the environment's generator
    env.reset(seed=5)
    first = env.reset()[1]["noise_seed"]
    env.reset(seed=5)
    assert env.reset()[1]["noise_seed"] == first


def test_return_is_the_contest_metrics_squared_over_rigid_from_an_independent_run(env):
    # the oracle: the rigid run's readings and joints from simulate, the formula of the
    # module's docstring written out here, the metrics from the registry's functions
    _, rewards, info = _episode(env, seed=env.params.sensors.seed)
    rigid = simulate(env.params, env.trajectory, DURATION)
    s = env.params.sensors
    m0 = exact_readings(Layout(s.sx, s.sz), rigid.delta[0]) + np.asarray(s.offset)
    window = rigid.t >= env.trajectory.motion_time - 1e-9
    v2 = np.mean(((rigid.m[window, 1] - m0[1]) ** 2 + (rigid.m[window, 2] - m0[2]) ** 2) / 2)
    err = rigid.joint_error[:, 1:3] - rigid.joint_error[0, 1:3]
    e2 = np.mean(err ** 2)
    v_rigid, e_rigid = env.reward_scales
    assert rewards.sum() == pytest.approx(-(v2 / v_rigid**2 + e2 / e_rigid**2), rel=1e-12)
    # rigid-body control against itself: both contest ratios are 1, the error's term exactly
    assert e2 / e_rigid**2 == pytest.approx(1.0, rel=1e-12)
    assert info["vibration_ratio"] == pytest.approx(1.0, rel=1e-12)
    assert info["error_ratio"] == pytest.approx(1.0, rel=1e-12)
    assert math.isclose(info["residual_vibration"], v_rigid, rel_tol=1e-12)


def test_actions_are_clipped_at_the_motor_limits_and_act_on_joints_2_and_3():
    e = PlatformEnv(duration=0.25, reward_scales=SCALES)
    limit = e.params.arm.torque_limit[1:3]
    e.reset(seed=1)
    e.step(np.array([1e6, -1e6]))
    beyond = e.q.copy()
    e.reset(seed=1)
    e.step(np.array([limit[0], -limit[1]]))
    assert np.array_equal(e.q, beyond)
    e.reset(seed=1)
    e.step(np.zeros(2))
    zero = e.q.copy()
    # joint 2's acceleration from +10 N m: it moves the plant, the direction a torque pushes
    e.reset(seed=1)
    e.step(np.array([10.0, 0.0]))
    assert e.q[1, 4] > zero[1, 4]
    e.close()


def test_leaving_the_stable_region_terminates_with_the_penalty():
    from repro.model.params import load_params

    base = PlatformEnv(duration=1.0, reward_scales=SCALES)
    e0 = np.max(np.abs(base.theta_des[0] - base.q0[3:]))  # the start's static offset, rad
    # a bound 1 mrad beyond the start's error: the full torques leave it within 1 s
    tight = load_params().replace(**{"simulation.unstable_joint_error": e0 + 1e-3})
    e = PlatformEnv(duration=1.0, reward_scales=SCALES, params=tight)
    e.reset(seed=0)
    for _ in range(e.n_samples):
        _, r, term, trunc, info = e.step(e.action_space.high)
        if term or trunc:
            break
    assert term and not trunc and r == UNSTABLE_REWARD and info["status"] == "unstable"
    assert "error" in info["reason"] and "beyond bound" in info["reason"]
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.zeros(2))
    # a start outside the bounds: the episode is over at reset, and says why
    start = PlatformEnv(duration=1.0, reward_scales=SCALES, params=load_params().replace(
        **{"simulation.unstable_joint_error": e0 / 2}))
    _, info = start.reset(seed=0)
    assert info["status"] == "unstable" and "t = 0.0000 s" in info["reason"]
    with pytest.raises(RuntimeError, match="reset"):
        start.step(np.zeros(2))
    for x in (base, e, start):
        x.close()


def test_bad_options_are_one_line_errors():
    with pytest.raises(ValueError, match="no condition"):
        PlatformEnv(condition="T9", reward_scales=SCALES)
    with pytest.raises(ValueError, match="unknown 'theta'"):
        PlatformEnv(duration=0.5, observation=("theta",), reward_scales=SCALES)
    with pytest.raises(ValueError, match="reward_scales"):
        PlatformEnv(duration=0.5, reward_scales=(0.0, 1.0))
    e = PlatformEnv(duration=0.5, reward_scales=SCALES)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite action"):
        e.step(np.array([np.nan, 0.0]))
    e.close()


def test_observer_entries_by_hand():
    # the joint errors are E = theta_des - theta on joints 2, 3; the high-pass starts at zero
    from repro.model.params import load_params

    obs = Observer(tuple(OBSERVATIONS), load_params(), 1 / 64)
    theta, rate = np.arange(6) * 0.1, np.arange(6) * 0.01
    des, des_rate = theta + 0.5, rate - 0.25
    y = obs(np.ones(3), 2 * np.ones(3), theta, rate, des, des_rate)
    assert y.shape == (sum(OBSERVATIONS.values()),)
    assert np.array_equal(y[:6], [1, 1, 1, 2, 2, 2]) and np.all(y[6:12] == 0.0)
    assert np.allclose(y[12:14], 0.5) and np.allclose(y[14:16], -0.25)


def _policy(observation=("delta_hat", "delta_dot_hat", "joint_error")):
    """A small fixed policy (N m per scaled unit): velocity feedback on the estimated tilts."""
    size = sum(OBSERVATIONS[n] for n in observation)
    w = np.zeros((2, size))
    w[0, 4], w[1, 5] = -3.0, 2.0
    if size > 6:
        w[0, 6] = 1.5
    return LinearPolicy(observation, w, np.r_[[1e3] * 3, [60.0] * 3, [10.0] * (size - 6)],
                        about={"test": "fixed"})


def test_policy_in_the_env_and_as_a_damper_in_simulate_give_the_same_run(env, tmp_path):
    path = _policy().save(tmp_path / "p.json")
    policy = LinearPolicy.load(path)
    assert np.array_equal(policy.weights, _policy().weights)  # JSON keeps the floats exactly
    observer = Observer(policy.observation, env.params, env.sample_time)
    e = PlatformEnv(duration=DURATION, observation=policy.observation,
                    reward_scales=env.reward_scales)
    _episode(e, lambda k, obs: policy(obs), seed=e.params.sensors.seed)
    damper = PolicyDamper(e.params, e.sample_time, policy=str(path))
    run = simulate(e.params, e.trajectory, DURATION, damper=damper)
    assert np.array_equal(e.q, run.q) and np.array_equal(e.qd, run.qd)
    assert np.any(run.u_d[:, 1] != 0.0) and np.all(run.u_d[:, [0, 3, 4, 5]] == 0.0)
    assert observer.size == e.observation_space.shape[0]
    e.close()


def test_policy_damper_runs_contained_as_a_user_class(env, tmp_path):
    # the contest's interface: a class path and damper_args, in a process of its own
    from repro.control.registry import make_damper

    path = _policy(("delta_hat", "delta_dot_hat")).save(tmp_path / "p.json")
    damper = make_damper(env.params, "repro.control.policy_damper:PolicyDamper", duration=1.0,
                         damper_args={"policy": str(path)})
    try:
        run = simulate(env.params, env.trajectory, 1.0, damper=damper)
    finally:
        damper.close()
    direct = simulate(env.params, env.trajectory, 1.0,
                      damper=PolicyDamper(env.params, env.sample_time, policy=str(path)))
    assert run.status == "ok" and np.array_equal(run.q, direct.q)


def test_a_zero_policy_is_rigid_body_control_and_a_bad_file_is_one_line(tmp_path):
    zero = zero_policy(("delta_hat", "delta_dot_hat"), np.ones(6))
    assert np.array_equal(zero(np.arange(6.0)), np.zeros(2))
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="not a repro-linear-policy-1 file"):
        LinearPolicy.load(bad)
    with pytest.raises(ValueError, match="weights"):
        LinearPolicy(("delta_hat",), np.zeros((2, 4)), np.ones(3))


def test_the_bench_times_every_case_and_reports_the_ratios():
    from repro.env.bench import env_bench_lines, run_env_bench

    b = run_env_bench(rounds=1, duration=0.25)
    assert b.samples == 16 and set(b.times) >= {"env", "loop (rigid)"}
    assert all(len(v) == 1 and v[0] > 0 for v in b.times.values())
    assert b.ratio("env", "loop (rigid)") == b.times["env"][0] / b.times["loop (rigid)"][0]
    lines = env_bench_lines(b)
    assert "load average" in lines[0] and any("env / loop (rigid)" in x for x in lines)


@pytest.mark.parametrize("args, message", [
    (["--env", "--condition", "T9"], "no condition 'T9'"),
    (["--env", "--sweep"], "only --runs, --duration and --condition apply"),
    (["--condition", "T2, Kp 100"], "only with --env"),
])
def test_bench_env_bad_options_are_one_line_errors(args, message):
    from click.testing import CliRunner

    from repro.cli import main

    r = CliRunner().invoke(main, ["bench", *args])
    assert r.exit_code == 2 and message in r.output


def test_the_readme_example_runs_and_is_five_lines():
    # README.md's "A Gymnasium environment" example, executed as it is printed
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = text[text.index("## A Gymnasium environment"):]
    code = section[section.index("```python\n") + 10:section.index("```\n", 10)]
    assert len(code.strip().splitlines()) == 5
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102 - the README's own example
    assert scope["truncated"] and scope["info"]["status"] == "ok"
    assert scope["info"]["error_ratio"] == pytest.approx(1.0, rel=1e-12)


def test_the_shipped_policy_reads_in_the_env_as_the_readme_quotes_the_contest():
    # examples/policy/linear_policy.json on the contest's held-out realisations (5 .. 14 of
    # T1-fast, Kp 100), paired with rigid-body control's on each as the contest pairs them:
    # the contest's runs are simulate's with the contained PolicyDamper, the env's to the bit
    # (the tests above), so its reading is the env's; the README quotes it to two digits
    from pathlib import Path

    from repro.analysis.intervals import median_interval, paired_ratios

    path = Path(__file__).resolve().parents[1] / "examples" / "policy" / "linear_policy.json"
    policy = LinearPolicy.load(path)
    e = PlatformEnv(observation=policy.observation)
    seeds = [e.params.sensors.seed + i for i in range(5, 15)]
    ran = {name: [_episode(e, act, seed=s)[2] for s in seeds]
           for name, act in (("policy", lambda k, obs: policy(obs)), ("rigid", None))}
    e.close()
    vib, err = (median_interval(paired_ratios([i[key] for i in ran["policy"]],
                                              [i[key] for i in ran["rigid"]]))
                for key in ("residual_vibration", "dynamic_error"))
    assert all(i["status"] == "ok" for i in ran["policy"])
    assert (f"{vib.median:.2f} [{vib.lo:.2f}-{vib.hi:.2f}]", f"{err.median:.2f}") == (
        "0.34 [0.34-0.35]", "0.69")


def test_the_training_example_says_what_it_needs_without_its_extra(monkeypatch, capsys):
    # cma is the [rl] extra, not a dependency: without it the example stops in one line
    import importlib.util
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "policy" / "train_linear.py"
    spec = importlib.util.spec_from_file_location("train_linear", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setitem(sys.modules, "cma", None)  # import cma raises ImportError
    assert module.main(["--generations", "1"]) == 2
    assert "pip install 'repro[rl]'" in capsys.readouterr().err
