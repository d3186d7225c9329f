"""The registry of views: what each single-agent view of Tennis is, and how to build its SB3 VecEnv.

Every part of the project that depends on the view (the training command, rl_zoo3's entry point,
tuning, evaluation, the run folder, the benchmarks) reads it here, so a new view is one entry of
:data:`REGISTRY`. The records import neither torch nor SB3; :meth:`View.build` imports what it builds.

    >>> from sb3_tennis import views
    >>> views.get("joint").env_id
    'sb3_tennis/TennisJoint-v0'
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

OBS = ("local", "full")
PLAYERS = ("player_0", "player_1")
# The self-play env's opponent arguments, which the independent view's trainer sets (its opponents)
TRAINER_KWARGS = ("opponent", "pool_size", "sampling", "latest_prob")


@dataclass(frozen=True)
class View:
    """One view of the Tennis court for single-agent learners.

    :param name: the ``--view`` name.
    :param env_id: its Gymnasium id (zoo_configs/ entries are keyed by it).
    :param env_class: ``module:Class`` of the env that :meth:`build` makes: a ``gym.Env`` (one per
        ``n_envs``) or, with ``vec_env``, a VecEnv of its own.
    :param models: how many models a run of it trains (two: independent learners, one per racket).
    :param full_obs: whether it accepts ``obs="full"`` (48 floats per racket).
    :param gym_make: whether ``gym.make(env_id)`` builds it (a VecEnv or two learners cannot be built).
    :param n_actions: the size of a model's action (4: both rackets at once).
    :param vec_env: ``env_class`` is a VecEnv; ``n_envs`` and env wrappers do not apply (``n_courts`` does).
    :param what: one line for messages and help.
    """

    name: str
    env_id: str
    env_class: str
    models: int = 1
    full_obs: bool = True
    gym_make: bool = True
    n_actions: int = 2
    vec_env: bool = False
    what: str = ""

    @property
    def model_names(self) -> tuple[str, ...]:
        """The models' names in a run folder: ``""`` (model.zip) or the rackets (model_player_0.zip, ...)."""
        return ("",) if self.models == 1 else PLAYERS[: self.models]

    def env_type(self) -> type:
        module, _, name = self.env_class.partition(":")
        return getattr(importlib.import_module(module), name)

    def fixed_kwargs(self, obs: str, model: int) -> dict[str, Any]:
        """The env arguments the view sets itself for model ``model``."""
        fixed: dict[str, Any] = {"obs": obs}
        if self.models > 1:
            fixed["side"] = PLAYERS[model]
        return fixed

    def check_kwargs(self, env_kwargs: dict[str, Any], obs: str = "local", model: int = 0) -> None:
        """Refuse env_kwargs that the env does not take (read from its signature), naming the key."""
        params = inspect.signature(self.env_type().__init__).parameters
        taken = [n for n, p in params.items() if n != "self" and p.kind is p.POSITIONAL_OR_KEYWORD]
        fixed = self.fixed_kwargs(obs, model)
        trainer = TRAINER_KWARGS if self.models > 1 else ()
        accepted = [n for n in taken if n not in fixed and n not in trainer and n != "render_mode"]
        for key in env_kwargs:
            if key not in accepted:
                why = (
                    "set by the view itself"
                    if key in fixed
                    else "set by the independent learners: each plays a frozen copy of the other"
                    if key in trainer
                    else "training renders nothing (python -m sb3_tennis.video records a match)"
                    if key == "render_mode"
                    else "not an argument of it"
                )
                raise ValueError(
                    f"env_kwargs {key!r} of the {self.name} view ({self.env_class.split(':')[1]}): {why}; "
                    f"it takes {accepted}"
                )

    def check(self, obs: str) -> None:
        if obs not in OBS:
            raise ValueError(f"unknown obs {obs!r}; expected one of {list(OBS)}")
        if obs == "full" and not self.full_obs:
            takers = [v.name for v in REGISTRY.values() if v.full_obs]
            raise ValueError(f"obs='full' applies to the {', '.join(takers)} views, not {self.name!r}")

    def build(
        self,
        obs: str = "local",
        env_kwargs: dict[str, Any] | None = None,
        seed: int = 0,
        n_envs: int = 1,
        env_wrappers: Sequence[tuple[Callable[..., Any], dict[str, Any]]] = (),
        model: int = 0,
    ) -> Any:
        """The SB3 VecEnv that model ``model`` of a run trains on, seeded with ``seed``. Every key of
        ``env_kwargs`` is checked against the env's signature first."""
        self.check(obs)
        kwargs = dict(env_kwargs or {})
        self.check_kwargs(kwargs, obs, model)
        kwargs.update(self.fixed_kwargs(obs, model))
        env_type = self.env_type()
        if self.vec_env:
            if env_wrappers or n_envs != 1:
                raise ValueError(
                    f"the {self.name} view is a VecEnv of its own: no env_wrapper and no n_envs (use "
                    f"n_courts); got n_envs {n_envs} and {len(env_wrappers)} env wrapper(s)"
                )
            env = env_type(**kwargs)
            env.seed(seed)
            return env
        from stable_baselines3.common.env_util import make_vec_env

        def wrap(env: Any) -> Any:
            for wrapper, wrapper_kwargs in env_wrappers:
                try:
                    env = wrapper(env, **wrapper_kwargs)
                except TypeError as e:
                    raise ValueError(f"env_wrapper {wrapper.__name__} with {wrapper_kwargs}: {e}") from e
            return env

        try:
            return make_vec_env(env_type, n_envs=n_envs, seed=seed, env_kwargs=kwargs, wrapper_class=wrap)
        except TypeError as e:
            raise ValueError(f"bad env_kwargs {kwargs} for {env_type.__name__}: {e}") from e


REGISTRY: dict[str, View] = {
    v.name: v
    for v in (
        View(
            "shared",
            "sb3_tennis/TennisShared-v0",
            "sb3_tennis.wrappers.shared:TennisSharedVecEnv",
            gym_make=False,
            vec_env=True,
            what="one model for both rackets, one VecEnv row per racket",
        ),
        View(
            "selfplay",
            "sb3_tennis/TennisSelfPlay-v0",
            "sb3_tennis.wrappers.selfplay:TennisSelfPlayEnv",
            what="one learner against frozen past selves",
        ),
        View(
            "independent",
            "sb3_tennis/TennisIndependent-v0",
            "sb3_tennis.wrappers.selfplay:TennisSelfPlayEnv",
            models=2,
            gym_make=False,
            what="two learners, each against a frozen copy of the other, in alternating phases",
        ),
        View(
            "joint",
            "sb3_tennis/TennisJoint-v0",
            "sb3_tennis.wrappers.joint:TennisJointEnv",
            full_obs=False,
            n_actions=4,
            what="one model acting for both rackets (48 floats in, 4 out)",
        ),
    )
}
BY_ENV_ID: dict[str, View] = {v.env_id: v for v in REGISTRY.values()}
DEFAULT = "shared"  # make train's view: the fastest measured (docs/benchmark.md)


def get(name: str) -> View:
    """The view named ``name``; a ValueError lists the names."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown view {name!r}; expected one of {list(REGISTRY)}") from None


def not_gym_message(env_id: str, algo: str = "ddpg") -> str:
    """Why ``gym.make`` cannot build the view ``env_id`` (one with ``gym_make`` False), and what to use."""
    if BY_ENV_ID[env_id].models > 1:
        return (
            f"{env_id} is two learners, each playing a frozen copy of the other in alternating "
            "phases: two models in one run, which rl_zoo3 (one model per run) cannot express. Train it "
            f"with the project's command, which reads the same entry: python -m sb3_tennis.train "
            f"--view independent --algo {algo} [--config zoo_configs/{algo}.yml]"
        )
    return (
        f"{env_id} is a VecEnv (two rows per court, one model for both rackets), not a gym.Env: "
        "gym.make cannot build it. Train, enjoy or record it with `python -m sb3_tennis.zoo "
        "train|enjoy|record_video ...`, or build sb3_tennis.wrappers.TennisSharedVecEnv yourself."
    )


def refuse_gym_make(env_id: str, **kwargs: Any) -> Any:
    """The entry point registered for a view that is not a Gymnasium env: it says what to use."""
    import gymnasium

    raise gymnasium.error.Error(not_gym_message(env_id))


def of_env_id(env_id: str) -> View | None:
    """The view registered under ``env_id`` (None: not a view of this project)."""
    return BY_ENV_ID.get(env_id)
