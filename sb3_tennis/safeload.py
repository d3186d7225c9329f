"""SB3 model files, replay buffers and VecNormalize statistics, read without running code from them.

An SB3 ``.zip`` keeps what JSON cannot hold (spaces, classes, noise, arrays) as pickles, and a
replay buffer is one pickle: unpickling may call any function the file names. Here they are read by
:class:`Unpickler`, which looks names up only in modules imported already (:data:`MODEL_MODULES`
are imported first; a policy class of your own: import its module first), imports nothing and
follows no dotted name. It calls only numpy's array helpers, ``deque``, ``OrderedDict``,
``torch.device``, enum lookups and its own stand-ins for numpy's dtypes (plain ones only) and random
generators (:data:`STAND_INS`). It makes, by ``__new__`` and then a plain dict of attributes that
hide no method, only the classes model data is made of (spaces, replay buffers, action noise, SB3's
schedules and ``TrainFreq``, ``VecNormalize`` and its statistics: :func:`_kinds`), and lets a file
name but not make policies and features extractors, ``torch.nn``'s layers, ``torch.optim``'s
optimisers and numpy's scalar types (:func:`_nameable`). It sets no state on a class or module and
fills only lists, deques, dicts and sets. Anything else, or a malformed file, is refused with a
ValueError naming the item and what it names, before any of it runs. The weights SB3 reads with
``torch.load(weights_only=True)``; the few items SB3 builds anew on load (:data:`REBUILT_ITEMS`)
are left unread.

:func:`load_model` is SB3's ``load`` with every pickled item read so; :func:`load_replay_buffer`
is ``model.load_replay_buffer``'s. Training runs, pretrained policies, exports, MADDPG's ``load``
and self-play opponents load through them; inside :func:`sb3_reads_safely`, SB3's own ``load``,
``load_replay_buffer`` and ``VecNormalize.load`` do too (``python -m sb3_tennis.zoo``: rl_zoo3's
enjoy, record_video and ``--trained-agent``). A file you trust that holds more (a schedule written
as a Python function, a class of a module not imported) loads with SB3's own ``load``.
"""

from __future__ import annotations

import base64
import enum
import functools
import importlib
import importlib.util
import io
import json
import pickle
import sys
import types
import warnings
import zipfile
from collections import OrderedDict, deque
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

# what a file may name by exact (module, name): numpy's bit generators and SeedSequence, deque,
# OrderedDict and torch.device; numpy's dtype, array helpers (protocols 2 to 5, numpy 1 and 2) and
# generator constructors go through this module's stand-ins (:data:`STAND_INS`)
BIT_GENERATORS = (
    ("pcg64", "PCG64"),
    ("pcg64", "PCG64DXSM"),
    ("mt19937", "MT19937"),
    ("philox", "Philox"),
    ("sfc64", "SFC64"),
)
ARRAY_GLOBALS = (("multiarray", "_reconstruct"), ("multiarray", "scalar"), ("numeric", "_frombuffer"))
SAFE_GLOBALS = {
    *((f"numpy.random._{module}", name) for module, name in BIT_GENERATORS),
    ("numpy.random.bit_generator", "SeedSequence"),
    ("collections", "deque"),
    ("collections", "OrderedDict"),
    ("torch", "device"),
}
# items SB3's load builds anew from the others (OffPolicyAlgorithm._setup_model, TD3's BatchNorm
# statistics): left unread
REBUILT_ITEMS = (
    "lr_schedule",
    *(f"{net}_batch_norm_stats{t}" for net in ("actor", "critic") for t in ("", "_target")),
)
# SB3's warning (its _setup_model) for n_steps beside a replay_buffer_class: moot where that class
# is its NStepReplayBuffer, set up with those n_steps
N_STEPS_IGNORED_WARNING = r"`n_steps=\d+` is ignored because a custom"
# where the classes a model is made of live: imported before a file is read, since a file's own
# names are only looked up in modules imported already, never imported
MODEL_MODULES = (
    "gymnasium.spaces",
    "stable_baselines3.common.buffers",
    "stable_baselines3.common.noise",
    "stable_baselines3.common.type_aliases",
    "stable_baselines3.common.utils",
    "stable_baselines3.common.vec_env",
    "stable_baselines3.td3.policies",
    "stable_baselines3.sac.policies",
    "sb3_tennis.policies",
    "sb3_tennis.callbacks",
    "sb3_tennis.maddpg",
)
OPTIONAL_MODEL_MODULES = ("sb3_contrib.crossq.policies", "sb3_contrib.tqc.policies")


def _dtype(obj: Any, align: bool = False, copy: bool = False) -> Any:
    import numpy as np

    return _plain(np.dtype(obj, align, copy))


def _plain(dtype: Any) -> Any:
    import numpy as np

    if not isinstance(dtype, np.dtype):
        dtype = np.dtype(dtype)
    if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
        raise pickle.UnpicklingError(
            f"dtype {dtype}: only plain (not object, structured or subarray) dtypes are read"
        )
    return dtype


@functools.cache
def _array_helper(name: str) -> Any:
    core = importlib.import_module("numpy._core" if importlib.util.find_spec("numpy._core") else "numpy.core")
    return getattr(core.multiarray if name != "_frombuffer" else core.numeric, name)


def _reconstruct(subtype: Any, shape: Any, dtype: Any) -> Any:
    """numpy's ``_reconstruct`` (an array before its state), for plain arrays of plain dtypes only."""
    import numpy as np

    if subtype is not np.ndarray:
        raise pickle.UnpicklingError(f"array type {subtype!r}: only numpy.ndarray is read")
    return _array_helper("_reconstruct")(subtype, shape, _plain(dtype))


def _scalar(dtype: Any, *args: Any) -> Any:
    """numpy's ``scalar`` (a numpy scalar from its bytes), for plain dtypes only."""
    return _array_helper("scalar")(_plain(dtype), *args)


def _frombuffer(buf: Any, dtype: Any, shape: Any, order: Any) -> Any:
    """numpy's ``_frombuffer`` (an array from protocol 5's buffer), for plain dtypes only."""
    return _array_helper("_frombuffer")(buf, _plain(dtype), shape, order)


def _seed_sequence(*_: Any) -> Any:
    """A generator's SeedSequence, only used to spawn children: a fresh one, its state unread
    (:meth:`Unpickler.load_build` skips it)."""
    import numpy as np

    return np.random.SeedSequence()


def _bit_generator(bit_generator: Any = "MT19937") -> Any:
    """numpy's ``__bit_generator_ctor``, which makes any class it is given: here one of numpy's."""
    import numpy as np

    known = [getattr(np.random, name) for _, name in BIT_GENERATORS]
    by_name = {c.__name__: c for c in known}
    cls = by_name.get(bit_generator) if isinstance(bit_generator, str) else bit_generator
    if cls not in known:
        raise pickle.UnpicklingError(f"bit generator {bit_generator!r}: expected one of {sorted(by_name)}")
    return cls()


def _generator(bit_generator: Any = "MT19937", bit_generator_ctor: Any = None) -> Any:
    """numpy's ``__generator_ctor``, with :func:`_bit_generator` whatever ctor the file names."""
    import numpy as np

    return np.random.Generator(
        bit_generator if isinstance(bit_generator, np.random.BitGenerator) else _bit_generator(bit_generator)
    )


STAND_INS = {
    ("numpy", "dtype"): _dtype,  # no object or structured dtypes: their bytes would be read as pointers
    **{
        (f"numpy.{core}.{module}", name): helper
        for core in ("core", "_core")
        for (module, name), helper in zip(ARRAY_GLOBALS, (_reconstruct, _scalar, _frombuffer))
    },
    ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"): _seed_sequence,
    ("numpy.random._pickle", "__bit_generator_ctor"): _bit_generator,
    ("numpy.random._pickle", "__generator_ctor"): _generator,
}


@functools.cache
def _kinds() -> tuple[tuple[type, ...], tuple[type, ...]]:
    """The classes a file may make (NEWOBJ, then their state as a plain dict) and the base classes
    of those it may only name (a policy's class, its features extractor, its activations and
    optimiser, numpy's scalar types): see the module's docstring."""
    import gymnasium as gym
    import numpy as np
    import torch as th
    from stable_baselines3.common.buffers import BaseBuffer
    from stable_baselines3.common.noise import ActionNoise
    from stable_baselines3.common.policies import BaseModel
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule
    from stable_baselines3.common.vec_env import VecNormalize

    for module in MODEL_MODULES + tuple(
        m for m in OPTIONAL_MODEL_MODULES if importlib.util.find_spec(m.split(".")[0])
    ):
        importlib.import_module(module)
    made = (gym.spaces.Space, BaseBuffer, ActionNoise, FloatSchedule, LinearSchedule, ConstantSchedule,
            TrainFreq, TrainFrequencyUnit, VecNormalize, RunningMeanStd)  # fmt: skip
    return made, (np.generic, BaseModel, BaseFeaturesExtractor, th.nn.Module, th.optim.Optimizer)


def _nameable(obj: type) -> bool:
    """A class a file may name but not make: a policy or features extractor of any module imported,
    torch's own layers and activations (``torch.nn.modules``) and optimisers, numpy's scalar types."""
    import numpy as np
    import torch as th
    from stable_baselines3.common.policies import BaseModel
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    module = obj.__module__
    return (
        issubclass(obj, (BaseModel, BaseFeaturesExtractor))
        or (issubclass(obj, th.nn.Module) and module.startswith("torch.nn.modules."))
        or (issubclass(obj, th.optim.Optimizer) and module.startswith("torch.optim."))
        or (issubclass(obj, np.generic) and module.partition(".")[0] == "numpy")
    )


class Unpickler(pickle._Unpickler):
    """A pickle reader that looks up only what :mod:`sb3_tennis.safeload` allows, in modules
    imported already (it imports nothing); calls only the functions of :data:`SAFE_GLOBALS` and
    :data:`STAND_INS` and enum lookups, and makes only the classes
    of :func:`_kinds` (with ``__new__``), whose state must be a dict of plain attribute names
    that shadow no method; sets no state on a class or module; fills only lists, deques, dicts and sets
    (the pure-Python reader, whose opcodes can be checked)."""

    def __init__(self, file: Any) -> None:
        super().__init__(file)
        self.callables: list[Any] = []  # what REDUCE may call: what find_class gave of these

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("numpy", "ndarray"):  # _reconstruct's first argument, never called
            import numpy as np

            return np.ndarray
        if (module, name) in SAFE_GLOBALS or (module, name) in STAND_INS:
            found = STAND_INS.get((module, name)) or getattr(importlib.import_module(module), name)
            self.callables.append(found)
            return found
        if "." in name or name.startswith("_"):
            raise pickle.UnpicklingError(f"{module}.{name}: not a name a model file holds")
        made, _ = _kinds()
        mod = sys.modules.get(module)
        if mod is None:
            raise pickle.UnpicklingError(
                f"{module}.{name}: its module is not imported (a class of your own: import its module "
                "first, in Python)"
            )
        obj = vars(mod).get(name)
        if isinstance(obj, type) and (issubclass(obj, made) or _nameable(obj)):
            if issubclass(obj, enum.Enum):  # TrainFrequencyUnit('step'): a lookup
                self.callables.append(obj)
            return obj
        raise pickle.UnpicklingError(f"{module}.{name} is not a class a model is made of")

    @staticmethod
    def _refuse(what: Any, why: str) -> None:
        name = f"{what.__module__}.{what.__qualname__}" if isinstance(what, type) else type(what).__name__
        raise pickle.UnpicklingError(f"{name}: {why}")

    def load_reduce(self) -> None:
        func = self.stack[-2]
        if not any(func is f for f in self.callables):
            made, _ = _kinds()
            named_only = isinstance(func, type) and not issubclass(func, made)
            self._refuse(func, "a model file names it, never makes one" if named_only else "not called")
        super().load_reduce()

    def _check_new(self, cls: Any) -> None:
        made, _ = _kinds()
        if not (isinstance(cls, type) and issubclass(cls, made)):
            self._refuse(cls, "a model file names it, never makes one")

    def load_newobj(self) -> None:
        self._check_new(self.stack[-2])
        super().load_newobj()

    def load_newobj_ex(self) -> None:
        self._check_new(self.stack[-3])
        super().load_newobj_ex()

    def load_build(self) -> None:
        import numpy as np

        inst, state = self.stack[-2], self.stack[-1]
        if isinstance(inst, (type, types.ModuleType)):
            raise pickle.UnpicklingError(f"state for {inst!r}: a file sets none on a class or module")
        if isinstance(inst, np.random.SeedSequence):  # the stand-in's: its state is not read
            self.stack.pop()
            return
        if isinstance(inst, np.dtype):
            plain = isinstance(state, tuple) and len(state) in (8, 9) and state[2:5] == (None, None, None)
            if not (plain and state[5] in (-1, inst.itemsize) and state[6] in (-1, inst.alignment)
                    and state[7] == inst.flags and (len(state) == 8 or state[8] is None)):  # fmt: skip
                raise pickle.UnpicklingError(f"dtype {inst}: its state is not a plain dtype's")
        elif isinstance(inst, np.random.BitGenerator):  # (its state's dict, its SeedSequence)
            if not (isinstance(state, tuple) and len(state) == 2 and isinstance(state[0], dict)
                    and isinstance(state[1], (np.random.SeedSequence, type(None)))):  # fmt: skip
                raise pickle.UnpicklingError(f"{type(inst).__name__}: its state is not a generator's")
        elif not isinstance(inst, np.ndarray):  # numpy checks an array's state itself
            self._check_attributes(inst, state)
        super().load_build()

    @staticmethod
    def _check_attributes(inst: Any, state: Any) -> None:
        import inspect

        if not isinstance(state, dict):
            raise pickle.UnpicklingError(
                f"{type(inst).__name__}: its state is a {type(state).__name__}, not a dict"
            )
        for key in state:
            if not isinstance(key, str) or key.startswith("__"):
                raise pickle.UnpicklingError(f"{type(inst).__name__}: attribute {key!r} refused")
            shadowed = inspect.getattr_static(type(inst), key, None)
            if callable(shadowed) or hasattr(shadowed, "__get__"):
                raise pickle.UnpicklingError(
                    f"{type(inst).__name__}: attribute {key!r} would hide its method"
                )

    def _check_target(self, target: Any, kinds: tuple[type, ...]) -> None:
        if type(target) not in kinds:
            self._refuse(target, f"a file fills only {', '.join(k.__name__ for k in kinds)}")

    def load_append(self) -> None:
        self._check_target(self.stack[-2], (list, deque))
        super().load_append()

    def load_appends(self) -> None:
        self._check_target(self.metastack[-1][-1], (list, deque))
        super().load_appends()

    def load_setitem(self) -> None:
        self._check_target(self.stack[-3], (dict, OrderedDict))
        super().load_setitem()

    def load_setitems(self) -> None:
        self._check_target(self.metastack[-1][-1], (dict, OrderedDict))
        super().load_setitems()

    def load_additems(self) -> None:
        self._check_target(self.metastack[-1][-1], (set,))
        super().load_additems()

    dispatch = dict(pickle._Unpickler.dispatch)  # type: ignore[attr-defined]
    for opcode, method in (
        (pickle.REDUCE, load_reduce), (pickle.NEWOBJ, load_newobj), (pickle.NEWOBJ_EX, load_newobj_ex),
        (pickle.BUILD, load_build), (pickle.APPEND, load_append), (pickle.APPENDS, load_appends),
        (pickle.SETITEM, load_setitem), (pickle.SETITEMS, load_setitems), (pickle.ADDITEMS, load_additems),
    ):  # fmt: skip
        dispatch[opcode[0]] = method
    # protocol 0 and 1 instances, extensions, persistent ids: no model file has them
    for opcode in (
        pickle.INST,
        pickle.OBJ,
        pickle.EXT1,
        pickle.EXT2,
        pickle.EXT4,
        pickle.PERSID,
        pickle.BINPERSID,
    ):
        dispatch.pop(opcode[0], None)


def _read(raw: bytes, what: str) -> Any:
    try:
        return Unpickler(io.BytesIO(raw)).load()
    except Exception as e:  # refused, or a malformed file
        raise ValueError(f"{what}: {e}; refused, unread (a file you trust loads with SB3's own load)") from e


def model_data(path: str | Path | io.BufferedIOBase) -> dict[str, Any]:
    """The JSON ``data`` of the SB3 model file ``path``, found as SB3's ``load`` finds it (``.zip``
    added where missing), its pickled items left as they are (``{":serialized:": ...}``). Raises
    ValueError for a file that is no SB3 model."""
    from stable_baselines3.common.save_util import open_path

    try:
        file = open_path(path, "r", verbose=0, suffix="zip")
        try:
            with zipfile.ZipFile(file) as z:
                return json.loads(z.read("data"))
        finally:
            if file is not path:  # opened here
                file.close()
    except (OSError, ValueError, zipfile.BadZipFile, KeyError) as e:
        raise ValueError(f"{str(path)!r} is no SB3 model file: {e}") from e


def model_objects(
    path: str | Path, keys: tuple[str, ...] | None = None, given: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The pickled items of the SB3 model file ``path``, for ``load``'s ``custom_objects``, each
    read by :class:`Unpickler` (only ``keys``, if given; the rest, and :data:`REBUILT_ITEMS`, are
    None), under the ``custom_objects`` already ``given`` (those items are not read). Raises
    ValueError naming an item that names anything else, and for a file that is no SB3 model."""
    given = given or {}
    objects: dict[str, Any] = {}
    for key, item in model_data(path).items():
        if isinstance(item, dict) and ":serialized:" in item:
            wanted = key not in REBUILT_ITEMS and key not in given and (keys is None or key in keys)
            objects[key] = _read(base64.b64decode(item[":serialized:"]), key) if wanted else None
    return {**objects, **given}


def load_model(algo_class: type, path: str | Path, **kwargs: Any) -> Any:
    """``algo_class.load(path, **kwargs)`` with the file's pickled items read by :class:`Unpickler`
    (:func:`model_objects`; ``custom_objects`` in ``kwargs`` take precedence)."""
    from stable_baselines3.common.buffers import NStepReplayBuffer

    objects = model_objects(path, given=kwargs.pop("custom_objects", None))
    buffer_class = objects.get("replay_buffer_class")
    with warnings.catch_warnings():
        if isinstance(buffer_class, type) and issubclass(buffer_class, NStepReplayBuffer):
            # SB3 set this class up from n_steps when the model was made, and load restores its
            # replay_buffer_kwargs (n_steps, gamma): its "n_steps is ignored" warning is moot here
            warnings.filterwarnings("ignore", message=N_STEPS_IGNORED_WARNING)
        return algo_class.load(path, custom_objects=objects, **kwargs)


def load_replay_buffer(model: Any, path: str | Path) -> None:
    """``model.load_replay_buffer(path)`` with the pickle read by :class:`Unpickler`."""
    from stable_baselines3.common.buffers import ReplayBuffer

    buffer = _read_file(path, ReplayBuffer, "a replay buffer")
    buffer.device = model.device  # as SB3's load_replay_buffer does
    model.replay_buffer = buffer


def _read_file(path: Any, kind: type, what: str) -> Any:
    """The pickle file (or open file) ``path`` read by :class:`Unpickler`, refused unless it holds a
    ``kind`` (``what``, in the error)."""
    raw = path.read() if hasattr(path, "read") else Path(path).read_bytes()
    obj = _read(raw, f"{what} {str(path)!r}")
    if not isinstance(obj, kind):
        raise ValueError(f"{str(path)!r} holds a {type(obj).__name__}, not {what}")
    return obj


@contextmanager
def sb3_reads_safely() -> Iterator[None]:
    """Inside: SB3's ``BaseAlgorithm.load`` (the pickled items of a model file, as
    :func:`model_objects` reads them; ``custom_objects`` given to ``load`` take precedence),
    ``load_replay_buffer`` and ``VecNormalize.load`` read their files with :class:`Unpickler`,
    for code of others that calls them (rl_zoo3). Put back on exit."""
    from stable_baselines3.common import base_class, off_policy_algorithm
    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.vec_env import VecNormalize

    load_zip, load_pkl = base_class.load_from_zip_file, off_policy_algorithm.load_from_pkl
    vec_normalize_load = VecNormalize.__dict__["load"]

    def load_from_zip_file(load_path: Any, load_data: bool = True, custom_objects: Any = None, **kw: Any):
        if load_data:
            custom_objects = model_objects(load_path, given=custom_objects)
            if hasattr(load_path, "seek"):
                load_path.seek(0)
        return load_zip(load_path, load_data=load_data, custom_objects=custom_objects, **kw)

    def load_from_pkl(path: Any, verbose: int = 0) -> Any:
        return _read_file(path, ReplayBuffer, "a replay buffer")

    def load_vec_normalize(load_path: str, venv: Any) -> VecNormalize:
        stats = _read_file(load_path, VecNormalize, "VecNormalize statistics")
        stats.set_venv(venv)
        return stats

    base_class.load_from_zip_file, off_policy_algorithm.load_from_pkl = load_from_zip_file, load_from_pkl
    VecNormalize.load = staticmethod(load_vec_normalize)
    try:
        yield
    finally:
        base_class.load_from_zip_file, off_policy_algorithm.load_from_pkl = load_zip, load_pkl
        VecNormalize.load = vec_normalize_load
