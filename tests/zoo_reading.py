"""What rl_zoo3's ``ExperimentManager`` and the project's loader make of one zoo entry, in a form that
compares with ``==`` (tests/test_zoo.py and tests/test_tune.py check that they agree)."""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.noise import ActionNoise

from sb3_tennis import views
from sb3_tennis.config import read_entry, resolve
from sb3_tennis.train import algorithms, build_callbacks, zoo_config_path
from sb3_tennis.zoo import SCHEDULE_KEYS, n_actions, registered


def _value(key: str, value: Any) -> Any:
    if key in SCHEDULE_KEYS:
        points = (1.0, 0.5, 0.0)
        return [float(value(p)) if callable(value) else float(value) for p in points]
    if isinstance(value, ActionNoise):
        state = {k: np.asarray(v).tolist() for k, v in vars(value).items() if v is not None}
        return type(value), state
    return value


def _wrapper_chain(wrap: Callable[[gym.Env], gym.Env] | None, env_id: str) -> list[tuple[type, dict]]:
    """The wrappers ``wrap`` puts on a fresh env of the view (outermost first), with their settings."""
    if wrap is None:
        return []
    base = (views.of_env_id(env_id) or views.get(views.DEFAULT)).env_type()()
    env, chain = wrap(base), []
    while env is not base and isinstance(env, gym.Wrapper):
        plain = {k: v for k, v in vars(env).items() if isinstance(v, (bool, int, float, str))}
        chain.append((type(env), plain))
        env = env.env
    return chain


def comparable(
    policy: Any,
    n_timesteps: Any,
    n_envs: Any,
    env_kwargs: dict[str, Any],
    algo_kwargs: dict[str, Any],
    callbacks: list[Any],
    wrap: Callable[[gym.Env], gym.Env] | None,
    env_id: str,
) -> dict[str, Any]:
    """An entry's reading in a form that compares with ``==``: schedules as their values at progress
    1, 0.5 and 0, action noise as its class and parameters, callbacks as their class and attributes,
    env wrappers as what they do to a fresh env."""
    return {
        "policy": policy,
        "n_timesteps": int(n_timesteps),
        "n_envs": int(n_envs),
        "env_kwargs": dict(env_kwargs or {}),
        "algo_kwargs": {k: _value(k, v) for k, v in algo_kwargs.items()},
        "callbacks": [(type(c), dict(vars(c))) for c in callbacks],
        "env_wrappers": _wrapper_chain(wrap, env_id),
    }


def rl_zoo3_reading(
    algo: str,
    env_id: str,
    conf_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    manager_class: type[ExperimentManager] = ExperimentManager,
) -> dict[str, Any]:
    """What rl_zoo3's ``ExperimentManager`` makes of the entry for ``env_id`` (or ``FILE:NAME`` with
    :class:`TennisExperimentManager`), with ``overrides`` as ``-params``: its own
    ``read_hyperparameters``, ``_preprocess_hyperparams`` and ``_preprocess_action_noise``."""
    from gymnasium import spaces

    conf = str(conf_file or zoo_config_path(algo))
    with registered(), contextlib.redirect_stdout(io.StringIO()):
        manager = manager_class(
            argparse.Namespace(), algo, env_id, log_folder=tempfile.gettempdir(),
            hyperparams=dict(overrides) if overrides else None, config=conf, verbose=0,
        )  # fmt: skip
        raw, saved = manager.read_hyperparameters()
        n_envs = raw.get("n_envs", 1)
        kwargs, wrap, callbacks, _ = manager._preprocess_hyperparams(raw)
        action_space = spaces.Box(-1.0, 1.0, (n_actions(env_id),), np.float32)
        kwargs = manager._preprocess_action_noise(
            kwargs, saved, argparse.Namespace(action_space=action_space)
        )
    policy = kwargs.pop("policy", "MlpPolicy")
    return comparable(
        policy, manager.n_timesteps, n_envs, manager.env_kwargs, kwargs, callbacks, wrap, env_id
    )


def project_reading(
    algo: str, env_id: str, conf_file: str | Path | None = None, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """What the project's loader (:func:`sb3_tennis.config.resolve`, as ``python -m sb3_tennis.train``
    uses it) makes of the same entry, in the same form as :func:`rl_zoo3_reading`."""
    _, entry = read_entry(conf_file or zoo_config_path(algo), env_id)
    entry.update(overrides or {})
    hp = resolve(entry, algorithms()[algo], n_actions(env_id))

    def wrap(env: gym.Env) -> gym.Env:
        for wrapper, kwargs in hp.env_wrappers:
            env = wrapper(env, **kwargs)
        return env

    return comparable(
        hp.policy, hp.n_timesteps, hp.n_envs, hp.env_kwargs, hp.algo_kwargs, build_callbacks(hp),
        wrap if hp.env_wrappers else None, env_id,
    )  # fmt: skip
