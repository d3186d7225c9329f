"""The shared view's VecEnv against SuperSuit's, side by side: speed and truncation.

    python benchmarks/views.py [--courts 1 8 64] [--seconds 2] [--rounds 4]

SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` turn the PettingZoo env into
an SB3 VecEnv with the same two rows per court; ``TennisSharedVecEnv`` steps the batched core
directly. Both get the same random actions, in ``--rounds`` alternating measurements each (ABBA
order, so that a drift in the machine's load hits both alike); the table gives the medians of VecEnv
steps and rows per second and their ratio. The line under it says whether a time-out reaches SB3
as ``TimeLimit.truncated``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import supersuit as ss

from sb3_tennis import tennis_v0
from sb3_tennis.wrappers import TennisSharedVecEnv


def supersuit_vec_env(n_courts: int, max_cycles: int = 1001):
    env = ss.pettingzoo_env_to_vec_env_v1(tennis_v0.parallel_env(max_cycles=max_cycles))
    return ss.concat_vec_envs_v1(env, n_courts, num_cpus=0, base_class="stable_baselines3")


def steps_per_second(vec, seconds: float) -> float:
    actions = np.random.default_rng(0).uniform(-1, 1, (16, vec.num_envs, 2)).astype(np.float32)
    vec.step(actions[0])
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        vec.step(actions[n & 15])
        n += 1
    return n / (time.perf_counter() - start)


def keeps_truncation(vec) -> bool:
    """Step a VecEnv built with max_cycles=2 twice, keeping the ball in the air: is the time-out
    reported as TimeLimit.truncated?"""
    vec.reset()
    infos = None
    for _ in range(2):
        _, _, dones, infos = vec.step(np.zeros((vec.num_envs, 2), np.float32))
    return bool(dones.all()) and all(info.get("TimeLimit.truncated", False) for info in infos)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--courts", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--seconds", type=float, default=2.0, help="per measurement")
    parser.add_argument("--rounds", type=int, default=4, help="measurements of each VecEnv")
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f"--rounds {args.rounds}: expected an integer >= 1")
    if min(args.courts) < 1:
        parser.error(f"--courts {min(args.courts)}: expected courts >= 1")
    if not args.seconds > 0:
        parser.error(f"--seconds {args.seconds:g}: expected seconds > 0")
    trunc_ss = keeps_truncation(supersuit_vec_env(1, max_cycles=2))
    trunc_ours = keeps_truncation(TennisSharedVecEnv(1, max_cycles=2))
    print("| courts | SuperSuit steps/s | TennisSharedVecEnv steps/s | ratio | rows/s (ours) |")
    print("|---:|---:|---:|---:|---:|")
    for n in args.courts:
        envs = {"theirs": supersuit_vec_env(n), "ours": TennisSharedVecEnv(n)}
        rates: dict[str, list[float]] = {"theirs": [], "ours": []}
        for env in envs.values():
            env.reset()
        for r in range(args.rounds):
            for name in ("theirs", "ours") if r % 2 == 0 else ("ours", "theirs"):
                rates[name].append(steps_per_second(envs[name], args.seconds))
        theirs, ours = (statistics.median(rates[k]) for k in ("theirs", "ours"))
        print(f"| {n} | {theirs:,.0f} | {ours:,.0f} | {ours / theirs:.1f} | {ours * 2 * n:,.0f} |")
    print(
        f"\ntime-out reported as TimeLimit.truncated: SuperSuit {trunc_ss}, TennisSharedVecEnv {trunc_ours}"
    )


if __name__ == "__main__":
    main()
