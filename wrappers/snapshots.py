"""Frozen snapshots of SB3 policies, the self-play opponents that need torch and SB3.

:class:`FrozenPolicy` is a deterministic, never-changing copy of a model's policy (or of a saved
model's); :class:`SelfPlayCallback` puts one of the learner into each self-play env's pool every
``every`` steps. The self-play env itself (:mod:`sb3_tennis.wrappers.selfplay`) imports neither
torch nor SB3: it imports this module only when it is given an SB3 model or a saved model.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis.callbacks import COUNT, check_arguments

POLICY_ITEMS = ("policy_class", "observation_space", "action_space", "policy_kwargs")


class FrozenPolicy:
    """A frozen copy of an SB3 policy, acting deterministically: its parameters never change,
    whatever the model it was copied from does next."""

    def __init__(self, policy: Any) -> None:
        self.policy = copy.deepcopy(policy).to("cpu")
        self.policy.set_training_mode(False)
        for p in self.policy.parameters():
            p.requires_grad_(False)
        self.observation_space = self.policy.observation_space
        self.action_space = self.policy.action_space

    @classmethod
    def from_model(cls, model: Any) -> FrozenPolicy:
        return cls(model.policy)

    @classmethod
    def load(cls, path: str | Path) -> FrozenPolicy:
        """The policy of a model saved with SB3's ``save`` (any algorithm), read without running code
        from the file (:mod:`sb3_tennis.safeload`, which reads only its :data:`POLICY_ITEMS`): a
        model of someone else's is safe to play."""
        from stable_baselines3.common.save_util import load_from_zip_file

        from sb3_tennis.safeload import model_objects

        try:
            objects = model_objects(path, POLICY_ITEMS)
            data, params, _ = load_from_zip_file(path, device="cpu", custom_objects=objects)
            policy = data["policy_class"](
                data["observation_space"],
                data["action_space"],
                lambda _: 0.0,
                **data.get("policy_kwargs", {}),
            )
            policy.load_state_dict(params["policy"])
        except Exception as e:  # a missing, truncated or foreign file
            raise ValueError(f"cannot load an SB3 policy from {str(path)!r}: {e}") from e
        return cls(policy)

    @th.no_grad()
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.policy.predict(obs, deterministic=True)[0]


class SelfPlayCallback(BaseCallback):
    """Every ``every`` steps, put a frozen snapshot of the learner into the pool of each
    self-play env (``env_method("add_opponent", ...)``), so that it plays its past selves.

    Name it in a zoo config as ``callback: - sb3_tennis.wrappers.selfplay.SelfPlayCallback:
    {every: 5000}`` (``sb3_tennis.wrappers.selfplay`` hands it out from this module when asked).
    ``snapshots`` counts the snapshots taken.
    """

    def __init__(self, every: int = 10_000, verbose: int = 0) -> None:
        super().__init__(verbose)
        check_arguments(type(self).__name__, every=(every, COUNT))
        self.every = int(every)
        self.snapshots = 0
        self._next = self.every

    def _on_training_start(self) -> None:
        """A model trained before (a resumed run: its pool of opponents was not saved) gets one
        snapshot of itself at once, and the next at the next multiple of ``every``."""
        if not self.training_env.has_attr("add_opponent"):
            raise ValueError(
                f"SelfPlayCallback needs the self-play view (its envs' add_opponent); "
                f"{type(self.training_env.unwrapped).__name__} has none"
            )
        if self.snapshots == 0 and self.num_timesteps >= self.every:
            self._snapshot()
        self._next = (self.num_timesteps // self.every + 1) * self.every  # counted anew after a reset

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            self._snapshot()
        return True

    def _snapshot(self) -> None:
        self.snapshots += 1
        self.training_env.env_method("add_opponent", FrozenPolicy.from_model(self.model))
        if self.verbose:
            print(f"self-play: snapshot {self.snapshots} at step {self.num_timesteps}")
