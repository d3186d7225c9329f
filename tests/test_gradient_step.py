"""benchmarks/gradient_step.py: its cheaper soft update is SB3's arithmetic, and the table says so."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch as th
from stable_baselines3.common.utils import polyak_update

from benchmarks import gradient_step


def test_the_multi_tensor_soft_update_gives_sb3s_weights_bit_for_bit():
    gen = th.Generator().manual_seed(0)
    params = [th.randn(128, 24, generator=gen), th.randn(128, generator=gen), th.randn(1, 130, generator=gen)]
    targets = [th.randn(p.shape, generator=gen) for p in params]
    sb3, ours = [t.clone() for t in targets], [t.clone() for t in targets]
    for tau in (0.005, 0.001, 1.0):
        polyak_update(params, sb3, tau)
        gradient_step.foreach_polyak(params, ours, tau)
        assert all(th.equal(a, b) for a, b in zip(sb3, ours))
    assert not any(th.equal(a, b) for a, b in zip(targets, ours))  # it did move them


def test_the_table_compares_every_contender_on_the_same_batches(capsys):
    gradient_step.main(["--steps", "3", "--rounds", "2", "--fill", "300"])
    rows = {line.split(" | ")[0].strip("| "): line for line in capsys.readouterr().out.splitlines()}
    assert rows["SB3 as it is"].endswith("| 1.00 | yes |")
    assert rows["multi-tensor soft update"].endswith("| yes |")  # the same batches, the same arithmetic
    assert rows["fused Adam"].endswith("| no |")  # other rounding in Adam


@pytest.mark.parametrize(
    ("script", "flags", "message"),
    [
        ("gradient_step.py", ["--rounds", "0"], "--rounds 0: expected an integer >= 1"),
        ("maddpg_speed.py", ["--steps", "0"], "--steps 0: expected an integer >= 1"),
        ("views.py", ["--courts", "8", "0"], "--courts 0: expected courts >= 1"),
        ("throughput.py", ["--seconds", "-1"], "--seconds -1: expected seconds > 0"),
    ],
)
def test_the_timing_scripts_refuse_a_bad_flag_before_measuring(script, flags, message):
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, str(root / "benchmarks" / script), *flags],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and message in done.stderr and not done.stdout
