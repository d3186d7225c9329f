"""Environment throughput: one court through the PettingZoo API, and the batched core.

    python benchmarks/throughput.py [--seconds 2]

Random actions (drawn before timing), auto-reset on, compile time excluded. Prints a Markdown table
with the targets of the environment issue and each measurement's ratio to its target.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from sb3_tennis import TennisCourts, tennis_v0

TARGET_PETTINGZOO = 20_000  # steps/s, one court
TARGET_BATCHED_1024 = 1_000_000  # court-steps/s at N = 1024


def time_loop(fn, seconds: float) -> tuple[int, float]:
    """Call ``fn(i)`` until ``seconds`` have passed; returns (calls, elapsed)."""
    fn(0)  # warm-up (numba compilation, caches)
    calls, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        for _ in range(100):
            fn(calls)
            calls += 1
    return calls, elapsed


def pettingzoo_steps_per_second(seconds: float) -> float:
    env = tennis_v0.parallel_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = [
        {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.possible_agents} for _ in range(1024)
    ]

    def step(i: int) -> None:
        if not env.agents:
            env.reset()
        env.step(actions[i & 1023])

    calls, elapsed = time_loop(step, seconds)
    return calls / elapsed


def batched_court_steps_per_second(n_courts: int, seconds: float) -> float:
    courts = TennisCourts(n_courts, autoreset=True)
    courts.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (16, n_courts, 2, 2)).astype(np.float32)
    calls, elapsed = time_loop(lambda i: courts.step(actions[i & 15]), seconds)
    return calls * n_courts / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    args = parser.parse_args()
    if not args.seconds > 0:
        parser.error(f"--seconds {args.seconds:g}: expected seconds > 0")
    pz = pettingzoo_steps_per_second(args.seconds)
    rows = [("PettingZoo parallel API, 1 court", "steps/s", pz, TARGET_PETTINGZOO)]
    for n in (1, 64, 1024):
        target = TARGET_BATCHED_1024 if n == 1024 else None
        value = batched_court_steps_per_second(n, args.seconds)
        rows.append((f"batched core, N = {n}", "court-steps/s", value, target))
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print("| what | unit | measured | target | measured / target |")
    print("|---|---|---:|---:|---:|")
    for what, unit, value, target in rows:
        ratio = f"{value / target:.2f}" if target else ""
        print(f"| {what} | {unit} | {value:,.0f} | {f'{target:,}' if target else ''} | {ratio} |")


if __name__ == "__main__":
    main()
