"""The run folder (sb3_tennis/run.py) under the training command: one run per folder, checkpoints
saved as a whole and checked on resume, a kill at any file write losing nothing recorded, SIGTERM and
Ctrl-C saving the run where it stopped, and the flags a resume takes."""

import io
import json
import multiprocessing
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
import yaml

import sb3_tennis.run as run_module
import sb3_tennis.train as train_module
from sb3_tennis.run import STATE_KEYS, CheckpointError, Run, cpu_of, machine
from sb3_tennis.train import RESUME_TAKES, Interrupted, Setup, main, stop_signals, train
from tests.conftest import FailBeforeTraining, Touch, with_item

TINY = {
    "learning_starts": 50,
    "batch_size": 32,
    "buffer_size": 5000,
    "gradient_steps": 1,
    "policy_kwargs": "dict(net_arch=[16])",
}
BUDGET = 250  # timesteps of the tiny runs: one env (joint view), so also env steps
EVERY = 100  # their timesteps between checkpoints


def tiny_config(folder: Path) -> str:
    path = Path(folder) / "tiny.yml"
    path.write_text(yaml.safe_dump({"tiny": TINY}))
    return f"{path}:tiny"


def tiny_setup(config: str, **kwargs) -> Setup:
    return Setup(view="joint", algo="ddpg", config=config, total_timesteps=BUDGET, **kwargs)


def lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines(keepends=True) if path.exists() else []


def model_timesteps(path: Path) -> int:
    with zipfile.ZipFile(path) as z:
        return int(json.loads(z.read("data"))["num_timesteps"])


def resume(folder: Path, total_timesteps: int, **kwargs) -> dict:
    return train(
        Setup(total_timesteps=total_timesteps, **kwargs), resume=folder, progress_bar=False, verbose=0
    )


def files_of(folder: Path) -> dict[Path, bytes]:
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A finished tiny run; tests change copies of it."""
    folder = tmp_path_factory.mktemp("trained")
    train(tiny_setup(tiny_config(folder)), folder / "run", progress_bar=False, verbose=0)
    return folder / "run"


@pytest.fixture
def run_copy(trained, tmp_path):
    shutil.copytree(trained, tmp_path / "run")
    return tmp_path / "run"


# --- one run per folder ---------------------------------------------------------------------------
def tiny_argv(folder: Path) -> list[str]:
    """The training command's flags of a 100-timestep run of the joint view (no --out)."""
    return ["--view", "joint", "--algo", "ddpg", "--config", tiny_config(folder), "--total-timesteps", "100"]


def test_a_new_run_refuses_a_folder_that_holds_one_and_overwrite_replaces_it(run_copy, tmp_path, capsys):
    before = files_of(run_copy)
    argv = tiny_argv(tmp_path)
    argv += ["--out", str(run_copy), "--no-progress-bar"]
    held = rf"already holds a trained run of [\d,]+ episodes and {BUDGET} timesteps.*--resume.*--overwrite"
    with pytest.raises(SystemExit, match=held):
        main(argv)
    assert files_of(run_copy) == before  # kept, every byte
    main([*argv, "--overwrite"])
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["timesteps"] == 100
    state = Run(run_copy).checkpoint_state(verify=True)
    assert state["timesteps"] == [100] and len(lines(run_copy / "scores.csv")) - 1 == state["episodes"]


def test_a_users_own_zip_file_is_neither_a_run_nor_deleted_by_overwrite(run_copy, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    for folder in (mine, run_copy):
        (folder / "model_backup.zip").write_bytes(b"the user's")
        (folder / "models.zip").write_bytes(b"the user's too")
    assert not Run(mine).holds_run()  # a folder of the user's files only takes a new run
    main([*tiny_argv(tmp_path), "--out", str(mine), "--no-progress-bar"])
    main([*tiny_argv(tmp_path), "--out", str(run_copy), "--no-progress-bar", "--overwrite"])
    for folder in (mine, run_copy):
        assert (folder / "model_backup.zip").read_bytes() == b"the user's"
        assert (folder / "models.zip").read_bytes() == b"the user's too"
        assert (folder / "model.zip").is_file()


HOLD = (  # another process that trains a folder: it holds it, as train() does
    "import sys, time; from sb3_tennis.run import Run; held = Run(sys.argv[1]).claimed(); held.__enter__(); "
    "print(1, flush=True); time.sleep(60)"
)


def test_a_folder_another_process_trains_is_refused_to_a_new_run_and_to_a_resume(run_copy, tmp_path):
    new = tmp_path / "new"
    argv = tiny_argv(tmp_path)
    argv += ["--no-progress-bar"]
    for folder in (new, run_copy):
        holder = subprocess.Popen(
            [sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True
        )
        try:
            assert holder.stdout.readline().strip() == "1"  # it holds the folder, as a training does
            before = files_of(folder)
            with pytest.raises(SystemExit, match=f"{folder}' is being trained by another process"):
                if folder == new:
                    main([*argv, "--out", str(new)])
                else:
                    main(
                        ["--resume", str(run_copy), "--total-timesteps", str(2 * BUDGET), "--no-progress-bar"]
                    )
            assert files_of(folder) == before
        finally:
            holder.kill()
            holder.wait()
    main([*argv, "--out", str(new)])  # the holder is gone: its lock with it
    assert Run(new).checkpoint_state(verify=True)["timesteps"] == [100]


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--total-timesteps", "0"], "total_timesteps 0: expected an integer >= 1"),
        (["--total-timesteps", "-5"], "total_timesteps -5: expected an integer >= 1"),
        (["--seed", "-1"], "seed -1: expected an integer from 0 to 2147483647"),
        (["--seed", str(2**32)], "seed 4294967296: expected an integer from 0 to 2147483647"),
        (["--view", "independent", "--phase-steps", "0"], "phase_steps 0: expected an integer >= 1"),
        (
            ["--phase-steps", "500"],
            "phase_steps 500: the independent view's phases; the shared view has none",
        ),
    ],
)
def test_bad_numbers_are_refused_before_training(tmp_path, flags, message):
    with pytest.raises(SystemExit, match=message):
        main([*flags, "--out", str(tmp_path / "run"), "--no-progress-bar"])
    assert not (tmp_path / "run").exists()


# --- resuming --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "flags",
    [["--view", "joint"], ["--algo", "td3"], ["--obs", "local"], ["--seed", "0"], ["--config", "x.yml"],
     ["--out", "elsewhere"], ["--phase-steps", "10"], ["--overwrite"]],
)  # fmt: skip
def test_resume_refuses_the_flags_of_a_new_run(trained, capsys, flags):
    before = files_of(trained)
    with pytest.raises(SystemExit) as e:
        main(["--resume", str(trained), *flags])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"{flags[0]} cannot be given; it takes {RESUME_TAKES}" in err
    assert files_of(trained) == before
    with pytest.raises(ValueError, match=r"view='joint' cannot be given: only total_timesteps and stop"):
        train(Setup(view="joint"), resume=trained)


def fake_solved(folder: Path, episodes: int = 100) -> None:
    """Make the checkpoint record ``episodes`` episodes of 0.6: solved at episode 100."""
    rows = [b"episode,steps,score,mean_100,wall_clock\r\n"]
    rows += [f"{i},{i},0.6,0.6,0.0\r\n".encode() for i in range(1, episodes + 1)]
    (folder / "scores.csv").write_bytes(b"".join(rows))
    state = json.loads((folder / "checkpoint" / "state.json").read_text())
    (folder / "checkpoint" / "state.json").write_text(json.dumps({**state, "episodes": episodes}))


def test_resume_takes_a_new_budget_and_no_stop_trains_a_solved_run_on(run_copy, capsys):
    fake_solved(run_copy)
    main(["--resume", str(run_copy), "--total-timesteps", str(BUDGET + 100), "--no-progress-bar"])
    out = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert out["solved_at"] == 100 and out["timesteps"] == BUDGET + 1  # solved: it stops at once
    main(
        ["--resume", str(run_copy), "--total-timesteps", str(BUDGET + 100), "--no-stop", "--no-progress-bar"]
    )
    out = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert out["timesteps"] == BUDGET + 100 and out["episodes"] > 100
    setup = yaml.safe_load((run_copy / "run.yml").read_text())["setup"]
    assert setup["stop_on_solved"] is False and setup["total_timesteps"] == BUDGET + 100
    main(["--resume", str(run_copy), "--total-timesteps", "50", "--no-progress-bar"])  # below: says so
    captured = capsys.readouterr()
    assert f"is at {BUDGET + 100} timesteps, its budget 50 in all: nothing to train" in captured.err
    assert json.loads(captured.out.splitlines()[-1])["timesteps"] == BUDGET + 100


def test_a_moved_run_resumes_with_its_tensorboard_logs_in_its_own_folder(trained, run_copy):
    before = files_of(trained / "tb")
    resume(run_copy, BUDGET + 50)
    assert files_of(trained / "tb") == before  # the folder it was copied from: not written to
    logs = {p.parent.name for p in (run_copy / "tb").rglob("events.out.tfevents.*")}
    copied = {p.parent.name for p in (trained / "tb").rglob("events.out.tfevents.*")}
    assert logs and logs == copied  # the resumed run logs to its own copy of the run's log folder
    assert len(list((run_copy / "tb").rglob("events.out.tfevents.*"))) > len(before)


# --- checkpoints: whole, checked, never cutting scores.csv ----------------------------------------
def damage(folder: Path, what: str) -> None:
    run = Run(folder)
    gen = run.generation(run.checkpoint_state())
    if what == "cut buffer":
        buffer = Run.buffer_file(gen, "")
        buffer.write_bytes(buffer.read_bytes()[:1000])
    elif what == "no model":
        Run.model_file(gen, "").unlink()
    elif what == "bad json":
        run.state_json.write_text('{"timesteps": [2')
    elif what == "no counters":
        run.state_json.write_text(json.dumps({"timesteps": [250]}))


@pytest.mark.parametrize(
    "what, message",
    [
        ("cut buffer", r"checkpoint file .*/replay_buffer.pkl does not match .*state.json: 1000 bytes"),
        ("no model", r"checkpoint file .*/model.zip is missing"),
        ("bad json", r"checkpoint/state.json is not valid JSON"),
        ("no counters", r"checkpoint/state.json lacks \['env_steps', 'episodes', 'wall_clock'\]"),
    ],
)
def test_a_damaged_checkpoint_is_refused_naming_the_file(run_copy, what, message):
    damage(run_copy, what)
    before = files_of(run_copy)
    with pytest.raises(CheckpointError, match=message):
        resume(run_copy, BUDGET + 50)
    assert files_of(run_copy) == before  # scores.csv and run.yml untouched
    with pytest.raises(SystemExit, match=f"error: .*{message}"):
        main(["--resume", str(run_copy), "--no-progress-bar"])


@pytest.mark.parametrize("what", ["model", "buffer"])
def test_a_checkpoint_whose_files_would_run_code_is_refused_unrun(run_copy, tmp_path, what):
    """Even with its manifest made to match (a run folder of someone else's)."""
    run = Run(run_copy)
    state = run.checkpoint_state()
    gen = run.generation(state)
    pwned = tmp_path / "pwned"
    if what == "model":
        target = Run.model_file(gen, "")
        with_item(target, tmp_path / "bad.zip", "action_noise", Touch(pwned))
        shutil.move(tmp_path / "bad.zip", target)
        message = r"cannot load the model .*model.zip: ValueError: action_noise: posix.system is not a class"
    else:
        target = Run.buffer_file(gen, "")
        target.write_bytes(pickle.dumps(Touch(pwned)))
        message = r"cannot load the replay buffer .*replay_buffer.pkl: ValueError: .*posix.system is not"
    state["files"][f"{gen.name}/{target.name}"] = run_module.digest(target)
    run.state_json.write_text(json.dumps(state))
    with pytest.raises(CheckpointError, match=message):
        resume(run_copy, BUDGET + 50)
    assert not pwned.exists()


def test_resume_never_cuts_scores_below_what_the_checkpoint_recorded(run_copy):
    scores = run_copy / "scores.csv"
    rows = lines(scores)
    scores.write_bytes(b"".join(rows[:-3]))  # three recorded episodes lost outside the training
    with pytest.raises(CheckpointError, match=rf"holds {len(rows) - 4} episodes, the checkpoint .* recorded"):
        resume(run_copy, BUDGET + 50)
    assert lines(scores) == rows[:-3]


def test_a_checkpoint_without_a_manifest_is_checked_by_its_counters(run_copy):
    """The layout of checkpoints saved before manifests: files in checkpoint/, counters only."""
    run = Run(run_copy)
    state = run.checkpoint_state()
    gen = run.generation(state)
    for path in gen.iterdir():
        path.rename(run.checkpoint / path.name)
    gen.rmdir()
    counters = {k: state[k] for k in STATE_KEYS}
    run.state_json.write_text(json.dumps({**counters, "timesteps": [100]}))  # a newer model than recorded
    with pytest.raises(CheckpointError, match=r"model.zip is at 250 timesteps, .*state.json records 100"):
        resume(run_copy, BUDGET + 50)
    run.state_json.write_text(json.dumps(counters))
    buffer = run.checkpoint / "replay_buffer.pkl"
    good = buffer.read_bytes()
    buffer.write_bytes(b"not a pickle")
    with pytest.raises(
        CheckpointError, match=r"cannot load the replay buffer .*checkpoint/replay_buffer.pkl"
    ):
        resume(run_copy, BUDGET + 50)
    buffer.write_bytes(good)
    assert resume(run_copy, BUDGET + 50)["timesteps"] == BUDGET + 50
    assert "files" in run.checkpoint_state(verify=True) and not buffer.exists()  # saved with a manifest now


def test_a_failure_before_the_first_episode_shows_the_real_error(tmp_path):
    with pytest.raises(RuntimeError, match="the callback failed before the first episode"):
        train(
            tiny_setup(tiny_config(tmp_path)),
            tmp_path / "run",
            progress_bar=False,
            verbose=0,
            callbacks=[FailBeforeTraining()],
        )
    assert not (tmp_path / "run" / "scores.csv").exists()
    assert Run(tmp_path / "run").checkpoint_state(verify=True)["episodes"] == 0


@pytest.mark.parametrize("view", ["joint", "shared", "independent"])
def test_a_checkpoint_holds_every_transition_its_step_count_and_scores_count(tmp_path, monkeypatch, view):
    """Saved mid-training, a checkpoint's replay buffers hold exactly the transitions its models'
    timesteps count, and its episode count is what scores.csv holds by then."""
    monkeypatch.setattr(train_module, "CHECKPOINT_EVERY", EVERY)
    saved, save = [], Run.save_checkpoint

    def record(self: Run, models, counters) -> None:
        rows = len(lines(self.scores_csv)) - 1 if self.scores_csv.exists() else 0
        saved.append([(m.num_timesteps, m.replay_buffer.size() * m.replay_buffer.n_envs) for m in models])
        assert counters["episodes"] == max(rows, 0)
        save(self, models, counters)

    monkeypatch.setattr(Run, "save_checkpoint", record)
    phases = {"phase_steps": 60} if view == "independent" else {}
    setup = Setup(view=view, algo="ddpg", config=tiny_config(tmp_path), total_timesteps=BUDGET, **phases)
    train(setup, tmp_path / "run", progress_bar=False, verbose=0)
    assert len(saved) >= 3  # the first, at least one on the way, the last
    for models in saved:
        for timesteps, transitions in models:
            assert transitions == timesteps


def test_a_signal_while_a_finished_run_saves_does_not_undo_the_finish(tmp_path, monkeypatch):
    """Training ended on its budget; a SIGTERM while the models are written comes after it: the run
    is finished (summary.json), not reported as stopped."""
    save = Run.save_models

    def save_and_signal(self: Run, models) -> None:
        os.kill(os.getpid(), signal.SIGTERM)  # the first: a request, recorded
        save(self, models)

    monkeypatch.setattr(Run, "save_models", save_and_signal)
    summary = train(tiny_setup(tiny_config(tmp_path)), tmp_path / "run", progress_bar=False, verbose=0)
    assert summary["stopped_by"] == "budget" and summary["timesteps"] == BUDGET
    assert Run(tmp_path / "run").summary() == summary


# --- kills and signals -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fork():
    """Processes forked from a server that has imported the training code (a fresh interpreter spends
    seconds importing torch, SB3 and matplotlib)."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["torch._dynamo", "sb3_tennis.plot", "tests.test_run"])
    return context


def train_and_kill(
    folder: str, config: str | None, kill_at: int | str | None, fraction: float, log: str = ""
):
    """In a forked process: train a tiny run into ``folder`` (resume it if ``config`` is None), and
    SIGKILL the process at its ``kill_at``-th file write (or the first into a file whose name holds
    ``kill_at``) once ``fraction`` of that file is written. ``log``: write every file write there (its
    path, and the counters of a checkpoint's state.json)."""
    train_module.CHECKPOINT_EVERY = EVERY
    write_file, writes = run_module.write_file, []

    def write_or_die(path: Path, write) -> None:
        buffer = io.BytesIO()
        write(buffer)
        data = buffer.getvalue()
        writes.append({"path": str(path), "state": json.loads(data) if ".state.json." in path.name else None})
        if kill_at == len(writes) - 1 or (isinstance(kill_at, str) and kill_at in path.name):
            with open(path, "wb") as f:
                f.write(data[: int(len(data) * fraction)])
            os.kill(os.getpid(), signal.SIGKILL)
        write_file(path, lambda f: f.write(data))

    run_module.write_file = write_or_die
    if config is None:
        resume(Path(folder), BUDGET + 50)
    else:
        train(tiny_setup(config), folder, progress_bar=False, verbose=0)
    if log:
        Path(log).write_text(json.dumps(writes))


@pytest.fixture(scope="module")
def writes(fork, tmp_path_factory):
    """The file writes of a tiny run, in order, and its config."""
    folder = tmp_path_factory.mktemp("writes")
    config = tiny_config(folder)
    child = fork.Process(
        target=train_and_kill, args=(str(folder / "run"), config, None, 1.0, str(folder / "log"))
    )
    child.start()
    child.join(120)
    assert child.exitcode == 0
    return json.loads((folder / "log").read_text()), config


def write_index(writes: list[dict], save: str, file: str) -> int:
    """The index of ``file`` (model, replay_buffer, state or model.zip) among the writes of ``save``:
    the first checkpoint after the initial one, or the final save (its checkpoint, then the model)."""
    states = [i for i, w in enumerate(writes) if w["state"]]
    first, last = (states[0] + 1, states[1]) if save == "checkpoint" else (states[-2] + 1, len(writes) - 1)
    names = {
        "model": "/model.zip",
        "replay_buffer": "/replay_buffer.pkl",
        "state": ".state.json.",
        "model.zip": "/.model.zip.",
    }
    (index,) = [i for i in range(first, last + 1) if names[file] in writes[i]["path"]]
    return index


SAVES = {
    "checkpoint": ("model", "replay_buffer", "state"),
    "final": ("model", "replay_buffer", "state", "model.zip"),
}
KILL_POINTS = [  # a file half written; and a file written whole, before it is renamed into place
    (save, file, fraction)
    for save, files in SAVES.items()
    for file in files
    for fraction in ((0.5, 1.0) if file in ("state", "model.zip") else (0.5,))
]


@pytest.mark.parametrize("save, file, fraction", KILL_POINTS)
def test_a_kill_at_any_write_of_a_save_loses_nothing_recorded(fork, writes, tmp_path, save, file, fraction):
    log, config = writes
    kill_at = write_index(log, save, file)
    folder = tmp_path / "run"
    child = fork.Process(target=train_and_kill, args=(str(folder), config, kill_at, fraction))
    child.start()
    child.join(120)
    assert child.exitcode == -signal.SIGKILL
    run = Run(folder)
    committed = [w["state"] for w in log[:kill_at] if w["state"]][-1]  # the last checkpoint saved whole
    state = run.checkpoint_state(verify=True)
    assert all(state[k] == committed[k] for k in ("timesteps", "episodes", "env_steps"))
    assert not any(path.exists() for path in run.models())  # a cut model.zip is never in place
    recorded, n = lines(run.scores_csv), state["episodes"]
    assert len(recorded) >= n + 1

    summary = resume(folder, sum(state["timesteps"]) + 50)
    kept, dropped = lines(run.scores_csv), lines(run.dropped_csv)
    assert kept[: n + 1] == recorded[: n + 1]  # what the checkpoint recorded, as it was
    assert dropped[1:] == [row for row in recorded[n + 1 :] if row.endswith(b"\n")]  # the rest set aside
    after = run.checkpoint_state(verify=True)
    assert after["episodes"] == summary["episodes"] == len(kept) - 1
    assert [int(row.split(b",")[0]) for row in kept[1:]] == list(range(1, len(kept)))
    assert after["timesteps"] == [summary["timesteps"]] == [model_timesteps(run.models()[0])]
    assert summary["timesteps"] == sum(state["timesteps"]) + 50
    assert not list(folder.rglob("*.tmp"))  # what the kill left half done is gone


def test_a_kill_while_the_final_model_is_replaced_keeps_the_old_one(fork, run_copy):
    model = Run(run_copy).models()[0]
    old = model.read_bytes()
    child = fork.Process(target=train_and_kill, args=(str(run_copy), None, ".model.zip.", 0.5))
    child.start()
    child.join(120)
    assert child.exitcode == -signal.SIGKILL
    assert model.read_bytes() == old and model_timesteps(model) == BUDGET
    assert Run(run_copy).checkpoint_state(verify=True)["timesteps"] == [BUDGET + 50]  # saved just before


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_ctrl_c_save_the_run_where_it_stopped(fork, tmp_path, signum):
    folder = tmp_path / "run"
    argv = ["--view", "joint", "--algo", "ddpg", "--config", tiny_config(tmp_path), "--total-timesteps"]
    argv += ["1000000", "--out", str(folder), "--no-progress-bar"]
    child = fork.Process(target=main, args=(argv,))
    child.start()
    deadline = time.monotonic() + 60
    while len(lines(folder / "scores.csv")) < 4:  # training, three episodes in
        assert child.is_alive() and time.monotonic() < deadline
        time.sleep(0.05)
    os.kill(child.pid, signum)
    child.join(60)
    assert child.exitcode == 128 + signum  # 143, 130: the shell's codes for these signals
    run = Run(folder)
    state = run.checkpoint_state(verify=True)
    assert sum(state["timesteps"]) == model_timesteps(run.models()[0]) > 0  # both where it stopped
    assert len(lines(run.scores_csv)) - 1 == state["episodes"] >= 3  # every episode played is recorded


def test_a_second_signal_stops_at_once():
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with stop_signals() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.signum == signal.SIGTERM  # asked to stop, nothing raised
        with pytest.raises(Interrupted, match="SIGINT"):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
    assert {s: signal.getsignal(s) for s in handlers} == handlers and stop.signum is None


def test_the_machine_names_the_first_cpus_family_and_model(tmp_path):
    info = tmp_path / "cpuinfo"
    block = (
        "processor\t: {}\nmodel name\t: AMD EPYC\ncpu family\t: {}\nmodel\t\t: {}\nflags\t\t: fpu avx2\n\n"
    )
    info.write_text(block.format(0, 23, 1) + block.format(1, 25, 17))
    assert cpu_of(machine(info)) == "AMD EPYC family 23 model 1"  # two EPYC generations told apart
    info.write_text("processor\t: 0\nmodel name\t: Intel Xeon\n")  # one CPU, no blank line at the end
    assert cpu_of(machine(info)) == "Intel Xeon"
    assert machine(tmp_path / "missing").endswith(machine(info).split(", ", 1)[1])  # cores and torch still
