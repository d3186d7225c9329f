"""SB3 model files, replay buffers and VecNormalize statistics, read without running code from them.

An SB3 ``.zip`` keeps what JSON cannot hold (spaces, classes, noise, arrays) as pickles, and a
replay buffer is one pickle: unpickling may call any function the file names. Here they are read by
:class:`Unpickler`, which gives a file only numpy's arrays and random generators, torch's tensors
(their bytes read with ``torch.load(weights_only=True)``), ``deque``, ``OrderedDict``,
``torch.device``, and classes of the kinds a model is made of (:func:`safe_kinds`: numpy's scalar
types, policies, spaces, torch layers and optimisers, replay buffers, action noise, SB3's schedules
and ``TrainFreq``, ``VecNormalize`` and its statistics) from the trusted packages
(:data:`sb3_tennis.config.TRUSTED_PACKAGES`), torch, or modules imported already (a policy class of
your own: nothing new is imported). Anything else is refused, naming the item and what it names,
before any of it runs. The weights themselves SB3 reads with ``torch.load(weights_only=True)``.

:func:`load_model` is SB3's ``load`` with every pickled item read so; :func:`load_replay_buffer`
is ``model.load_replay_buffer``'s. Training runs, pretrained policies, exports and self-play
opponents load through them; inside :func:`sb3_reads_safely`, SB3's own ``load``,
``load_replay_buffer`` and ``VecNormalize.load`` do too (``python -m sb3_tennis.zoo``: rl_zoo3's
enjoy, record_video and ``--trained-agent``). A file you trust that holds more (a schedule written
as a Python function, a class of a package not imported) loads with SB3's own ``load``.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import sys
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

# numpy's arrays and scalars (protocols 2 to 5, numpy 1 and 2), and the functions torch's tensors
# are rebuilt with; the constructor classes below are callable too
ARRAY_GLOBALS = (("multiarray", "_reconstruct"), ("multiarray", "scalar"), ("numeric", "_frombuffer"))
SAFE_GLOBALS = {
    ("numpy", "dtype"),
    ("numpy", "ndarray"),
    *((f"numpy.{core}.{module}", name) for core in ("core", "_core") for module, name in ARRAY_GLOBALS),
    ("collections", "deque"),
    ("collections", "OrderedDict"),
    ("torch", "device"),
    ("torch._utils", "_rebuild_tensor_v2"),
    ("torch._utils", "_rebuild_parameter"),
}
RANDOM_MODULES = ("numpy.random._pickle", "numpy.random.bit_generator", "numpy.random._generator") + tuple(
    f"numpy.random._{name}" for name in ("pcg64", "mt19937", "philox", "sfc64")
)  # a space's random generator: numpy's generators and their states, nothing else
# items SB3's load builds anew from the others (OffPolicyAlgorithm._setup_model): left unread
REBUILT_ITEMS = ("lr_schedule",)


def _tensor_bytes(b: bytes) -> Any:
    """``torch.storage._load_from_bytes`` (how a pickled tensor keeps its storage), with
    ``weights_only=True``: torch's own reads it with ``weights_only=False``, which runs any code."""
    import torch as th

    return th.load(io.BytesIO(b), weights_only=True)


def safe_kinds() -> tuple[type, ...]:
    """The base classes a pickled class must derive from to be read (see the module's docstring)."""
    import gymnasium as gym
    import numpy as np
    import torch as th
    from stable_baselines3.common.buffers import BaseBuffer
    from stable_baselines3.common.noise import ActionNoise
    from stable_baselines3.common.policies import BaseModel
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule
    from stable_baselines3.common.vec_env import VecNormalize

    schedules = (FloatSchedule, LinearSchedule, ConstantSchedule, TrainFreq, TrainFrequencyUnit)
    models = (BaseModel, gym.spaces.Space, th.nn.Module, th.optim.Optimizer, BaseBuffer, ActionNoise)
    return (np.generic, *models, *schedules, VecNormalize, RunningMeanStd)


class Unpickler(pickle.Unpickler):
    """A pickle reader that looks up only what :mod:`sb3_tennis.safeload` allows."""

    def find_class(self, module: str, name: str) -> Any:
        from sb3_tennis.config import distrust

        if (module, name) in SAFE_GLOBALS or module in RANDOM_MODULES:
            return super().find_class(module, name)
        if (module, name) == ("torch.storage", "_load_from_bytes"):
            return _tensor_bytes
        reason = distrust(module)
        if reason is None or module in sys.modules or module.partition(".")[0] == "torch":
            obj = super().find_class(module, name)
            if isinstance(obj, type) and issubclass(obj, safe_kinds()):
                return obj
            raise pickle.UnpicklingError(f"{module}.{name} is not a class a model is made of")
        raise pickle.UnpicklingError(
            f"{module}.{name}: its module {reason}, and is not imported (a class of your own: import "
            "its module first, in Python)"
        )


def _read(raw: bytes, what: str) -> Any:
    try:
        return Unpickler(io.BytesIO(raw)).load()
    except pickle.UnpicklingError as e:
        raise ValueError(f"{what}: {e}; refused, unread (a file you trust loads with SB3's own load)") from e


def model_objects(path: str | Path, keys: tuple[str, ...] | None = None) -> dict[str, Any]:
    """The pickled items of the SB3 model file ``path``, for ``load``'s ``custom_objects``, each
    read by :class:`Unpickler` (only ``keys``, if given; the rest, and :data:`REBUILT_ITEMS`, are
    None). Raises ValueError naming an item that names anything else, and for a file that is no
    SB3 model."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (OSError, zipfile.BadZipFile, KeyError, json.JSONDecodeError) as e:
        raise ValueError(f"{str(path)!r} is no SB3 model file: {e}") from e
    objects: dict[str, Any] = {}
    for key, item in data.items():
        if isinstance(item, dict) and ":serialized:" in item:
            wanted = key not in REBUILT_ITEMS and (keys is None or key in keys)
            objects[key] = _read(base64.b64decode(item[":serialized:"]), key) if wanted else None
    return objects


def load_model(algo_class: type, path: str | Path, **kwargs: Any) -> Any:
    """``algo_class.load(path, **kwargs)`` with the file's pickled items read by :class:`Unpickler`
    (:func:`model_objects`; ``custom_objects`` in ``kwargs`` take precedence)."""
    objects = {**model_objects(path), **kwargs.pop("custom_objects", {})}
    return algo_class.load(path, custom_objects=objects, **kwargs)


def load_replay_buffer(model: Any, path: str | Path) -> None:
    """``model.load_replay_buffer(path)`` with the pickle read by :class:`Unpickler`."""
    from stable_baselines3.common.buffers import ReplayBuffer

    buffer = _read_file(path, "replay buffer")
    if not isinstance(buffer, ReplayBuffer):
        raise ValueError(f"{str(path)!r} holds a {type(buffer).__name__}, not a replay buffer")
    buffer.device = model.device  # as SB3's load_replay_buffer does
    model.replay_buffer = buffer


def _read_file(path: Any, what: str) -> Any:
    raw = path.read() if hasattr(path, "read") else Path(path).read_bytes()
    return _read(raw, f"{what} {str(path)!r}")


@contextmanager
def sb3_reads_safely() -> Iterator[None]:
    """Inside: SB3's ``BaseAlgorithm.load`` (the pickled items of a model file, as
    :func:`model_objects` reads them; ``custom_objects`` given to ``load`` take precedence),
    ``load_replay_buffer`` and ``VecNormalize.load`` read their files with :class:`Unpickler`,
    for code of others that calls them (rl_zoo3). Put back on exit."""
    from stable_baselines3.common import base_class, off_policy_algorithm
    from stable_baselines3.common.vec_env import VecNormalize

    load_zip, load_pkl = base_class.load_from_zip_file, off_policy_algorithm.load_from_pkl
    vec_normalize_load = VecNormalize.__dict__["load"]

    def load_from_zip_file(load_path: Any, load_data: bool = True, custom_objects: Any = None, **kw: Any):
        if load_data:
            custom_objects = {**model_objects(load_path), **(custom_objects or {})}
            if hasattr(load_path, "seek"):
                load_path.seek(0)
        return load_zip(load_path, load_data=load_data, custom_objects=custom_objects, **kw)

    def load_from_pkl(path: Any, verbose: int = 0) -> Any:
        return _read_file(path, "replay buffer")

    def load_vec_normalize(load_path: str, venv: Any) -> VecNormalize:
        stats = _read_file(load_path, "VecNormalize statistics")
        if not isinstance(stats, VecNormalize):
            raise ValueError(f"{load_path!r} holds a {type(stats).__name__}, not VecNormalize statistics")
        stats.set_venv(venv)
        return stats

    base_class.load_from_zip_file, off_policy_algorithm.load_from_pkl = load_from_zip_file, load_from_pkl
    VecNormalize.load = staticmethod(load_vec_normalize)
    try:
        yield
    finally:
        base_class.load_from_zip_file, off_policy_algorithm.load_from_pkl = load_zip, load_pkl
        VecNormalize.load = vec_normalize_load
