"""One MADDPG gradient step for both agents against one SB3 TD3 gradient step, side by side.

    python benchmarks/maddpg_speed.py [--batch-size 256] [--net 256 256] [--steps 100]

Both train on the joint view's replay buffer (filled with random play) with the same batch size and
layer sizes, one torch thread. Each round times ``train(gradient_steps)`` of every contender in
turn (interleaved, so machine noise hits them alike); the table gives medians over rounds and
the ratio to TD3. The issue's target: MADDPG <= 1.5x TD3.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_tennis.maddpg import MADDPG
from sb3_tennis.wrappers import TennisJointEnv


def contenders(net: list[int], batch: int) -> dict[str, object]:
    env = make_vec_env(TennisJointEnv, n_envs=1, seed=0)
    kw = dict(batch_size=batch, learning_starts=batch, policy_kwargs=dict(net_arch=net), seed=0, device="cpu")
    models = {
        "SB3 TD3 (twin critics, policy_delay 2)": TD3("MlpPolicy", env, **kw),
        "MADDPG (1 critic per agent, policy_delay 1)": MADDPG("MlpPolicy", env, **kw),
        "MADDPG with TD3's actor schedule (policy_delay 2)": MADDPG("MlpPolicy", env, policy_delay=2, **kw),
        "MATD3 (2 critics per agent, smoothing, policy_delay 2)": MADDPG(
            "MlpPolicy", env, twin_critics=True, target_policy_noise=0.2, policy_delay=2, **kw
        ),
    }
    for model in models.values():
        model.learn(2 * batch)  # fills the buffer (random actions before learning_starts)
        model.set_logger(configure(None, []))
    return models


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--net", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--steps", type=int, default=100, help="gradient steps per timing")
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    for flag in ("steps", "rounds"):
        if getattr(args, flag) < 1:
            parser.error(f"--{flag} {getattr(args, flag)}: expected an integer >= 1")
    th.set_num_threads(1)
    models = contenders(args.net, args.batch_size)
    times: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(args.rounds):
        for name, model in models.items():
            start = time.perf_counter()
            model.train(gradient_steps=args.steps, batch_size=args.batch_size)
            times[name].append((time.perf_counter() - start) / args.steps)
    base = statistics.median(times[next(iter(models))])
    print(
        f"batch {args.batch_size}, layers {args.net}, {args.steps} gradient steps x {args.rounds} rounds, "
        "1 thread"
    )
    print("| algorithm | ms per gradient step (median) | ratio to TD3 |")
    print("|---|---:|---:|")
    for name, ts in times.items():
        print(f"| {name} | {1000 * statistics.median(ts):.2f} | {statistics.median(ts) / base:.2f} |")


if __name__ == "__main__":
    main()
