"""Hyperparameters in rl-baselines3-zoo's YAML schema, read without ``eval``.

A file holds entries keyed by env id (``sb3_tennis/TennisJoint-v0``, ...) or by any other name;
``path.yml:NAME`` picks the entry ``NAME``, a bare ``path.yml`` the entry of the view's env id.
Keys are those rl_zoo3 reads (``n_timesteps``, ``policy``, ``policy_kwargs``, ``n_envs``,
``noise_type``, ``noise_std``, ``env_kwargs``, ``env_wrapper``, ``callback``, ``frame_stack``,
``normalize``) plus any argument of the algorithm's constructor. ``policy_kwargs`` strings such as
``"dict(net_arch=[256, 128], activation_fn=nn.ReLU)"`` are parsed by :func:`parse_expression`, which
accepts literals, ``dict(...)`` and torch activation names only.
"""

from __future__ import annotations

import ast
import importlib
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ZOO_KEYS = (
    "n_timesteps", "policy", "policy_kwargs", "n_envs", "noise_type", "noise_std", "env_kwargs",
    "env_wrapper", "vec_env_wrapper", "callback", "frame_stack", "normalize", "monitor_kwargs",
    "replay_buffer_class", "replay_buffer_kwargs",
)  # fmt: skip
UNSUPPORTED_KEYS = ("frame_stack", "normalize", "vec_env_wrapper", "monitor_kwargs")
ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "Identity")


def parse_expression(text: str) -> Any:
    """Evaluate an rl-zoo expression string safely: literals, lists, dicts, ``dict(k=v)`` and the
    torch activations ``nn.ReLU`` / ``th.nn.Tanh`` / ``torch.nn.ELU`` ... Anything else is refused."""
    import torch.nn as nn

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, (ast.List, ast.Tuple)):
            items = [ev(e) for e in node.elts]
            return items if isinstance(node, ast.List) else tuple(items)
        if isinstance(node, ast.Dict):
            return {ev(k): ev(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -ev(node.operand)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
            if node.args:
                raise ValueError(f"dict() takes keywords only in {text!r}")
            return {kw.arg: ev(kw.value) for kw in node.keywords}
        if isinstance(node, (ast.Attribute, ast.Name)):
            dotted = ast.unparse(node)
            name = dotted.rsplit(".", 1)[-1]
            if name in ACTIVATIONS and dotted in (name, f"nn.{name}", f"th.nn.{name}", f"torch.nn.{name}"):
                return getattr(nn, name)
        raise ValueError(
            f"cannot evaluate {ast.unparse(node)!r} in {text!r}: only literals, dict(...) and "
            f"activations {[f'nn.{a}' for a in ACTIVATIONS]} are allowed"
        )

    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as e:
        raise ValueError(f"cannot parse {text!r}: {e.msg}") from e
    return ev(tree.body)


def import_by_name(name: str) -> Any:
    """``"package.module.Name"`` -> the object (how rl_zoo3 names wrappers and callbacks)."""
    module, _, attr = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as e:
        raise ValueError(f"cannot import {name!r}: {e}") from e


def named_objects(spec: Any, key: str) -> list[tuple[Any, dict[str, Any]]]:
    """rl_zoo3's ``callback`` / ``env_wrapper`` forms: a name, a ``{name: kwargs}`` dict, or a list
    of those. Returns (class, kwargs) pairs."""
    if spec is None:
        return []
    out = []
    for item in spec if isinstance(spec, list) else [spec]:
        if isinstance(item, str):
            out.append((import_by_name(item), {}))
        elif isinstance(item, dict) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
            out.append((import_by_name(name), dict(kwargs or {})))
        else:
            raise ValueError(f"{key}: expected a class name or {{name: kwargs}}, got {item!r}")
    return out


def linear_schedule(initial: float):
    """rl_zoo3's ``lin_<value>``: from ``initial`` at the start to 0 at the end."""
    return lambda progress_remaining: progress_remaining * initial


@dataclass
class Hyperparams:
    """An entry, resolved: what the training command needs to build the model."""

    algo_kwargs: dict[str, Any]
    n_timesteps: int | None = None
    policy: str = "MlpPolicy"
    n_envs: int = 1
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_wrappers: list[tuple[Any, dict[str, Any]]] = field(default_factory=list)
    callbacks: list[tuple[Any, dict[str, Any]]] = field(default_factory=list)
    raw: dict[str, Any] = field(default_factory=dict)


def accepted_keys(algo_class: type) -> list[str]:
    params = set()
    for cls in algo_class.__mro__:
        if "__init__" in vars(cls):
            params |= {p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "env")}
            if not any(p.kind == p.VAR_KEYWORD for p in inspect.signature(cls.__init__).parameters.values()):
                break
    params = {p for p in params if not p.startswith("_")} - {"kwargs", "policy"}
    return sorted(set(ZOO_KEYS) | params)


def read_entry(spec: str | Path, default_key: str | None = None) -> tuple[str, dict[str, Any]]:
    """Read ``file.yml`` (the entry ``default_key``) or ``file.yml:NAME``. Returns (name, entry)."""
    spec = str(spec)
    path, key = spec, default_key
    if ":" in spec and not Path(spec).exists():
        path, key = spec.rsplit(":", 1)
    if not Path(path).is_file():
        raise ValueError(f"config file {path!r} does not exist")
    with open(path) as f:
        entries = yaml.safe_load(f) or {}
    if not isinstance(entries, dict):
        raise ValueError(f"config file {path!r} must map entry names to hyperparameters")
    if key not in entries:
        raise ValueError(f"config file {path!r} has no entry {key!r}; it has {sorted(entries)}")
    return key, dict(entries[key] or {})


def resolve(entry: dict[str, Any], algo_class: type, n_actions: int = 2) -> Hyperparams:
    """Turn an rl-zoo entry into constructor kwargs, refusing keys nobody accepts. ``n_actions``
    sizes the ``noise_type`` noise, as rl_zoo3 does from the env's action space (4 on the joint view)."""
    entry = dict(entry)
    accepted = accepted_keys(algo_class)
    unknown = sorted(set(entry) - set(accepted))
    if unknown:
        raise ValueError(
            f"unknown hyperparameter(s) {unknown} for {algo_class.__name__}; accepted: {accepted}"
        )
    unsupported = sorted(set(entry) & set(UNSUPPORTED_KEYS))
    if unsupported:
        raise ValueError(f"{unsupported} are rl_zoo3 keys that the Tennis views do not support")
    raw = dict(entry)
    hp = Hyperparams(algo_kwargs={}, raw=raw)
    hp.n_timesteps = int(float(entry.pop("n_timesteps"))) if "n_timesteps" in entry else None
    hp.policy = entry.pop("policy", "MlpPolicy")
    hp.n_envs = int(entry.pop("n_envs", 1))
    hp.env_kwargs = dict(entry.pop("env_kwargs", None) or {})
    hp.env_wrappers = named_objects(entry.pop("env_wrapper", None), "env_wrapper")
    hp.callbacks = named_objects(entry.pop("callback", None), "callback")
    for key in ("policy_kwargs", "replay_buffer_kwargs"):
        if isinstance(entry.get(key), str):
            entry[key] = parse_expression(entry[key])
    if isinstance(entry.get("replay_buffer_class"), str):
        entry["replay_buffer_class"] = import_by_name(entry["replay_buffer_class"])
    if isinstance(entry.get("train_freq"), list):
        entry["train_freq"] = tuple(entry["train_freq"])
    lr = entry.get("learning_rate")
    if isinstance(lr, str):
        kind, _, value = lr.partition("_")
        if kind != "lin":
            raise ValueError(f"learning_rate {lr!r}: expected a number or 'lin_<initial value>'")
        entry["learning_rate"] = linear_schedule(float(value))
    noise_type, noise_std = entry.pop("noise_type", None), entry.pop("noise_std", None)
    if noise_type is not None:
        entry["action_noise"] = make_action_noise(noise_type, float(noise_std), n_actions)
    hp.algo_kwargs = entry
    return hp


def make_action_noise(noise_type: str, std: float, n_actions: int, **ou_kwargs: float):
    """rl_zoo3's noise: ``normal`` or ``ornstein-uhlenbeck`` (SB3's defaults theta 0.15, dt 0.01,
    unless ``ou_kwargs`` say otherwise)."""
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    mean, sigma = np.zeros(n_actions), std * np.ones(n_actions)
    if "normal" in noise_type:
        return NormalActionNoise(mean, sigma)
    if "ornstein-uhlenbeck" in noise_type:
        return OrnsteinUhlenbeckActionNoise(mean, sigma, **ou_kwargs)
    raise ValueError(f"unknown noise_type {noise_type!r}; expected 'normal' or 'ornstein-uhlenbeck'")
