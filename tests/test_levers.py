"""benchmarks/levers.py: a variant is the default entry with its overrides, and a run is recorded."""

import csv

import pytest
import yaml

from benchmarks import levers


def test_a_variant_trains_the_base_entry_with_its_overrides(tmp_path, monkeypatch):
    calls = []

    def fake_train(setup, **kwargs):
        calls.append((setup, kwargs))
        return {"solved_at": 321, "episodes": 421, "env_steps": 9000, "timesteps": 18000,
                "gradient_steps": 36000, "wall_clock": 12.5, "best_mean": 0.61}  # fmt: skip

    monkeypatch.setattr(levers, "train", fake_train)
    row = levers.run_variant("full-2courts", 3, tmp_path, cap_episodes=50, cap_seconds=7)
    ((setup, kwargs),) = calls
    assert (setup.view, setup.algo, setup.obs, setup.seed) == ("shared", "ddpg", "full", 3)
    file, entry = setup.config.rsplit(":", 1)
    written = yaml.safe_load(open(file))[entry]
    base = levers.base_entry()
    assert written == {**base, "env_kwargs": {"n_courts": 2}} and "obs" not in written
    assert kwargs["out"] == tmp_path / "full-2courts" / "seed3"
    (cap,) = kwargs["callbacks"]
    assert (cap.episodes, cap.seconds) == (50, 7)
    assert row["solved_at"] == 321 and row["variant"] == "full-2courts"
    rows = list(csv.DictReader(open(tmp_path / "levers.csv")))
    assert rows == [{k: str(v) for k, v in row.items()}]


def test_an_unknown_variant_is_refused_with_the_known_ones(tmp_path):
    with pytest.raises(ValueError, match=r"unknown variant 'fast'.*'base'"):
        levers.run_variant("fast", 0, tmp_path, 10, 10)
