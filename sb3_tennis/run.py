"""A run folder: its layout, atomic writes, the checkpoint (saved as a whole, verified on load) and
the scores file. Used by the training command, evaluate, tune.py and the benchmarks.

    RUN/
      run.yml              the setup and the hyperparameters, written before anything else
      scores.csv           one row per episode (flushed to disk at every checkpoint)
      scores.dropped.csv   rows recorded after the last checkpoint of a killed run, set aside on resume
      scores.png           the learning curve
      model.zip            the final model (model_player_0.zip, model_player_1.zip: a view of two models)
      summary.json         the counters where training stopped: episodes, court steps, timesteps,
                           gradient steps, wall-clock, solved_at, what stopped it, the machine
      tb/                  TensorBoard logs
      checkpoint/
        state.json         the manifest: counters, the generation's folder, each file's size and sha256
        000007/            the generation it names: model(s) and replay buffer(s)
      .train.lock          locked while a process trains the folder (Run.claimed): one at a time

A checkpoint is written as a whole: its files go into a new generation folder, are flushed to disk,
and only then does ``state.json``, replaced atomically, name them; the previous generation is deleted
after that. A kill at any moment leaves ``state.json`` naming a complete generation, and on resume
every file is checked against the sizes and hashes it records. The final models are written
atomically too (a temporary file renamed into place).
"""

from __future__ import annotations

import csv
import fcntl
import hashlib
import io
import itertools
import json
import os
import platform
import shutil
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO

import yaml

from sb3_tennis import views
from sb3_tennis.score import ScoreTracker

STATE_KEYS = ("timesteps", "env_steps", "episodes", "wall_clock")  # the counters of a checkpoint
MORE_STATE_KEYS = ("gradient_steps",)  # counters of newer checkpoints (an older one lacks them)


class CheckpointError(ValueError):
    """A checkpoint that is missing, incomplete or inconsistent: it is not resumed from."""


class RunBusy(ValueError):
    """The run folder is being trained by another process (:meth:`Run.claimed`)."""


def check_output(path: str | Path, flag: str, overwrite: bool = True, files: Sequence[str] = ()) -> Path:
    """An output of a command, checked before any work (``flag`` names it in messages): a file, or
    with ``files`` a folder that gets those files. The nearest existing folder it is made in must be
    one this process can write in; without ``overwrite``, a file that is there already is kept."""
    path = Path(path)
    if path.exists() and path.is_dir() != bool(files):
        raise ValueError(f"{flag} {str(path)!r}: expected {'a folder' if files else 'a file'}")
    start = path if files else path.parent
    made_in = next(p for p in (start, *start.parents) if p.exists())
    if not made_in.is_dir() or not os.access(made_in, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {str(path)!r}: {str(made_in)!r} is not a folder this process can write in")
    taken = [str(f) for f in ([path / n for n in files] if files else [path]) if f.exists()]
    if taken and not overwrite:
        raise ValueError(f"{flag}: {taken[0]!r} exists; give another {flag}, or --overwrite to replace it")
    return path


def machine(cpuinfo: str | Path = "/proc/cpuinfo") -> str:
    """The CPU and PyTorch build that trained, e.g. ``"AMD EPYC family 23 model 1, 2 cores, torch
    2.13.0+cpu AVX2"`` (the family and model, where ``/proc/cpuinfo`` gives them, tell CPU
    generations apart that a virtual machine names alike).

    The same seed gives the same episodes on the same machine kind; across CPUs the gradient steps'
    floats differ (PyTorch's kernels and MKL pick code paths by CPU), so runs diverge. Every summary
    records it so that a number carries where it was measured."""
    import torch

    name = platform.processor() or platform.machine()
    try:  # the first CPU's fields; a virtual machine's "model name" alone may not tell generations apart
        with open(cpuinfo) as f:  # up to the first blank line, or the end of a file without one
            fields = (line.split(":", 1) for line in itertools.takewhile(str.strip, f) if ":" in line)
            info = {k.strip(): v.strip() for k, v in fields}
        name = info["model name"]
        if "cpu family" in info and "model" in info:
            name += f" family {info['cpu family']} model {info['model']}"
    except (OSError, KeyError):
        pass
    capability = torch.backends.cpu.get_cpu_capability()
    return f"{name}, {os.cpu_count()} cores, torch {torch.__version__} {capability}"


def cpu_of(machine_name: str | None) -> str:
    """The CPU of a :func:`machine` string (``"AMD EPYC"``); "" for none recorded."""
    return (machine_name or "").split(",")[0]


# --- writing files -------------------------------------------------------------------------------
def fsync_dir(folder: Path) -> None:
    """Make a folder's entries (a rename, a new file) durable."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_file(path: Path, write: Callable[[BinaryIO], Any]) -> None:
    """Create ``path`` with ``write(f)``, flushed to disk before returning. Every file of a run goes
    through here."""
    with open(path, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())


def atomic_write(path: Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` as one step: a reader (or a kill) sees the old file or the new one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write_file(tmp, lambda f: f.write(data))
    os.replace(tmp, path)
    fsync_dir(path.parent)


def digest(path: Path) -> dict[str, Any]:
    """Size and sha256 of a file, as the manifest records them."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return {"size": path.stat().st_size, "sha256": h.hexdigest()}


# --- the run folder ------------------------------------------------------------------------------
class Run:
    """A run folder (see the module docstring for its layout)."""

    def __init__(self, folder: str | Path) -> None:
        self.dir = Path(folder)
        self.run_yml = self.dir / "run.yml"
        self.scores_csv = self.dir / "scores.csv"
        self.dropped_csv = self.dir / "scores.dropped.csv"
        self.scores_png = self.dir / "scores.png"
        self.tb = self.dir / "tb"
        self.checkpoint = self.dir / "checkpoint"
        self.state_json = self.checkpoint / "state.json"
        self.summary_json = self.dir / "summary.json"
        self._setup: dict[str, Any] | None = None

    @staticmethod
    def model_file(folder: Path, name: str) -> Path:
        return Path(folder) / (f"model_{name}.zip" if name else "model.zip")

    @staticmethod
    def buffer_file(folder: Path, name: str) -> Path:
        return Path(folder) / (f"replay_buffer_{name}.pkl" if name else "replay_buffer.pkl")

    # --- setup -------------------------------------------------------------------------------
    def holds_run(self) -> bool:
        """Whether the folder holds (part of) a run: run.yml, scores, a checkpoint or a model."""
        return any(p.exists() for p in (self.run_yml, self.scores_csv, self.checkpoint, *self.model_files()))

    def model_files(self) -> list[Path]:
        """The names a run's final models may have, whatever its view (model.zip, model_player_i.zip)."""
        return [self.model_file(self.dir, name) for name in ("", *views.PLAYERS)]

    def describe(self) -> str:
        """What the folder holds, in a few words, for messages."""
        try:
            state = self.checkpoint_state()
            if state is None:
                return "a run without a checkpoint"
            trained = sum(state["timesteps"]) > 0 and all(p.is_file() for p in self.models())
            kind = "a trained run" if trained else "an unfinished run"
            tracker = ScoreTracker()
            if self.scores_csv.is_file():
                with open(self.scores_csv, newline="") as f:
                    for row in itertools.islice(csv.DictReader(f), int(state["episodes"])):
                        tracker.add(float(row["score"]))
        except (ValueError, KeyError, TypeError) as e:
            return f"a run that cannot be read ({e})"
        text = f"{kind} of {state['episodes']:,} episodes and {sum(state['timesteps']):,} timesteps"
        return text + (f", solved at episode {tracker.solved_at:,}" if tracker.solved else "")

    def refuse_if_taken(self, overwrite: bool = False) -> None:
        """Refuse a folder that holds a run for a new one, unless ``overwrite``."""
        if self.dir.exists() and not self.dir.is_dir():
            raise ValueError(f"run folder {str(self.dir)!r} is a file, not a folder")
        if self.holds_run() and not overwrite:
            raise ValueError(
                f"run folder {str(self.dir)!r} already holds {self.describe()}: continue it with "
                f"--resume {self.dir}, train into another --out, or replace it with --overwrite"
            )

    @contextmanager
    def claimed(self) -> Iterator[None]:
        """Hold the folder for this process while it trains: another process that tries to train
        it meanwhile (a second command with the same ``--out``, a second ``--resume``) is refused.
        An ``flock`` on ``.train.lock``, which ends with the block or with the process."""
        self.dir.mkdir(parents=True, exist_ok=True)
        with open(self.dir / ".train.lock", "w") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise RunBusy(
                    f"run folder {str(self.dir)!r} is being trained by another process: wait for it to "
                    "end, or train into another --out"
                ) from None
            yield

    def clear(self) -> None:
        """Delete the run's own files (the layout above) and nothing else, for a new run in its place."""
        for path in [
            self.run_yml,
            self.scores_csv,
            self.dropped_csv,
            self.scores_png,
            self.summary_json,
            *self.model_files(),
        ]:
            path.unlink(missing_ok=True)
        for folder in (self.checkpoint, self.tb):
            shutil.rmtree(folder, ignore_errors=True)

    def write_setup(self, doc: dict[str, Any]) -> None:
        """run.yml: ``{"setup": ..., "entry": ..., "hyperparams": ...}`` (and more keys if given)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        atomic_write(self.run_yml, yaml.safe_dump(doc, sort_keys=False).encode())
        self._setup = doc["setup"]

    def read(self) -> dict[str, Any]:
        """run.yml, checked to be readable."""
        if not self.run_yml.is_file():
            raise ValueError(f"{str(self.dir)!r} holds no run (no run.yml)")
        try:
            doc = yaml.safe_load(self.run_yml.read_text())
        except yaml.YAMLError as e:
            raise ValueError(f"{self.run_yml} is not valid YAML: {e}") from e
        if not isinstance(doc, dict) or not isinstance(doc.get("setup"), dict):
            raise ValueError(f"{self.run_yml} has no 'setup' mapping: it was not written by the training")
        return doc

    def setup(self) -> dict[str, Any]:
        """The ``setup`` of run.yml (view, algo, obs, seed, ...)."""
        if self._setup is None:
            self._setup = self.read()["setup"]
        return self._setup

    def view(self) -> views.View:
        """The run's view (:mod:`sb3_tennis.views`)."""
        return views.get(self.setup()["view"])

    @property
    def names(self) -> list[str]:
        """The models' names: one unnamed model, or player_0 and player_1 on a view of two models."""
        return list(self.view().model_names)

    def write_summary(self, summary: dict[str, Any]) -> None:
        """summary.json: the counters of the training, where it stopped (written at its end)."""
        atomic_write(self.summary_json, json.dumps(summary, indent=1).encode())

    def summary(self) -> dict[str, Any] | None:
        """summary.json (None: the training has not ended yet, or was killed)."""
        if not self.summary_json.is_file():
            return None
        return json.loads(self.summary_json.read_text())

    def models(self) -> list[Path]:
        """The final model files."""
        return [self.model_file(self.dir, name) for name in self.names]

    def save_models(self, models: Sequence[Any]) -> None:
        """The final models, each written atomically."""
        for path, model in zip(self.models(), models):
            buffer = io.BytesIO()
            model.save(buffer)
            atomic_write(path, buffer.getvalue())
        for stale in self.dir.glob(".*.tmp"):  # left by a write that was killed
            stale.unlink(missing_ok=True)

    # --- the checkpoint ----------------------------------------------------------------------
    def checkpoint_state(self, verify: bool = False) -> dict[str, Any] | None:
        """The checkpoint's manifest (None if there is no checkpoint). ``verify``: also check that every
        file it names is there, whole (size and sha256), so that it can be resumed from."""
        if not self.state_json.is_file():
            return None
        try:
            state = json.loads(self.state_json.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise CheckpointError(f"{self.state_json} is not valid JSON ({e})") from e
        missing = [k for k in STATE_KEYS if k not in state] if isinstance(state, dict) else list(STATE_KEYS)
        if missing:
            raise CheckpointError(f"{self.state_json} lacks {missing}: it is no checkpoint manifest")
        if verify:
            self._verify(state)
        return state

    def generation(self, state: dict[str, Any]) -> Path:
        """The folder of a checkpoint's files (``checkpoint/`` itself for a checkpoint without one)."""
        return self.checkpoint / state["folder"] if "folder" in state else self.checkpoint

    def checkpoint_models(self, state: dict[str, Any]) -> list[Path]:
        return [self.model_file(self.generation(state), name) for name in self.names]

    def _verify(self, state: dict[str, Any]) -> None:
        files = state.get("files")
        if files is None:  # a checkpoint written without a manifest: check the files are there
            needed = [f(self.checkpoint, n) for n in self.names for f in (self.model_file, self.buffer_file)]
            files = {str(p.relative_to(self.checkpoint)): None for p in needed}
        for name, recorded in files.items():
            path = self.checkpoint / name
            if not path.is_file():
                raise CheckpointError(f"checkpoint file {path} is missing (named by {self.state_json})")
            if recorded is not None and (found := digest(path)) != recorded:
                raise CheckpointError(
                    f"checkpoint file {path} does not match {self.state_json}: {found['size']} bytes, "
                    f"sha256 {found['sha256'][:12]}..., recorded {recorded['size']} bytes, sha256 "
                    f"{recorded['sha256'][:12]}...: the file was changed or cut short"
                )

    def save_checkpoint(self, models: Sequence[Any], counters: dict[str, Any]) -> None:
        """Save models, replay buffers and ``counters`` (env_steps, episodes, wall_clock) as the next
        generation. scores.csv must be on disk first, its rows up to ``counters["episodes"]`` included."""
        self.checkpoint.mkdir(parents=True, exist_ok=True)
        try:
            previous = self.checkpoint_state()
        except CheckpointError:
            previous = None
        generation = int(previous.get("generation", 0)) + 1 if previous else 1
        folder = self.checkpoint / f"{generation:06d}"
        shutil.rmtree(folder, ignore_errors=True)  # a save killed before its manifest
        folder.mkdir()
        for name, model in zip(self.names, models):
            write_file(self.model_file(folder, name), model.save)
            write_file(self.buffer_file(folder, name), model.save_replay_buffer)
        fsync_dir(folder)
        fsync_dir(self.checkpoint)  # the new folder's entry, before a manifest names it
        files = {f"{folder.name}/{p.name}": digest(p) for p in sorted(folder.iterdir())}
        state = {
            "timesteps": [int(m.num_timesteps) for m in models],
            **{k: counters[k] for k in STATE_KEYS if k != "timesteps"},
            **{k: counters[k] for k in MORE_STATE_KEYS if k in counters},
            "generation": generation,
            "folder": folder.name,
            "files": files,
        }
        atomic_write(self.state_json, json.dumps(state, indent=1).encode())
        for old in self.checkpoint.iterdir():  # what the new manifest does not name
            if old.is_dir() and old != folder:
                shutil.rmtree(old, ignore_errors=True)
            elif old.suffix in (".zip", ".pkl", ".tmp"):  # a checkpoint without folders, a killed write
                old.unlink()

    def load_checkpoint(self, algo_class: type, envs: Sequence[Any]) -> tuple[list[Any], dict[str, Any]]:
        """The checkpointed models (replay buffers included) on ``envs``, and the manifest. Refuses a
        checkpoint whose files do not match it. Nothing in the files runs (:mod:`sb3_tennis.safeload`)."""
        from sb3_tennis.safeload import load_model, load_replay_buffer

        state = self.checkpoint_state(verify=True)
        if state is None:
            raise CheckpointError(f"run {str(self.dir)!r} has no checkpoint yet ({self.state_json})")
        folder, models = self.generation(state), []
        for name, env, timesteps in zip(self.names, envs, state["timesteps"]):
            path = self.model_file(folder, name)
            try:
                model = load_model(algo_class, path, env=env, device="cpu", tensorboard_log=str(self.tb))
            except Exception as e:
                raise CheckpointError(f"cannot load the model {path}: {type(e).__name__}: {e}") from e
            if int(model.num_timesteps) != int(timesteps):
                raise CheckpointError(
                    f"checkpoint model {path} is at {model.num_timesteps} timesteps, {self.state_json} "
                    f"records {timesteps}: its files are from different saves"
                )
            buffer = self.buffer_file(folder, name)
            try:
                load_replay_buffer(model, buffer)
            except Exception as e:
                raise CheckpointError(
                    f"cannot load the replay buffer {buffer}: {type(e).__name__}: {e}"
                ) from e
            models.append(model)
        return models, state

    # --- the scores file ---------------------------------------------------------------------
    def restore_scores(self, state: dict[str, Any]) -> list[float]:
        """Put scores.csv back as it was at the checkpoint ``state`` (its header and one row per episode
        recorded) and return those scores. Rows recorded after the checkpoint (by training that was lost)
        are appended to scores.dropped.csv; a scores.csv with fewer rows than recorded is refused."""
        lines = self.scores_csv.read_bytes().splitlines(keepends=True) if self.scores_csv.exists() else []
        episodes = int(state["episodes"])
        kept, rest = lines[: episodes + 1], lines[episodes + 1 :]
        try:
            scores = [float(r["score"]) for r in csv.DictReader(io.StringIO(b"".join(kept).decode()))]
        except (KeyError, TypeError, ValueError, UnicodeDecodeError) as e:
            raise CheckpointError(f"{self.scores_csv} has a malformed row ({type(e).__name__}: {e})") from e
        if len(scores) != episodes or (kept and not kept[-1].endswith(b"\n")):
            raise CheckpointError(
                f"{self.scores_csv} holds {len(scores)} episodes, the checkpoint ({self.state_json}) "
                f"recorded {episodes}: the file was cut or replaced since"
            )
        if rest:
            self._set_aside(rest, header=kept[:1])
            atomic_write(self.scores_csv, b"".join(kept))
        return scores

    def _set_aside(self, rows: list[bytes], header: list[bytes]) -> None:
        """Append whole rows (a row cut short by a kill is none) to scores.dropped.csv, on disk."""
        lines = [line for line in rows if line.endswith(b"\n")]
        if not lines:
            return
        new = not self.dropped_csv.exists()
        with open(self.dropped_csv, "ab") as f:
            f.writelines((header if new else []) + lines)
            f.flush()
            os.fsync(f.fileno())
