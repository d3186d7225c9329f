"""Independent learners: two SB3 models, one per racket, each playing a frozen copy of the other.

:class:`IndependentLearners` is a trainer with the surface of an SB3 model (``learn``,
``num_timesteps``, ``save``, ``load``), so that the training command has one path for every view.
It owns the schedule: alternating phases of ``phase_steps`` timesteps per learner (learner 0
first), and the opponent swaps between them, which take effect on each court at its next episode
boundary, never inside an episode.

The callbacks given to :meth:`IndependentLearners.learn` see one training: ``on_training_start``
and ``on_training_end`` once, ``num_timesteps`` the two learners' sum, and ``training_env``,
``locals`` and every other attribute of the model (``logger``, ``train_freq``, ``replay_buffer``,
...) those of the learner that is stepping.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback

from sb3_tennis.config import is_int
from sb3_tennis.views import PLAYERS


def check_phase_steps(phase_steps: int, train_freq: Any, n_envs: int) -> None:
    """Refuse phases that would overrun: SB3 collects whole rollouts of ``train_freq`` (an int, or
    ``(n, "step")``/``(n, "episode")`` as SB3 takes it) steps of ``n_envs`` envs."""
    n, unit = (train_freq, "step") if isinstance(train_freq, int) else train_freq
    if getattr(unit, "value", unit) == "step" and phase_steps % (int(n) * n_envs):
        raise ValueError(
            f"phase_steps {phase_steps}: expected a multiple of a learner's rollout (train_freq {n} x "
            f"{n_envs} envs = {int(n) * n_envs} timesteps), or each phase would overrun it"
        )


class _Phase(BaseCallback):
    """The callback of one learner's phase: forwards its steps to the trainer's callback, and puts
    the pending opponent on each court whose episode has just ended."""

    def __init__(self, trainer: IndependentLearners, index: int, outer: BaseCallback, share: int) -> None:
        super().__init__()
        self.trainer, self.index, self.outer, self.share = trainer, index, outer, share
        self.stopped = False

    def _on_training_start(self) -> None:
        # SB3's learn() plans this phase only: a learning-rate schedule would run its course in every
        # phase. The learner's share of the whole training is its plan (SB3 loops on its own count).
        self.model._total_timesteps = max(self.model._total_timesteps, self.share)

    def _on_rollout_start(self) -> None:
        self.outer.on_rollout_start()

    def _on_rollout_end(self) -> None:
        self.outer.on_rollout_end()

    def _on_step(self) -> bool:
        self.trainer._swap_at_episode_ends(self.index, self.locals.get("dones"))
        self.outer.update_locals(self.locals)
        if not self.outer.on_step():
            self.stopped = True
        return not self.stopped


class IndependentLearners:
    """Two learners, each in its own VecEnv (a fixed side against a frozen copy of the other).

    :param models: the two SB3 models, learner 0 playing ``player_0``.
    :param phase_steps: timesteps per learner per phase. A learner's phase ends when its own
        ``num_timesteps`` reaches the next multiple of it, so a resumed run goes on with the phase
        it stopped in.
    :param model_callbacks: per learner, the callbacks that act on that model (action noise,
        gradient steps, ...: an entry's ``callback`` list, one instance per learner); they are
        given to each of its phases' ``learn()``, as SB3 runs them for a model trained in several
        ``learn()`` calls. The callbacks of :meth:`learn` see the whole training instead.
    """

    names = PLAYERS
    OWN = ("models", "phase_steps", "model_callbacks", "current", "_pending", "_stale")

    def __init__(
        self,
        models: Sequence[BaseAlgorithm],
        phase_steps: int = 2_000,
        model_callbacks: Sequence[Sequence[BaseCallback]] = ((), ()),
    ) -> None:
        if len(models) != 2:
            raise ValueError(f"independent learners are two models, got {len(models)}")
        if not (is_int(phase_steps) and phase_steps >= 1):
            raise ValueError(f"phase_steps {phase_steps!r}: expected an integer >= 1")
        if len(model_callbacks) != 2:
            raise ValueError(f"model_callbacks: one list per learner (two), got {len(model_callbacks)}")
        for m in models:
            check_phase_steps(phase_steps, m.train_freq, m.n_envs)
        self.models = list(models)
        self.phase_steps = int(phase_steps)
        self.model_callbacks = [list(c) for c in model_callbacks]
        self.current = 0  # the learner whose phase it is
        self._pending: list[Any] = [None, None]  # the opponent each learner's courts take next
        self._stale: list[set[int]] = [set(), set()]  # ... on these courts, at their episode's end

    @property
    def num_timesteps(self) -> int:
        return sum(int(m.num_timesteps) for m in self.models)

    def _frozen(self, i: int) -> Any:
        from sb3_tennis.wrappers import FrozenPolicy

        return FrozenPolicy.from_model(self.models[1 - i])

    def _new_opponent(self, i: int) -> None:
        """A frozen copy of the other learner as learner ``i``'s opponent: at once where no episode
        is under way (its env is reset when learn() starts), else on each court's next serve."""
        env, opponent = self.models[i].get_env(), self._frozen(i)
        if self.models[i]._last_obs is None:
            env.env_method("set_opponent", opponent)
            self._pending[i], self._stale[i] = None, set()
        else:
            self._pending[i], self._stale[i] = opponent, set(range(env.num_envs))

    def _swap_at_episode_ends(self, i: int, dones: np.ndarray | None) -> None:
        if not self._stale[i] or dones is None:
            return
        ended = [int(k) for k in np.flatnonzero(dones) if int(k) in self._stale[i]]
        if ended:  # the env has served its next ball: the new opponent plays it from its first step
            self.models[i].get_env().env_method("set_opponent", self._pending[i], indices=ended)
            self._stale[i].difference_update(ended)

    def _next_phase(self) -> tuple[int, int]:
        """Whose turn it is and how many timesteps are left in its phase."""
        done = [int(m.num_timesteps) // self.phase_steps for m in self.models]
        i = 0 if done[0] <= done[1] else 1
        return i, self.phase_steps - int(self.models[i].num_timesteps) % self.phase_steps

    def learn(
        self,
        total_timesteps: int,
        callback: BaseCallback | list[BaseCallback] | None = None,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = False,
        progress_bar: bool = False,
    ) -> IndependentLearners:
        """Train ``total_timesteps`` more timesteps (both learners together), phase by phase, until
        the budget is spent or a callback stops the training."""
        from tqdm.auto import tqdm

        if isinstance(callback, list):
            callback = CallbackList(callback)
        elif callback is None:
            callback = ConvertCallback(None)
        if reset_num_timesteps:
            for m in self.models:
                m.num_timesteps = 0
        end = self.num_timesteps + int(total_timesteps)
        callback.init_callback(self)  # type: ignore[arg-type]  (num_timesteps: the sum)
        callback.on_training_start(locals(), globals())
        bar = tqdm(total=end, initial=self.num_timesteps, disable=not progress_bar, desc="independent")
        try:
            while self.num_timesteps < end:
                i, steps = self._next_phase()
                steps = min(steps, end - self.num_timesteps)
                self._new_opponent(i)
                self.current = i
                m, before = self.models[i], self.num_timesteps
                phase = _Phase(self, i, callback, share=(end + 1 - i) // 2)
                target = int(m.num_timesteps) + steps
                m.learn(
                    steps,
                    callback=CallbackList([phase, *self.model_callbacks[i]]),
                    reset_num_timesteps=False,
                    tb_log_name=f"{tb_log_name}_player_{i}",
                )
                if not m._custom_logger:  # one logger (one TensorBoard writer) for all its phases
                    m.set_logger(m.logger)
                bar.update(self.num_timesteps - before)
                if phase.stopped or m.num_timesteps < target:  # a callback of the model stopped it
                    break
        finally:
            bar.close()
        callback.on_training_end()
        return self

    def __getattr__(self, name: str) -> Any:
        """What SB3 callbacks read from "the model" (``logger``, ``get_env()``, ``policy``,
        ``train_freq``, ``replay_buffer``, ...): the stepping learner's."""
        if name.startswith("__") or name in self.OWN or "current" not in self.__dict__:
            raise AttributeError(name)
        return getattr(self.models[self.current], name)

    def __setattr__(self, name: str, value: Any) -> None:
        """Only the trainer's own attributes: a value set on "the model" would reach no learner."""
        if name not in self.OWN:
            raise AttributeError(
                f"IndependentLearners has no {name!r} of its own: set it on a learner "
                f"(trainer.models[i].{name}), or give the callback that sets it in model_callbacks"
            )
        super().__setattr__(name, value)

    # --- saving ----------------------------------------------------------------------------------
    @classmethod
    def paths(cls, path: str | Path) -> list[Path]:
        """Where the learners are saved: ``model_player_0.zip`` and ``model_player_1.zip`` in the
        folder ``path``, or ``<stem>_player_0.zip`` and ``<stem>_player_1.zip`` beside it where
        ``path`` names a ``.zip`` file (what SB3's ``CheckpointCallback`` gives ``save``) that is not
        a folder."""
        path = Path(path)
        if path.suffix.lower() == ".zip" and not path.is_dir():
            return [path.with_name(f"{path.stem}_{name}.zip") for name in cls.names]
        return [path / f"model_{name}.zip" for name in cls.names]

    def save(self, path: str | Path) -> list[Path]:
        """Both learners, at :meth:`paths`."""
        paths = self.paths(path)
        for file, model in zip(paths, self.models):
            model.save(file)
        return paths

    def save_replay_buffer(self, path: str | Path) -> list[Path]:
        """Each learner's replay buffer, ``<path>_player_0.pkl`` and ``<path>_player_1.pkl`` (what
        SB3's ``CheckpointCallback(save_replay_buffer=True)`` calls)."""
        path = Path(path)
        stem = path.name.removesuffix(".pkl")
        paths = [path.with_name(f"{stem}_{name}.pkl") for name in self.names]
        for file, model in zip(paths, self.models):
            model.save_replay_buffer(file)
        return paths

    @classmethod
    def load(
        cls, path: str | Path, algo_class: type[BaseAlgorithm], envs: Sequence[Any], **kwargs: Any
    ) -> IndependentLearners:
        """The learners :meth:`save` wrote at ``path`` (a folder or a ``.zip`` name), on ``envs``
        (one per learner); ``kwargs`` as for the constructor."""
        from sb3_tennis.safeload import load_model

        files = cls.paths(path)
        models = [load_model(algo_class, file, env=env, device="cpu") for file, env in zip(files, envs)]
        return cls(models, **kwargs)
