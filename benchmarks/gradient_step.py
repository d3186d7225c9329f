"""The default's gradient step, as SB3 takes it, against two cheaper ways to take it, side by side.

    python benchmarks/gradient_step.py [--steps 100] [--rounds 8]

The model is the default entry's (``TennisShared-v0`` of ``zoo_configs/ddpg.yml``: course-style
DDPG, batch 128) on a replay buffer filled with random play, one torch thread. The contenders:

- SB3 as it is: the wall-clock of ``make train`` is almost all its ``train()``;
- the target networks' soft update (SB3's ``polyak_update``, one multiply and one add per tensor)
  taken as two multi-tensor operations (``torch._foreach_mul_``, ``torch._foreach_add_``): the
  same arithmetic, so the same weights bit for bit (checked);
- PyTorch's fused Adam (``optimizer_kwargs: {fused: true}``, which an entry can set) in place of
  its multi-tensor one: other rounding, so other weights.

Each round times ``train(steps)`` of every contender in turn (interleaved, so machine noise hits
them alike); the table gives medians over rounds, the ratio to SB3's, and whether the contender's
weights after every round are those of SB3's. The first contender is the reference.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch as th

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script: benchmarks/ is then not importable by itself
    sys.path.insert(0, str(ROOT))

from sb3_tennis.config import resolve  # noqa: E402
from sb3_tennis.train import Setup, algorithms, make_env  # noqa: E402


def foreach_polyak(params: Iterable[th.Tensor], target_params: Iterable[th.Tensor], tau: float) -> None:
    """SB3's ``polyak_update`` (``target * (1 - tau)``, then ``+ tau * param``) on all tensors at once."""
    with th.no_grad():
        targets = list(target_params)
        th._foreach_mul_(targets, 1 - tau)
        th._foreach_add_(targets, list(params), alpha=tau)


@contextmanager
def polyak(update: Any):
    """SB3's TD3 and DDPG ``train()`` with ``update`` as their soft update, inside only."""
    import stable_baselines3.td3.td3 as td3

    stock = td3.polyak_update
    td3.polyak_update = update
    try:
        yield
    finally:
        td3.polyak_update = stock


def model(optimizer_kwargs: dict[str, Any] | None = None, fill: int = 5000) -> Any:
    from stable_baselines3.common.logger import configure

    setup = Setup("shared", "ddpg")
    entry = dict(setup.entry()[1])
    hp = resolve(entry, algorithms()["ddpg"])
    kwargs = {k: v for k, v in hp.algo_kwargs.items() if k != "learning_starts"}
    if optimizer_kwargs:
        kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}), "optimizer_kwargs": optimizer_kwargs}
    env = make_env("shared", "local", hp, seed=0)
    algo = algorithms()["ddpg"](hp.policy, env, seed=0, learning_starts=fill, device="cpu", **kwargs)
    algo.learn(fill)  # random play into the replay buffer (no gradient step before learning_starts)
    algo.set_logger(configure(None, []))
    return algo


def weights(algo: Any) -> list[th.Tensor]:
    return [t.detach().clone() for t in algo.policy.state_dict().values()]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--steps", type=int, default=100, help="gradient steps per timing")
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--fill", type=int, default=5000, help="random court rows in the replay buffer")
    args = parser.parse_args(argv)
    for flag in ("steps", "rounds"):
        if getattr(args, flag) < 1:
            parser.error(f"--{flag} {getattr(args, flag)}: expected an integer >= 1")
    th.set_num_threads(1)
    from stable_baselines3.common.utils import polyak_update, set_random_seed

    contenders = {  # name: (model, soft update)
        "SB3 as it is": (model(fill=args.fill), polyak_update),
        "multi-tensor soft update": (model(fill=args.fill), foreach_polyak),
        "fused Adam": (model({"fused": True}, fill=args.fill), polyak_update),
    }
    times: dict[str, list[float]] = {name: [] for name in contenders}
    same: dict[str, bool] = dict.fromkeys(contenders, True)
    for r in range(args.rounds):
        for name, (algo, update) in contenders.items():
            set_random_seed(r)  # the same batches: SB3's replay buffer samples with numpy's global RNG
            with polyak(update):
                start = time.perf_counter()
                algo.train(gradient_steps=args.steps, batch_size=algo.batch_size)
                times[name].append((time.perf_counter() - start) / args.steps)
        reference = weights(next(iter(contenders.values()))[0])
        for name, (algo, _) in contenders.items():
            same[name] &= all(th.equal(a, b) for a, b in zip(reference, weights(algo)))
    base = statistics.median(next(iter(times.values())))
    print(f"default entry, {args.steps} gradient steps x {args.rounds} rounds, 1 thread")
    print("| gradient step | ms (median) | ratio to SB3's | the same weights as SB3's |")
    print("|---|---:|---:|---|")
    for name, ts in times.items():
        print(f"| {name} | {1000 * statistics.median(ts):.2f} | {statistics.median(ts) / base:.2f} | "
              f"{'yes' if same[name] else 'no'} |")  # fmt: skip


if __name__ == "__main__":
    main()
