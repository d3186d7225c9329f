"""rl_zoo3 for Tennis: what ``python -m rl_zoo3.train`` cannot express by itself, then rl_zoo3's own main.

    python -m sb3_tennis.zoo train --algo td3 --env sb3_tennis/TennisShared-v0
    python -m sb3_tennis.zoo enjoy --algo td3 --env sb3_tennis/TennisShared-v0 -f logs/ --no-render
    python -m sb3_tennis.zoo record_video --algo td3 --env sb3_tennis/TennisJoint-v0 -f logs/ -n 500
    python -m sb3_tennis.zoo train --algo ddpg --env sb3_tennis/TennisJoint-v0 \\
        --conf-file zoo_configs/ddpg.yml:seed-report

The arguments are rl_zoo3's (``python -m rl_zoo3.train --help``); runs are saved where rl_zoo3 saves
them (``<log folder>/<algo>/<env id with / as ->_<N>/``). The joint and self-play views are Gymnasium
envs: plain ``python -m rl_zoo3.train --gym-packages sb3_tennis ...`` runs them too. This entry point
adds, for the duration of the command:

- **algorithms**: every entry of :func:`sb3_tennis.train.algorithms` that ``rl_zoo3.utils.ALGOS``
  lacks (MADDPG) goes into ``ALGOS``, so ``--algo maddpg`` works in train, enjoy and record_video.
- **the shared view** (``sb3_tennis/TennisShared-v0``): a VecEnv with two rows per court, which no
  ``gym.make`` can return. rl_zoo3 builds every env in two places, ``ExperimentManager.create_envs``
  (training and evaluation) and ``rl_zoo3.utils.create_test_env`` (enjoy, record_video); for this one
  env id :class:`TennisExperimentManager` and :func:`create_test_env` build a
  :class:`~sb3_tennis.wrappers.TennisSharedVecEnv` instead (through the project's own
  :func:`sb3_tennis.train.make_env`, in a ``VecMonitor``) and leave everything else to rl_zoo3. The
  gym id (registered by ``import sb3_tennis``) explains this if ``gym.make`` is tried. Training runs
  ``env_kwargs.n_courts`` courts; enjoy and record_video play ``--n-envs`` rows (``--n-envs`` / 2
  courts; enjoy plays at least one court and prints each episode's Tennis score).
- **entries by name**: ``--conf-file FILE.yml:NAME`` trains the entry ``NAME`` (the seed report's
  ``seed-report``) on the ``--env`` given; rl_zoo3 itself only looks entries up by env id.
- **one schema**: every entry, after ``-params`` overrides, is checked by the project's loader
  (:func:`sb3_tennis.config.resolve`) before rl_zoo3 uses it: an unknown key is refused with a message
  that names it and the accepted ones, and ``policy_kwargs`` strings are parsed by
  :func:`sb3_tennis.config.parse_expression`, so rl_zoo3's ``eval`` never runs on a config file.
  (``-params`` values on the command line are still evaluated by rl_zoo3's argument parser.)
- **files read without running code**: rl_zoo3 reads a run's ``config.yml`` and ``args.yml`` with
  ``yaml.UnsafeLoader`` and its model with SB3's ``load`` (pickles); here the YAML files are read by
  :class:`ZooYamlLoader` (safe YAML and rl_zoo3's ``OrderedDict``), ``config.yml``'s strings that
  rl_zoo3 would ``eval`` or import (``normalize``, wrappers, callbacks) are checked, in the one read
  that gives rl_zoo3 its hyperparameters (:func:`get_saved_hyperparams`), and the model, replay
  buffer and VecNormalize files are read by :mod:`sb3_tennis.safeload`, so a run folder of someone
  else's can be enjoyed.
- ``--conf-file`` defaults to the project's ``zoo_configs/<algo>.yml`` for the Tennis env ids; an
  algorithm without one there (``--algo sac``) needs ``--conf-file``, rather than training on
  rl_zoo3's own defaults for that algorithm.

The independent view (``sb3_tennis/TennisIndependent-v0``) is two learners, each playing a frozen copy
of the other in alternating phases: two models in one run, which rl_zoo3 (one model per run) cannot
express. This entry point refuses it and names the project's command, which reads the same entry:
``python -m sb3_tennis.train --view independent``.

``tests/zoo_reading.py`` gives what rl_zoo3's ``ExperimentManager`` and the project's loader make of
the same entry, in one comparable form (``tests/test_zoo.py`` checks that they agree).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import runpy
import sys
import tempfile
from collections import OrderedDict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import rl_zoo3.enjoy
import rl_zoo3.train
import rl_zoo3.utils
import yaml
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

from sb3_tennis import views
from sb3_tennis.config import Hyperparams, named_objects, packaged, parse_expression, read_entry, resolve
from sb3_tennis.core import N_COURTS, check_courts
from sb3_tennis.safeload import sb3_reads_safely
from sb3_tennis.train import ENV_IDS, algorithms, check_train_freq, make_env, zoo_config_path

SHARED_ID, INDEPENDENT_ID, JOINT_ID = ENV_IDS["shared"], ENV_IDS["independent"], ENV_IDS["joint"]
NOT_GYM = [v.env_id for v in views.REGISTRY.values() if not v.gym_make]  # registered only to explain
ONE_MODEL = [v.env_id for v in views.REGISTRY.values() if v.models == 1]  # what rl_zoo3 can train
COMMANDS = ("train", "enjoy", "record_video")
SCHEDULE_KEYS = ("learning_rate",)  # the keys rl_zoo3 turns into schedules for DDPG/TD3-like algorithms


class ZooYamlLoader(yaml.SafeLoader):
    """rl_zoo3's ``config.yml`` and ``args.yml`` as ``yaml.safe_load`` reads YAML, plus the one Python
    tag rl_zoo3 writes into them (``!!python/object/apply:collections.OrderedDict``). rl_zoo3 reads
    them with ``yaml.UnsafeLoader``, which runs any Python a tag names; here another tag is refused."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[Any, Any]:
    if not isinstance(node, yaml.SequenceNode) or len(node.value) != 1:
        raise yaml.constructor.ConstructorError(
            None, None, "expected an OrderedDict of one list of pairs", node.start_mark
        )
    return OrderedDict(loader.construct_sequence(node, deep=True)[0])


ZooYamlLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)


def get_saved_hyperparams(
    stats_path: str, norm_reward: bool = False, test_mode: bool = False
) -> tuple[dict[str, Any], str | None]:
    """rl_zoo3's (the same hyperparameters and ``normalize_kwargs``), with a run's ``config.yml``
    read once as safe YAML and checked before it is used, where rl_zoo3 ``eval``s its ``normalize``
    string and imports the modules its ``env_wrapper``, ``vec_env_wrapper`` and ``callback`` name:
    ``normalize`` must be a bool, a mapping or a string :func:`sb3_tennis.config.parse_expression`
    reads as one, and the classes named those a config may name (``vec_env_wrapper`` none)."""
    if not os.path.isdir(stats_path):
        return {}, None
    config = Path(stats_path) / "config.yml"
    if not config.is_file():
        hyperparams: dict[str, Any] = {"normalize": (Path(stats_path) / "obs_rms.pkl").is_file()}
        parsed = hyperparams["normalize"]
    else:
        hyperparams = yaml.load(config.read_text(), Loader=ZooYamlLoader)
        try:
            if not isinstance(hyperparams, dict):
                raise ValueError(f"expected a mapping of hyperparameters, got {type(hyperparams).__name__}")
            normalize = hyperparams.setdefault("normalize", False)
            try:
                parsed = parse_expression(normalize) if isinstance(normalize, str) else normalize
            except ValueError as e:
                raise ValueError(f"normalize: {e}") from e
            if not (isinstance(normalize, bool) or isinstance(parsed, dict)):
                raise ValueError(f"normalize: {normalize!r} is not a bool, a mapping or a string of one")
            if hyperparams.get("vec_env_wrapper") is not None:
                raise ValueError("vec_env_wrapper: not a key of this project's entries")
            # a name outside the trusted packages: refused, unimported
            for key in ("env_wrapper", "callback"):
                named_objects(hyperparams.get(key), key)
        except ValueError as e:
            raise ValueError(f"{config}: {e}") from e
    normalize = hyperparams["normalize"]
    if normalize:  # as rl_zoo3 reads it (the string as parsed above, never evaluated)
        if isinstance(normalize, str):
            hyperparams["normalize_kwargs"] = {
                **parsed,
                **({"norm_reward": norm_reward} if test_mode else {}),
            }
        elif isinstance(normalize, dict):
            hyperparams["normalize_kwargs"] = normalize
        else:
            hyperparams["normalize_kwargs"] = {"norm_obs": normalize, "norm_reward": norm_reward}
    return hyperparams, stats_path


@contextlib.contextmanager
def registered() -> Iterator[list[str]]:
    """Inside: the project's algorithms in rl_zoo3's ``ALGOS``, and rl_zoo3 building the shared view
    (``rl_zoo3.train.ExperimentManager`` is :class:`TennisExperimentManager`, ``create_test_env`` is
    :func:`create_test_env`), a run's YAML files read by :class:`ZooYamlLoader` (its ``config.yml``
    checked by :func:`get_saved_hyperparams`) and its model, replay buffer and VecNormalize files by
    :func:`sb3_tennis.safeload.sb3_reads_safely`. Everything is put
    back on exit. Yields the algorithms added."""
    algos = rl_zoo3.utils.ALGOS  # the one dict that rl_zoo3's train, enjoy and record_video read
    added = [name for name in algorithms() if name not in algos]
    patches = [
        (rl_zoo3.train, "ExperimentManager", TennisExperimentManager),
        (rl_zoo3.enjoy, "create_test_env", create_test_env),
        (rl_zoo3.utils, "create_test_env", create_test_env),  # record_video imports it from here
        (yaml, "UnsafeLoader", ZooYamlLoader),  # how rl_zoo3 reads a run's config.yml and args.yml
        (rl_zoo3.enjoy, "get_saved_hyperparams", get_saved_hyperparams),
        (rl_zoo3.utils, "get_saved_hyperparams", get_saved_hyperparams),  # record_video's
    ]
    saved = [(module, name, getattr(module, name)) for module, name, _ in patches]
    try:
        for name in added:
            algos[name] = algorithms()[name]
        for module, name, value in patches:
            setattr(module, name, value)
        with sb3_reads_safely():
            yield added
    finally:
        for module, name, value in saved:
            setattr(module, name, value)
        for name in added:
            algos.pop(name, None)


def split_entry_spec(spec: str | None) -> tuple[str | None, str | None]:
    """``FILE.yml:NAME`` -> (FILE.yml, NAME); a plain file or module name -> (spec, None)."""
    if spec and ":" in spec and not Path(spec).exists():
        path, name = spec.rsplit(":", 1)
        if name and "/" not in name and "\\" not in name:
            return path, name
    return spec, None


def n_actions(env_id: str) -> int:
    view = views.of_env_id(env_id)
    return view.n_actions if view else 2


class TennisExperimentManager(ExperimentManager):
    """rl_zoo3's ExperimentManager, plus: the shared view, entries by name, the project's checks.

    Only three methods change, each calling rl_zoo3's own: :meth:`read_hyperparameters` (entries by
    name, then :func:`sb3_tennis.config.resolve` as a check, and ``policy_kwargs`` parsed without
    ``eval``), :meth:`_preprocess_hyperparams` (the shared view's ``n_envs`` is its row count, so
    that rl_zoo3's ``--eval-freq`` and ``--save-freq`` stay in timesteps) and :meth:`create_envs`
    (the shared view's VecEnv)."""

    entry_hp: Hyperparams | None = None

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        spec = self.config
        path, name = split_entry_spec(spec)
        if name is None:
            hyperparams, saved = super().read_hyperparameters()
        else:
            # rl_zoo3 finds an entry by env id: hand it the named entry under this run's env id.
            _, entry = read_entry(spec)
            print(f"Entry {name!r} of {path}, as the hyperparameters of {self.env_name.gym_id}")
            with tempfile.TemporaryDirectory() as tmp:
                self.config = os.path.join(tmp, f"{name}.yml")
                Path(self.config).write_text(yaml.safe_dump({self.env_name.gym_id: entry}))
                try:
                    hyperparams, saved = super().read_hyperparameters()
                finally:
                    self.config = spec
        self.entry_hp = resolve(hyperparams, rl_zoo3.utils.ALGOS[self.algo], n_actions(self.env_name.gym_id))
        self.check_entry(hyperparams)
        for key in ("policy_kwargs", "replay_buffer_kwargs"):
            if isinstance(hyperparams.get(key), str):
                hyperparams[key] = parse_expression(hyperparams[key])
        if isinstance(hyperparams.get("replay_buffer_class"), str):  # the class resolve() checked, not eval
            hyperparams["replay_buffer_class"] = self.entry_hp.algo_kwargs["replay_buffer_class"]
        return hyperparams, saved

    def check_entry(self, hyperparams: dict[str, Any]) -> None:
        """What ``python -m sb3_tennis.train`` checks beyond the schema, before rl_zoo3 makes its log
        folder: a budget, the view's env arguments (``--env-kwargs`` over the entry's) and a
        per-episode ``train_freq`` on one row only."""
        if "n_timesteps" not in hyperparams:
            if self.n_timesteps <= 0:
                raise ValueError("n_timesteps: the entry has none, and rl_zoo3 needs one (or -n N)")
            hyperparams["n_timesteps"] = self.n_timesteps
        view = views.of_env_id(self.env_name.gym_id)
        if view is None:
            return
        env_kwargs = {**(hyperparams.get("env_kwargs") or {}), **(self.env_kwargs or {})}
        obs = env_kwargs.pop("obs", "local")
        view.check(obs)
        view.check_kwargs(env_kwargs, obs)
        rows = hyperparams.get("n_envs", 1)
        if view.name == "shared":
            rows = 2 * check_courts(env_kwargs.get("n_courts", N_COURTS))
        check_train_freq(hyperparams.get("train_freq", 1), rows, view.name)

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]):
        out = super()._preprocess_hyperparams(hyperparams)
        if self.env_name.gym_id == SHARED_ID:
            self.n_envs = 2 * int(self.env_kwargs.get("n_courts", N_COURTS))
        if self._eval_env_kwargs_args is None:  # rl_zoo3 fixed these before it read the entry's
            self.eval_env_kwargs = {k: v for k, v in self.env_kwargs.items() if k != "n_courts"}
        return out

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        if self.env_name.gym_id != SHARED_ID:
            return super().create_envs(n_envs, eval_env, no_log)
        kwargs = dict(self.eval_env_kwargs if eval_env else self.env_kwargs)
        if eval_env:
            kwargs.setdefault("n_courts", n_envs)
        obs = kwargs.pop("obs", "local")
        entry = self.entry_hp or Hyperparams(algo_kwargs={})
        hp = Hyperparams(
            algo_kwargs={}, n_envs=entry.n_envs, env_kwargs=kwargs, env_wrappers=entry.env_wrappers
        )
        env = make_env("shared", obs, hp, self.seed)  # the project's checks: n_courts, no n_envs, ...
        log_dir = None if eval_env or no_log else self.save_path
        return VecMonitor(env, os.path.join(log_dir, "0") if log_dir else None)


class PrintTennisScores(VecEnvWrapper):
    """Print each finished episode's Tennis score (the max over the two rackets)."""

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "episode_score" in info:
                print(f"Tennis episode score: {info['episode_score']:.2f} ({info['episode_length']} steps)")
        return obs, rewards, dones, infos


_rl_zoo3_create_test_env = rl_zoo3.utils.create_test_env


def create_test_env(
    env_id: str, n_envs: int = 1, stats_path: str | None = None, seed: int = 0, **kwargs: Any
):
    """rl_zoo3's ``create_test_env``, but for the shared view a :class:`TennisSharedVecEnv` of
    ``n_envs`` / 2 courts (at least one)."""
    hyperparams = dict(kwargs.get("hyperparams") or {})
    if "env_kwargs" in hyperparams:  # the run's config.yml: record_video reads only args.yml's
        kwargs["env_kwargs"] = {**(hyperparams.pop("env_kwargs") or {}), **(kwargs.get("env_kwargs") or {})}
        kwargs["hyperparams"] = hyperparams
    if env_id != SHARED_ID:
        return _rl_zoo3_create_test_env(env_id, n_envs, stats_path, seed, **kwargs)
    from sb3_tennis.wrappers import TennisSharedVecEnv

    env_kwargs = dict(kwargs.get("env_kwargs") or {})
    env_kwargs.pop("n_courts", None)  # training parallelism, not what enjoy plays
    render_mode = env_kwargs.pop("render_mode", None)
    if render_mode is None and kwargs.get("should_render", True):
        render_mode = "human"
    if render_mode not in (None, "rgb_array"):
        raise ValueError(
            f"the shared view renders rgb_array frames only, not {render_mode!r}: pass --no-render to "
            "enjoy, or record a video with `python -m sb3_tennis.zoo record_video`"
        )
    env = TennisSharedVecEnv(n_courts=max(1, n_envs // 2), render_mode=render_mode, **env_kwargs)
    env.seed(seed)
    return PrintTennisScores(env)


# --- the command --------------------------------------------------------------------------------
PEEKED = ("--algo", "--env", "--conf-file", "--n-envs", "--gym-packages")


def _peek(args: list[str]) -> tuple[argparse.Namespace, list[str]]:
    """The few rl_zoo3 options this entry point looks at, and the others, in order. An abbreviation
    of one of them (rl_zoo3 would take ``--conf`` for ``--conf-file``) is refused: unseen here, the
    default config would be added after it and win."""
    for arg in args:
        name = arg.split("=", 1)[0]
        if name.startswith("--") and (full := [o for o in PEEKED if o.startswith(name) and o != name]):
            raise ValueError(f"{name}: write {full[0]} in full")
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--algo", default="ppo")
    parser.add_argument("--env", default=None)
    parser.add_argument("-conf", "--conf-file", default=None)
    parser.add_argument("--n-envs", type=int, default=None)
    parser.add_argument("--gym-packages", nargs="+", default=[])
    return parser.parse_known_args(args)


def _without_option(args: list[str], option: str) -> list[str]:
    out, skipping = [], False
    for arg in args:
        if arg == option or arg.startswith(option + "="):
            skipping = arg == option
            continue
        if skipping and not arg.startswith("-"):
            continue
        skipping = False
        out.append(arg)
    return out


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        sys.exit(f"usage: python -m sb3_tennis.zoo {{{','.join(COMMANDS)}}} [rl_zoo3 arguments]\n\n{__doc__}")
    command, args = argv[0], argv[1:]
    try:
        opts, _ = _peek(args)
    except ValueError as e:
        sys.exit(f"error: {e}")
    if opts.env in NOT_GYM and opts.env not in ONE_MODEL:
        sys.exit(f"error: {views.not_gym_message(opts.env, opts.algo)}")
    if command == "train":
        path, name = split_entry_spec(opts.conf_file)
        if name is not None and opts.env is None:
            sys.exit(f"error: --conf-file {opts.conf_file} names an entry: choose its view with --env, "
                     f"one of {ONE_MODEL}")  # fmt: skip
        if path is not None and (found := packaged(path)) != path:  # zoo_configs/ from any folder
            args = _without_option(_without_option(args, "--conf-file"), "-conf")
            args += ["--conf-file", found if name is None else f"{found}:{name}"]
        if path is not None and Path(path).suffix in (".yml", ".yaml") and not Path(packaged(path)).is_file():
            sys.exit(f"error: config file {path!r} does not exist")
        optimize = any(a in ("-optimize", "--optimize", "--optimize-hyperparameters") for a in args)
        if optimize and opts.algo not in HYPERPARAMS_SAMPLER:
            sys.exit(f"error: rl_zoo3 has no search space for --algo {opts.algo} (it has one for "
                     f"{sorted(HYPERPARAMS_SAMPLER)}): use python tune.py --algo {opts.algo}")  # fmt: skip
        default_conf = zoo_config_path(opts.algo)
        if opts.conf_file is None and opts.env in ENV_IDS.values():
            if not default_conf.is_file():
                have = sorted(p.stem for p in default_conf.parent.glob("*.yml"))
                sys.exit(f"error: zoo_configs/ has no {opts.algo}.yml (it has {have}): rl_zoo3 would train "
                         f"{opts.env} on its own {opts.algo} defaults, made for other tasks. Give the "
                         "hyperparameters with --conf-file FILE[:ENTRY]")  # fmt: skip
            args += ["--conf-file", str(default_conf)]
    if command == "enjoy" and opts.env == SHARED_ID and (opts.n_envs or 1) < 2:
        args += ["--n-envs", "2"]  # one court: rl_zoo3's enjoy loop assumes one done flag per row
    if command == "record_video":  # it has no --gym-packages of its own: import them here
        for module in opts.gym_packages:
            importlib.import_module(module)
        args = _without_option(args, "--gym-packages")
    saved_argv = sys.argv
    try:
        with registered():
            sys.argv = [f"rl_zoo3.{command}", *args]
            if command == "train":
                rl_zoo3.train.train()
            elif command == "enjoy":
                rl_zoo3.enjoy.enjoy()
            else:
                runpy.run_module("rl_zoo3.record_video", run_name="__main__", alter_sys=False)
    except (ValueError, yaml.YAMLError) as e:  # a bad entry; a run's file that would run code
        sys.exit(f"error: {e}")
    finally:
        sys.argv = saved_argv


if __name__ == "__main__":
    main()
