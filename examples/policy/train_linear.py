"""Train a linear damper policy in the Gymnasium environment with CMA-ES, save it, read it.

    pip install 'repro[rl]'          # cma, the optimiser (an optional extra)
    python examples/policy/train_linear.py [--generations 30] [--seed 1]

The policy maps the contest's deflection signal (the rope sensors' estimate through the dampers'
1 Hz high-pass, and its rate: ``delta_hp``, ``delta_dot_hp``) linearly to the damper's torque on
joints 2 and 3 (12 weights, no bias), ``a = W (scale * obs)`` with the NN damper's input scale
(``nn.input_scale``: order 1 for a 1 mm or 1 mrad vibration and its rate), clipped at the
motors' limits. CMA-ES (Hansen's ``cma``, seeded) maximises the mean return over the episodes of
``--train-seeds`` sensor-noise realisations (the contest's search realisations 0 .. n-1:
sensors.seed + i) in one contest condition; the environment's return is -(vibration ratio^2 +
error ratio^2) against rigid-body control (repro/env/platform_env.py), so the search trades the
two as the contest reads them. The best policy is saved as JSON beside this file
(``linear_policy.json``) and read on held-out realisations (the contest's holdout indices),
with the contest's metrics from the environment's last step.

``repro contest --condition "T1-fast, Kp 100" --damper
examples/policy/trained_policy.py:TrainedPolicy`` then places it in the contest (README.md,
"A Gymnasium environment").
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
#: The policy's observation: the contest's one deflection signal and its rate (SI).
OBSERVATION = ("delta_hp", "delta_dot_hp")


def episode_return(env, policy, seed: int) -> tuple[float, dict]:  # noqa: ANN001
    """The return of one episode and its last step's info."""
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        total += r
        if term or trunc:
            return total, info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--condition", default="T1-fast, Kp 100")
    ap.add_argument("--generations", type=int, default=30)
    ap.add_argument("--popsize", type=int, default=10)
    ap.add_argument("--sigma", type=float, default=2.0,
                    help="CMA-ES's initial step, N m per scaled unit (a 1 mm vibration: 2 N m, "
                         "a fiftieth of joint 2's limit)")
    ap.add_argument("--train-seeds", type=int, default=2, choices=range(1, 6),
                    help="noise realisations per evaluation (the contest's search ones, <= 5)")
    ap.add_argument("--holdout", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1, help="CMA-ES's seed")
    ap.add_argument("--out", type=Path, default=HERE / "linear_policy.json")
    args = ap.parse_args(argv)
    try:
        import cma
    except ImportError:
        print("error: the training example needs cma: pip install 'repro[rl]'", file=sys.stderr)
        return 2
    from repro.env import LinearPolicy, PlatformEnv

    start, cpu_start = time.perf_counter(), time.process_time()
    env = PlatformEnv(condition=args.condition, observation=OBSERVATION)
    base = env.params.sensors.seed
    scale = np.asarray(env.params.nn.input_scale, dtype=float)
    train = [base + i for i in range(args.train_seeds)]

    def make(x: np.ndarray) -> LinearPolicy:
        return LinearPolicy(OBSERVATION, np.asarray(x).reshape(2, 6), scale)

    def cost(x: np.ndarray) -> float:
        p = make(x)
        return -statistics.mean(episode_return(env, p, s)[0] for s in train)

    es = cma.CMAEvolutionStrategy(np.zeros(12), args.sigma,
                                  {"seed": args.seed, "popsize": args.popsize, "verbose": -9})
    for g in range(args.generations):
        xs = es.ask()
        es.tell(xs, [cost(x) for x in xs])
        print(f"generation {g + 1:3d}: best return {-es.result.fbest:.4f} "
              f"(rigid-body control: {-cost(np.zeros(12)):.4f})" if g == 0 else
              f"generation {g + 1:3d}: best return {-es.result.fbest:.4f}", flush=True)
    trained, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    best = es.result.xbest
    # the contest's held-out realisations: indices 5 .. 5 + holdout - 1 (contest.toml's
    # realisations = 5 are the search's), never trained on
    holdout = [base + 5 + i for i in range(args.holdout)]
    infos = [episode_return(env, make(best), s)[1] for s in holdout]
    stable = [i for i in infos if i.get("status") == "ok"]
    about = {"trained_by": "examples/policy/train_linear.py", "condition": args.condition,
             "optimiser": f"cma {cma.__version__} CMA-ES, seed {args.seed}, popsize "
                          f"{args.popsize}, sigma {args.sigma}, {args.generations} generations",
             "train_noise_seeds": train, "cpu_s": round(cpu, 1),
             "best_train_return": -float(es.result.fbest)}
    path = LinearPolicy(OBSERVATION, np.asarray(best).reshape(2, 6), scale,
                        about=about).save(args.out)
    print(f"trained in {cpu:.1f} s of CPU ({trained:.1f} s wall; {args.generations} "
          f"generations of {args.popsize}, {args.train_seeds} episodes each); saved {path}")
    if stable:
        vr = statistics.median(i["vibration_ratio"] for i in stable)
        er = statistics.median(i["error_ratio"] for i in stable)
        print(f"held out ({len(holdout)} noise seeds {holdout[0]}..{holdout[-1]}, "
              f"{len(stable)} stable): median vibration ratio to rigid {vr:.3f}, median error "
              f"ratio to rigid {er:.3f} (against rigid-body control's at sensors.seed)")
    else:
        print(f"held out: unstable on all {len(holdout)} seeds")
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
