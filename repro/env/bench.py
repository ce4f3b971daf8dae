"""What a step of the environment costs against the batch loop (issue 36 item 2: at most 1.2x
the batch loop's per-sample time): ``repro bench --env``.

In one process, in turn, ``rounds`` times: a zero-action episode of :class:`PlatformEnv` (its
``reset`` and every ``step``; bare, and as ``gymnasium.make`` wraps it), the same condition's
rigid-body run of :func:`repro.loop.simulate.simulate` (the batch loop: the zero action's run,
to the bit; the rope sensors read after the run) and the batch loop with the same work as the
environment's (the sensors in the loop, a zero policy as the damper,
:class:`repro.control.policy_damper.PolicyDamper`). Each round's CPU time (the process's: the
machines here are shared) over the episode's samples; medians, and the median of the paired
ratios (a round's environment over the same round's loop, so the machine's drift cancels).
"""

from __future__ import annotations

import os
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from repro.env.platform_env import DEFAULT_CONDITION, PlatformEnv


@dataclass(frozen=True)
class EnvBench:
    """Per-sample CPU times (s) of each round, by what was timed, and the machine."""

    condition: str
    samples: int                    # per episode
    times: dict[str, tuple[float, ...]]  # name -> per-sample CPU time of each round, s
    cpu: str
    load: tuple[float, float, float]

    def median(self, name: str) -> float:
        return statistics.median(self.times[name])

    def ratio(self, name: str, against: str) -> float:
        """The median over rounds of ``name``'s time over ``against``'s in the same round."""
        return statistics.median(a / b for a, b in zip(self.times[name], self.times[against],
                                                       strict=True))


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), or "unknown"."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def _cpu(fn) -> float:  # noqa: ANN001 - a callable of no arguments
    start = time.process_time()
    fn()
    return time.process_time() - start


def run_env_bench(condition: str = DEFAULT_CONDITION, rounds: int = 5,
                  duration: float | None = None) -> EnvBench:
    """Time the environment against the batch loop (see the module's docstring)."""
    import gymnasium

    from repro.control.policy import zero_policy
    from repro.control.policy_damper import PolicyDamper
    from repro.env import ENV_ID
    from repro.loop.simulate import simulate

    env = PlatformEnv(condition=condition, duration=duration)
    made = gymnasium.make(ENV_ID, condition=condition, duration=duration,
                          reward_scales=env.reward_scales)
    p, motion, n = env.params, env.trajectory, env.n_samples
    zero = np.zeros(2)
    policy = zero_policy(env.observer.names, np.ones(env.observer.size))

    def episode(e) -> None:  # noqa: ANN001 - an env or its wrapper
        e.reset(seed=p.sensors.seed)
        for _ in range(n):
            e.step(zero)

    def steps_only() -> float:
        env.reset(seed=p.sensors.seed)
        start = time.process_time()
        for _ in range(n):
            env.step(zero)
        return time.process_time() - start

    cases = {
        "env": lambda: _cpu(lambda: episode(env)),
        "env steps only": steps_only,
        "env via gymnasium.make": lambda: _cpu(lambda: episode(made)),
        "loop (rigid)": lambda: _cpu(lambda: simulate(p, motion, env.duration,
                                                      plant=env.plant)),
        "loop (sensors and a damper in it)": lambda: _cpu(lambda: simulate(
            p, motion, env.duration, plant=env.plant,
            damper=PolicyDamper(p, env.sample_time, policy=policy))),
    }
    for fn in cases.values():  # warm-up: imports, compiled kernels, caches
        fn()
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(rounds):
        for name, fn in cases.items():
            times[name].append(fn() / n)
    env.close()
    made.close()
    return EnvBench(condition, n, {k: tuple(v) for k, v in times.items()}, cpu_model(),
                    os.getloadavg())


def env_bench_lines(b: EnvBench) -> list[str]:
    """The report: per-sample CPU medians and the ratios to the batch loop."""
    out = [f"bench --env: {b.condition}, {b.samples} samples an episode, "
           f"{len(b.times['env'])} rounds in turn; CPU {b.cpu}; load average "
           f"{b.load[0]:.2f} {b.load[1]:.2f} {b.load[2]:.2f}"]
    for name in b.times:
        out.append(f"  {name:<36} {b.median(name) * 1e6:8.1f} us per sample (median CPU)")
    for name in ("env", "env steps only", "env via gymnasium.make"):
        out.append(f"  {name} / loop (rigid): {b.ratio(name, 'loop (rigid)'):.2f}; / loop "
                   f"(sensors and a damper in it): "
                   f"{b.ratio(name, 'loop (sensors and a damper in it)'):.2f} (median of "
                   f"paired rounds; issue 36's bound: 1.2)")
    return out
