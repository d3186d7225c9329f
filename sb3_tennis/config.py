"""Hyperparameters in rl-baselines3-zoo's YAML schema, read without ``eval``.

A file holds entries keyed by env id (``sb3_tennis/TennisJoint-v0``, ...) or by any other name;
``path.yml:NAME`` picks the entry ``NAME``, a bare ``path.yml`` the entry of the view's env id.
Keys are those rl_zoo3 reads (``n_timesteps``, ``policy``, ``policy_kwargs``, ``n_envs``,
``noise_type``, ``noise_std``, ``env_kwargs``, ``env_wrapper``, ``callback``, ``frame_stack``,
``normalize``) plus any argument of the algorithm's constructor. ``policy_kwargs`` strings such as
``"dict(net_arch=[256, 128], activation_fn=nn.ReLU)"`` are parsed by :func:`parse_expression`, which
accepts literals, ``dict(...)`` and torch activation names only. ``callback``, ``env_wrapper`` and
``replay_buffer_class`` name classes by import path in a trusted package (:data:`TRUSTED_PACKAGES`);
the module is imported and the object must be a class of the key's kind (:func:`class_kinds`), or it
is refused before anything is called. A module of another package is refused before it is imported. Values of
the wrong type or range are refused with the key, the value and what it must be (``VALUE_RULES``).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
import math
import sys
from collections.abc import Callable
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
COMMAND_KEYS = {  # constructor arguments that the training command sets: an entry may not
    "env": "the view (--view)",
    "seed": "the run's seed (--seed)",
    "device": "the training command (cpu)",
    "verbose": "the training command",
    "tensorboard_log": "the run folder (its tb/)",
    "action_noise": "noise_type and noise_std, or an ActionNoiseCallback",
}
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
        if isinstance(node, ast.Dict) and None not in node.keys:  # a None key: **unpacking
            return {ev(k): ev(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            operand = ev(node.operand)
            if is_number(operand):
                return -operand
            raise ValueError(f"cannot negate {operand!r} in {text!r}: not a number")
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
            if node.args or any(kw.arg is None for kw in node.keywords):
                raise ValueError(f"dict() takes name=value keywords only in {text!r}")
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


# the packages a config may import a class from; and the project's own benchmarks/ (its callbacks)
TRUSTED_PACKAGES = ("sb3_tennis", "stable_baselines3", "sb3_contrib", "rl_zoo3", "gymnasium", "pettingzoo")
# modules of the trusted packages whose import runs a command (top-level code that parses the
# program's arguments, downloads, starts processes): never imported for a config. tests/test_training.py
# scans the installed packages for such modules and fails on one missing here.
COMMAND_MODULES = ("rl_zoo3.benchmark",)
PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _places(top: str) -> list[Path]:
    """The folders the package ``top`` is (or would be) imported from; nothing is imported."""
    if top in sys.modules:
        return [Path(p).resolve() for p in getattr(sys.modules[top], "__path__", [])]
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return []
    return [Path(p).resolve() for p in (spec.submodule_search_locations or [])] if spec else []


def _installed_places(top: str) -> list[Path]:
    """:func:`_places` with the working folder and the script's folder left out of the search: where
    the package is installed, not a folder of the same name that happens to lie beside the command."""
    script = Path(sys.argv[0]).resolve().parent if sys.argv and Path(sys.argv[0]).is_file() else None
    implicit = {Path.cwd().resolve(), script}
    saved = sys.path[:]
    sys.path[:] = [p for p in saved if p and Path(p).resolve() not in implicit]
    try:
        return _places(top)
    finally:
        sys.path[:] = saved


def distrust(module: str) -> str | None:
    """Why ``module`` may not be imported by a config (None: it lies in a trusted package), looked up
    without importing anything: a trusted name counts only where it is imported already or is the
    installed package (not a same-named folder beside the command), ``benchmarks`` only where it is
    this checkout's own."""
    top = module.partition(".")[0]
    if module in COMMAND_MODULES or module.rpartition(".")[2] == "__main__":
        return "is a command of its package, which its import would run"
    if top not in (*TRUSTED_PACKAGES, "benchmarks"):
        return f"is not in a package a config may import from: {', '.join(TRUSTED_PACKAGES)}"
    if top in sys.modules and top != "benchmarks":
        return None
    places = _places(top)
    expected = [PROJECT_ROOT / "benchmarks"] if top == "benchmarks" else _installed_places(top)
    if places and places == expected:
        return None
    found = ", ".join(map(str, places)) or "nowhere"
    return f"would import {top!r} from {found}, not from the installed package's {expected or 'nowhere'}"


def import_by_name(name: str) -> Any:
    """``"package.module.Name"`` -> the object (how rl_zoo3 names wrappers and callbacks). Only a
    module of :data:`TRUSTED_PACKAGES` is imported: importing any other would run its code."""
    module, _, attr = name.rpartition(".")
    reason = distrust(module)
    if reason is not None:
        raise ValueError(
            f"{name!r} {reason}; pass a class of your own in Python (model.learn(callback=...)), "
            "not by its name"
        )
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as e:
        raise ValueError(f"cannot import {name!r}: {e}") from e


def class_kinds() -> dict[str, tuple[type, str]]:
    """The keys that name a class, and the kind of class each accepts."""
    import gymnasium as gym
    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback

    return {
        "callback": (BaseCallback, "a subclass of stable_baselines3's BaseCallback"),
        "env_wrapper": (gym.Wrapper, "a subclass of gymnasium.Wrapper"),
        "replay_buffer_class": (ReplayBuffer, "a subclass of stable_baselines3's ReplayBuffer"),
    }


def import_class(name: Any, key: str) -> type:
    """The class ``name`` (a dotted import path) if it is of the kind ``key`` accepts; anything else is
    refused before it is called."""
    base, kind = class_kinds()[key]
    if not isinstance(name, str):
        raise ValueError(f"{key}: {name!r} is not a class name; {key} takes {kind}, named by its import path")
    try:
        obj = import_by_name(name)
    except ValueError as e:
        raise ValueError(f"{key}: {e}") from e
    if not (isinstance(obj, type) and issubclass(obj, base)):
        what = f"the class {obj.__name__}" if isinstance(obj, type) else f"a {type(obj).__name__}"
        raise ValueError(f"{key}: {name!r} is {what}, not {kind}")
    return obj


def named_objects(spec: Any, key: str) -> list[tuple[type, dict[str, Any]]]:
    """rl_zoo3's ``callback`` / ``env_wrapper`` forms: a name, a ``{name: kwargs}`` dict, or a list
    of those. Returns (class, kwargs) pairs, each class of the kind ``key`` accepts."""
    if spec is None:
        return []
    out = []
    for item in spec if isinstance(spec, list) else [spec]:
        if isinstance(item, str):
            out.append((import_class(item, key), {}))
        elif isinstance(item, dict) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
            if kwargs is not None and not isinstance(kwargs, dict):
                raise ValueError(f"{key}: the arguments of {name!r} must be a mapping, got {kwargs!r}")
            out.append((import_class(name, key), dict(kwargs or {})))
        else:
            raise ValueError(f"{key}: expected a class name or {{name: kwargs}}, got {item!r}")
    return out


# --- values -------------------------------------------------------------------------------------
def is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.number)) and not isinstance(v, bool) and math.isfinite(v)


def _is_learning_rate(v: Any) -> bool:
    if isinstance(v, str):
        kind, _, value = v.partition("_")
        try:
            return kind == "lin" and float(value) > 0 and math.isfinite(float(value))
        except ValueError:
            return False
    return is_number(v) and v > 0


def _is_train_freq(v: Any) -> bool:
    if isinstance(v, (list, tuple)):
        return len(v) == 2 and is_int(v[0]) and v[0] >= 1 and v[1] in ("step", "episode")
    return is_int(v) and v >= 1


def _at_least(low: int) -> Callable[[Any], bool]:
    return lambda v: is_int(v) and v >= low


# key -> (what it must be, the check); the keys rl_zoo3 and the off-policy algorithms here read
VALUE_RULES: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "n_timesteps": ("a whole number >= 1", lambda v: is_number(v) and v >= 1 and float(v).is_integer()),
    "n_envs": ("an integer >= 1", _at_least(1)),
    "policy": ("a policy name such as 'MlpPolicy'", lambda v: isinstance(v, str)),
    "policy_kwargs": ("a mapping or a 'dict(...)' string", lambda v: isinstance(v, (dict, str))),
    "env_kwargs": ("a mapping", lambda v: v is None or isinstance(v, dict)),
    "replay_buffer_kwargs": ("a mapping or a 'dict(...)' string", lambda v: isinstance(v, (dict, str))),
    "learning_rate": ("a number > 0 or 'lin_<number > 0>'", _is_learning_rate),
    "buffer_size": ("an integer >= 1", _at_least(1)),
    "learning_starts": ("an integer >= 0", _at_least(0)),
    "batch_size": ("an integer >= 1", _at_least(1)),
    "tau": ("a number in (0, 1]", lambda v: is_number(v) and 0 < v <= 1),
    "gamma": ("a number in [0, 1]", lambda v: is_number(v) and 0 <= v <= 1),
    "train_freq": ("an integer >= 1 or [n, 'step' | 'episode']", _is_train_freq),
    "gradient_steps": (
        "an integer >= 1, or -1 (one per env step)",
        lambda v: is_int(v) and (v >= 1 or v == -1),
    ),
    "n_steps": ("an integer >= 1", _at_least(1)),
    "noise_type": ("'normal' or 'ornstein-uhlenbeck'", lambda v: v in ("normal", "ornstein-uhlenbeck")),
    "noise_std": ("a number >= 0", lambda v: is_number(v) and v >= 0),
    "policy_delay": ("an integer >= 1", _at_least(1)),
    "target_policy_noise": ("a number >= 0", lambda v: is_number(v) and v >= 0),
    "target_noise_clip": ("a number >= 0", lambda v: is_number(v) and v >= 0),
    "stats_window_size": ("an integer >= 1", _at_least(1)),
    "optimize_memory_usage": ("true or false", lambda v: isinstance(v, bool)),
    "twin_critics": ("true or false", lambda v: isinstance(v, bool)),
    "share_actor": ("true or false", lambda v: isinstance(v, bool)),
}


def check_values(entry: dict[str, Any]) -> None:
    """Refuse a value of the wrong type or range, naming its key, the value and what it must be."""
    for key, value in entry.items():
        if key in VALUE_RULES and not VALUE_RULES[key][1](value):
            raise ValueError(f"{key}: {value!r} is not {VALUE_RULES[key][0]}")
    if "noise_type" in entry and "noise_std" not in entry:
        raise ValueError(f"noise_type {entry['noise_type']!r} needs noise_std (its standard deviation)")
    if "noise_std" in entry and "noise_type" not in entry:
        kinds = VALUE_RULES["noise_type"][0]
        raise ValueError(f"noise_std {entry['noise_std']!r} needs noise_type (its kind: {kinds})")


def check_policy_kwargs(policy_kwargs: dict[str, Any]) -> None:
    """``net_arch`` (a list of layer sizes, or a dict of such lists) and ``activation_fn`` (a torch
    module class) of a parsed ``policy_kwargs``."""
    import torch.nn as nn

    arch = policy_kwargs.get("net_arch")
    lists = list(arch.values()) if isinstance(arch, dict) else [arch]
    if "net_arch" in policy_kwargs and not all(
        isinstance(sizes, list) and all(is_int(n) and n >= 1 for n in sizes) for sizes in lists
    ):
        raise ValueError(
            f"policy_kwargs: net_arch {arch!r} is not a list of layer sizes (integers >= 1) or a dict "
            "of such lists (pi=..., qf=...)"
        )
    fn = policy_kwargs.get("activation_fn")
    if fn is not None and not (isinstance(fn, type) and issubclass(fn, nn.Module)):
        raise ValueError(
            f"policy_kwargs: activation_fn {fn!r} is not a torch activation class; write policy_kwargs "
            f'as a string, e.g. "dict(activation_fn=nn.ReLU)"'
        )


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
    params = {p for p in params if not p.startswith("_")} - {"kwargs", "policy"} - set(COMMAND_KEYS)
    return sorted(set(ZOO_KEYS) | params)


def packaged(path: str) -> str:
    """``zoo_configs/NAME.yml`` that is not in the working directory: the installed package's copy
    (so that the commands of the docs work from any folder). Any other path as it is."""
    parts = str(path).replace("\\", "/").split("/")  # as written: ./zoo_configs/... is this folder's
    if Path(path).exists() or len(parts) != 2 or parts[0] != "zoo_configs":
        return path
    from importlib import resources

    copy = Path(str(resources.files("sb3_tennis.zoo_configs").joinpath(parts[1])))
    return str(copy) if copy.is_file() else path


def read_entry(spec: str | Path, default_key: str | None = None) -> tuple[str, dict[str, Any]]:
    """Read ``file.yml`` (the entry ``default_key``) or ``file.yml:NAME``. Returns (name, entry)."""
    spec = str(spec)
    path, key = spec, default_key
    if ":" in spec and not Path(spec).exists():
        path, key = spec.rsplit(":", 1)
    path = packaged(path)
    if not Path(path).is_file():
        raise ValueError(f"config file {path!r} does not exist")
    try:
        with open(path) as f:
            entries = yaml.safe_load(f) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"config file {path!r} is not valid YAML: {e}") from e
    if not isinstance(entries, dict):
        raise ValueError(f"config file {path!r} must map entry names to hyperparameters")
    if key not in entries:
        raise ValueError(f"config file {path!r} has no entry {key!r}; it has {sorted(entries)}")
    if not isinstance(entries[key] or {}, dict):
        raise ValueError(
            f"entry {key!r} of config file {path!r} must map hyperparameter names to values, "
            f"got {entries[key]!r}"
        )
    return key, dict(entries[key] or {})


def resolve(entry: dict[str, Any], algo_class: type, n_actions: int = 2) -> Hyperparams:
    """Turn an rl-zoo entry into constructor kwargs, refusing keys nobody accepts. ``n_actions``
    sizes the ``noise_type`` noise, as rl_zoo3 does from the env's action space (4 on the joint view)."""
    entry = dict(entry)
    taken = sorted(set(entry) & set(COMMAND_KEYS))
    if taken:
        raise ValueError(f"{taken[0]}: not a key of an entry; it is set by {COMMAND_KEYS[taken[0]]}")
    accepted = accepted_keys(algo_class)
    unknown = sorted(set(entry) - set(accepted))
    if unknown:
        raise ValueError(
            f"unknown hyperparameter(s) {unknown} for {algo_class.__name__}; accepted: {accepted}"
        )
    unsupported = sorted(set(entry) & set(UNSUPPORTED_KEYS))
    if unsupported:
        raise ValueError(f"{unsupported} are rl_zoo3 keys that the Tennis views do not support")
    check_values(entry)
    raw = dict(entry)
    hp = Hyperparams(algo_kwargs={}, raw=raw)
    hp.n_timesteps = int(float(entry.pop("n_timesteps"))) if "n_timesteps" in entry else None
    hp.policy = entry.pop("policy", "MlpPolicy")
    aliases = getattr(algo_class, "policy_aliases", {})
    if aliases and hp.policy not in aliases:
        raise ValueError(
            f"policy: {hp.policy!r} is not a policy of {algo_class.__name__}; expected one of {list(aliases)}"
        )
    hp.n_envs = int(entry.pop("n_envs", 1))
    hp.env_kwargs = dict(entry.pop("env_kwargs", None) or {})
    hp.env_wrappers = named_objects(entry.pop("env_wrapper", None), "env_wrapper")
    hp.callbacks = named_objects(entry.pop("callback", None), "callback")
    for key in ("policy_kwargs", "replay_buffer_kwargs"):
        if isinstance(entry.get(key), str):
            try:
                entry[key] = parse_expression(entry[key])
            except ValueError as e:
                raise ValueError(f"{key}: {e}") from e
            if not isinstance(entry[key], dict):
                raise ValueError(f"{key}: {raw[key]!r} is not a mapping; write it as 'dict(...)'")
    check_policy_kwargs(entry.get("policy_kwargs") or {})
    if "replay_buffer_class" in entry:
        entry["replay_buffer_class"] = import_class(entry["replay_buffer_class"], "replay_buffer_class")
    if isinstance(entry.get("train_freq"), list):
        entry["train_freq"] = tuple(entry["train_freq"])
    lr = entry.get("learning_rate")
    if isinstance(lr, str):
        entry["learning_rate"] = linear_schedule(float(lr.partition("_")[2]))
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
    if noise_type == "normal":
        return NormalActionNoise(mean, sigma)
    if noise_type == "ornstein-uhlenbeck":
        return OrnsteinUhlenbeckActionNoise(mean, sigma, **ou_kwargs)
    raise ValueError(f"unknown noise_type {noise_type!r}; expected 'normal' or 'ornstein-uhlenbeck'")
