"""benchmarks/compare_setups.py: the smoke mode end to end, resuming, the after-solve phase, and the
numbers it derives from a run's scores."""

import contextlib
import io
import json

import pytest
import yaml
from PIL import Image
from stable_baselines3.common.save_util import load_from_zip_file

from benchmarks import compare_setups as cs
from benchmarks import matrix, stats
from sb3_tennis.callbacks import CSV_FIELDS
from sb3_tennis.run import machine
from sb3_tennis.train import Run


def run_main(argv):
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        cs.main(argv)
    return buffer.getvalue()


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    return out, run_main(["--smoke", "--out", str(out)])


def test_rows_recorded_before_machines_were_get_an_empty_machine_cell(tmp_path):
    from benchmarks.report import write_csv

    old = {c: 1 for c in cs.CSV_COLUMNS if c != "machine"}  # a matrix trial's row of an older version
    write_csv([old, {**old, "machine": "AMD EPYC"}], tmp_path / "runs.csv")
    rows = cs.read_csv(tmp_path / "runs.csv")
    assert [r["machine"] for r in rows] == ["", "AMD EPYC"] and rows[0]["seed"] == "1"


def model_files(folder, view):
    names = ["player_0", "player_1"] if view == "independent" else [""]
    return [Run.model_file(folder, name) for name in names]


@pytest.mark.slow
def test_smoke_trains_every_setup_and_writes_the_csv(smoke):
    out, _ = smoke
    with open(out / "runs.csv") as f:
        assert f.readline().strip().split(",") == list(cs.CSV_COLUMNS)
    rows = cs.read_csv(out / "runs.csv")
    assert [r["setup"] for r in rows] == [s.name for s in cs.SETUPS]
    for row, setup in zip(rows, cs.SETUPS):
        folder = out / setup.name / "seed0"
        assert (row["view"], row["algo"], row["obs"], row["seed"]) == (setup.view, setup.algo, setup.obs, "0")
        assert row["config"] == (setup.config or "") and row["run_dir"] == str(folder)
        assert row["status"] == "capped" and row["solved"] == "false" and row["cap"] == str(cs.SMOKE_CAP)
        for empty in ("episodes_to_solve", "env_steps_to_solve", "wall_clock_to_solve_s", "collapsed"):
            assert row[empty] == "", (setup.name, empty)
        timesteps, env_steps = int(row["timesteps"]), int(row["env_steps"])
        assert cs.SMOKE_CAP <= timesteps < cs.SMOKE_CAP + 2 * 16, setup.name
        # SB3 timesteps are VecEnv rows: two per court on the shared view, one on the others
        assert env_steps * (2 if setup.view == "shared" else 1) == timesteps, setup.name
        scores = (folder / "scores.csv").read_text().splitlines()
        assert int(row["episodes"]) == len(scores) - 1 > 0
        assert float(row["final_mean_100"]) == pytest.approx(float(scores[-1].split(",")[3]), abs=1e-4)
        # gradient steps: SB3's own loader agrees, summed over the independent view's two learners
        updates = [
            load_from_zip_file(p, load_data=True)[0]["_n_updates"] for p in model_files(folder, setup.view)
        ]
        assert all(u > 0 for u in updates) and int(row["gradient_steps"]) == sum(updates), setup.name
        run = yaml.safe_load((folder / "run.yml").read_text())
        assert run["hyperparams"]["policy_kwargs"] == "dict(net_arch=[16, 16])"  # the smoke's tiny networks
        assert run["setup"]["view"] == setup.view and run["setup"]["algo"] == setup.algo
    matd3 = yaml.safe_load((out / "matd3" / "seed0" / "run.yml").read_text())["hyperparams"]
    assert matd3["twin_critics"] is True and matd3["policy_delay"] == 2  # the matd3 entry, not the default
    seed_report = yaml.safe_load((out / "seed-report" / "seed0" / "run.yml").read_text())["hyperparams"]
    assert seed_report["tau"] == 0.001 and seed_report["learning_rate"] == 1e-4


@pytest.mark.slow
def test_smoke_writes_valid_plots_and_a_table_that_parses(smoke):
    out, printed = smoke
    for name in ("learning_curves.png", "episodes_to_solve.png"):
        with Image.open(out / name) as image:
            assert image.format == "PNG" and image.width >= 400 and image.height >= 300
            image.verify()
    table = (out / "summary.md").read_text()
    assert table in printed
    rows = cs.parse_markdown_table(table)
    assert list(rows[0]) == list(cs.TABLE_COLUMNS)
    assert [r["setup"] for r in rows] == [s.name for s in cs.SETUPS]
    assert all(
        r["solved"] == "0/1" and r["episodes to solve, median (range)"].startswith("unsolved") for r in rows
    )


@pytest.mark.slow
def test_running_again_skips_finished_runs(smoke, monkeypatch):
    out, _ = smoke
    files = [
        p for p in out.rglob("*") if p.is_file() and p.suffix in (".zip", ".pkl", ".csv", ".json", ".yml")
    ]
    files = [p for p in files if p.name != "runs.csv"]
    before = {p: p.stat().st_mtime_ns for p in files}
    csv_before = (out / "runs.csv").read_text()

    def no_training(*args, **kwargs):
        raise AssertionError("a finished run was trained again")

    monkeypatch.setattr(matrix, "train", no_training)
    printed = run_main(["--smoke", "--out", str(out)])
    assert printed.count("skipped") == len(cs.SETUPS)
    assert {p: p.stat().st_mtime_ns for p in files} == before
    assert (out / "runs.csv").read_text() == csv_before


@pytest.fixture
def spy(monkeypatch):
    calls = []

    def recording_train(setup, *args, **kwargs):
        calls.append(kwargs)
        return real(setup, *args, **kwargs)

    real = matrix.train  # launch() trains through benchmarks.matrix
    monkeypatch.setattr(matrix, "train", recording_train)
    return calls


def test_an_unfinished_run_continues_from_its_checkpoint(tmp_path, spy):
    setup = cs.BY_NAME["joint-td3"]
    folder = cs.run_dir(tmp_path, setup.name, 0)
    quiet = dict(smoke=True, after_solve=0, verbose=0, log=lambda *a: None)
    assert cs.launch(setup, 0, tmp_path, caps=cs.Caps(200), **quiet) == "started"
    assert yaml.safe_load((folder / "run.yml").read_text())["setup"]["stop_on_solved"] is True
    first = cs.read_run(folder)
    assert first["status"] == "capped" and first["timesteps"] == 200 and first["resumes"] == 0
    assert first["machine"] == machine()  # the CPU of its summary: the row says where it ran
    lines = (folder / "scores.csv").read_text().splitlines()
    with open(folder / "scores.csv", "a") as f:
        f.write("999,3")  # a row cut short by a kill after the checkpoint: neither read nor kept
    assert cs.read_run(folder) == first

    assert cs.launch(setup, 0, tmp_path, caps=cs.Caps(400), **quiet) == "resumed"  # a higher cap: it goes on
    assert spy[-1] == {"resume": folder, "progress_bar": False, "verbose": 0}  # caps: the setup's own
    second = cs.read_run(folder)
    assert second["status"] == "capped" and second["timesteps"] == 400 and second["cap"] == 400
    assert second["resumes"] == 1
    assert second["episodes"] > first["episodes"] and second["gradient_steps"] > first["gradient_steps"]
    after = (folder / "scores.csv").read_text().splitlines()
    assert after[: len(lines)] == lines  # the same run, continued: its first episodes are kept as they were
    episodes = [int(line.split(",")[0]) for line in after[1:]]
    assert episodes == list(range(1, second["episodes"] + 1))
    assert second["wall_clock_s"] >= first["wall_clock_s"]

    calls = len(spy)
    assert cs.launch(setup, 0, tmp_path, caps=cs.Caps(400), **quiet) == "skipped"
    assert cs.launch(setup, 0, tmp_path, caps=cs.Caps(300), **quiet) == "skipped"  # done past a lower cap too
    assert len(spy) == calls and cs.read_run(folder)["resumes"] == 1
    with pytest.raises(ValueError, match="holds a smoke run"):
        cs.launch(setup, 0, tmp_path, caps=cs.Caps(400), smoke=False, verbose=0, log=lambda *a: None)


@pytest.mark.parametrize("name", ["joint-td3", "independent-td3"])
def test_an_episode_cap_stops_an_unsolved_run_and_a_higher_one_continues_it(tmp_path, name):
    setup = cs.BY_NAME[name]
    folder = cs.run_dir(tmp_path, setup.name, 0)
    quiet = dict(smoke=True, after_solve=0, verbose=0, log=lambda *a: None)
    assert cs.launch(setup, 0, tmp_path, caps=cs.Caps(100_000, episodes=6), **quiet) == "started"
    first = cs.read_run(folder)
    # far below the timestep cap: the episode cap stopped it (8 or 4 courts finish episodes together)
    assert first["status"] == "capped" and 6 <= first["episodes"] < 6 + 8 and first["timesteps"] < 2_000
    assert first["cap_episodes"] == 6 and json.loads((folder / "bench.json").read_text())["cap_episodes"] == 6
    assert cs.launch(setup, 0, tmp_path, caps=cs.Caps(100_000, episodes=6), **quiet) == "skipped"
    assert cs.launch(setup, 0, tmp_path, caps=cs.Caps(100_000, episodes=20), **quiet) == "resumed"
    second = cs.read_run(folder)
    assert second["status"] == "capped" and 20 <= second["episodes"] < 20 + 8
    assert second["timesteps"] > first["timesteps"]


def test_a_time_cap_stops_a_run_after_its_first_step(tmp_path):
    setup = cs.BY_NAME["joint-td3"]
    quiet = dict(smoke=True, after_solve=0, verbose=0, log=lambda *a: None)
    assert cs.launch(setup, 0, tmp_path, caps=cs.Caps(100_000, seconds=0.0), **quiet) == "started"
    row = cs.read_run(cs.run_dir(tmp_path, setup.name, 0))
    step = setup.entry().get("n_envs", 1)  # one VecEnv step: a timestep per env
    assert row["status"] == "capped" and row["timesteps"] == step and row["cap_seconds"] == 0.0


@pytest.mark.slow
def test_the_wall_clock_adds_up_over_the_independent_views_phases(smoke):
    out, _ = smoke
    lines = (out / "independent-td3" / "seed0" / "scores.csv").read_text().splitlines()[1:]
    wall_clock = [float(line.split(",")[4]) for line in lines]
    assert len(wall_clock) > 10 and wall_clock == sorted(wall_clock)  # 4 phases, one clock


def fake_solved_checkpoint(folder, episodes=100, score=0.6):
    """Pretend the checkpointed run played ``episodes`` episodes of ``score``: solved at 100."""
    rows = [",".join(CSV_FIELDS)] + [
        f"{i},{4 * i},{score},{score},{0.01 * i:.2f}" for i in range(1, episodes + 1)
    ]
    (folder / "scores.csv").write_text("\n".join(rows) + "\n")
    state = json.loads((folder / "checkpoint" / "state.json").read_text())
    state["episodes"] = episodes
    (folder / "checkpoint" / "state.json").write_text(json.dumps(state))


@pytest.mark.parametrize("name", ["joint-td3", "independent-td3"])
def test_after_solve_trains_on_that_many_episodes_and_keeps_the_solve(tmp_path, spy, name):
    setup = cs.BY_NAME[name]
    folder = cs.run_dir(tmp_path, name, 0)
    quiet = dict(caps=cs.Caps(cs.SMOKE_CAP), smoke=True, verbose=0, log=lambda *a: None)
    cs.launch(setup, 0, tmp_path, after_solve=0, **quiet)
    fake_solved_checkpoint(folder)
    solved = cs.read_run(folder)
    assert solved["status"] == "solved" and solved["episodes_to_solve"] == 100
    assert solved["gradient_steps_to_solve"] == solved["gradient_steps"] > 0  # it stopped on the solve
    assert solved["collapsed"] is None and solved["episodes_after_solve"] == 0
    assert solved["wall_clock_to_solve_s"] == 1.0 and solved["env_steps_to_solve"] == 400

    assert cs.launch(setup, 0, tmp_path, after_solve=5, **quiet) == "after-solve"
    assert spy[-1]["resume"] == folder
    row = cs.read_run(folder)
    n_envs = setup.entry().get("n_envs", 8)
    assert 105 <= row["episodes"] < 105 + n_envs  # stopped at the first step with 5 more episodes
    assert row["episodes_after_solve"] == row["episodes"] - 100
    assert row["episodes_to_solve"] == 100 and row["status"] == "solved"
    assert row["gradient_steps_to_solve"] == solved["gradient_steps"] < row["gradient_steps"]
    assert row["timesteps_to_solve"] == solved["timesteps"] < row["timesteps"]
    assert row["collapsed"] is False and row["min_mean_after_solve"] > 0.5
    doc = yaml.safe_load((folder / "run.yml").read_text())
    assert doc["setup"]["stop_on_solved"] is False and doc["setup"]["max_episodes"] == 105
    assert cs.STOP_CALLBACK not in str(
        doc["hyperparams"].get("callback")
    )  # run.yml's entry is left as it was

    calls = len(spy)
    assert cs.launch(setup, 0, tmp_path, after_solve=5, **quiet) == "skipped"
    assert cs.launch(setup, 0, tmp_path, after_solve=0, **quiet) == "skipped"
    assert len(spy) == calls


def scores_csv(path, scores):
    lines = [",".join(CSV_FIELDS)]
    lines += [f"{i},{10 * i},{s},0,{0.5 * i}" for i, s in enumerate(scores, 1)]
    path.write_text("\n".join(lines) + "\n")
    return path


def analyse(path):
    from sb3_tennis.plot import read_scores

    cols = read_scores(path)
    return cs.analyse_scores(cols["score"], cols["steps"], cols["wall_clock"])


def test_episodes_to_solve_and_collapse_of_a_scripted_run(tmp_path):
    # 150 zeros, 100 ones: the trailing mean is 0.49 at episode 199 and 0.5 at 200
    # (counted from the first episode, not from the 100th). Then 150 zeros: the window holds
    # 350 - e ones at episode e > 250, below 0.25 from episode 326 on.
    collapsing = analyse(scores_csv(tmp_path / "a.csv", [0.0] * 150 + [1.0] * 100 + [0.0] * 150))
    assert collapsing["solved"] and collapsing["episodes_to_solve"] == 200
    assert collapsing["env_steps_to_solve"] == 2000 and collapsing["wall_clock_to_solve_s"] == 100.0
    assert collapsing["best_mean_100"] == 1.0 and collapsing["episodes"] == 400
    assert collapsing["collapsed"] is True and collapsing["collapsed_at"] == 326
    assert collapsing["min_mean_after_solve"] == 0.0 and collapsing["episodes_after_solve"] == 200
    assert collapsing["final_mean_100"] == 0.0

    holding = analyse(scores_csv(tmp_path / "b.csv", [0.0] * 150 + [1.0] * 100 + [0.5] * 100))
    assert holding["episodes_to_solve"] == 200 and holding["collapsed"] is False
    assert holding["collapsed_at"] is None and holding["min_mean_after_solve"] == 0.5

    stopped = analyse(scores_csv(tmp_path / "c.csv", [0.0] * 150 + [1.0] * 50))  # stopped on the solve
    assert stopped["episodes_to_solve"] == 200 and stopped["collapsed"] is None
    assert stopped["episodes_after_solve"] == 0

    # 0.1-point scores do not sum to exactly 0.5 in floats: still solved, as ScoreTracker says
    tenths = analyse(scores_csv(tmp_path / "d.csv", [0.1, 0.9] * 50))
    assert tenths["episodes_to_solve"] == 100

    early = analyse(scores_csv(tmp_path / "e.csv", [2.6] * 99))  # fewer than 100 episodes: no mean yet
    assert not early["solved"] and early["best_mean_100"] is None and early["episodes"] == 99


def synthetic_rows(tmp_path):
    """Rows of runs.csv for two setups, with their scores.csv, as collect() gives them."""
    rows = []
    plans = {
        "shared-ddpg": [150, 170, 210, 260, 300],  # episodes of zeros before 100 of 1.0: solved at +50
        "joint-td3": [300, 1000, None, None, None],  # None: 600 zeros, not solved within the cap
    }
    for name, plan in plans.items():
        for seed, zeros in enumerate(plan):
            folder = cs.run_dir(tmp_path, name, seed)
            folder.mkdir(parents=True)
            scores = [0.0] * 600 if zeros is None else [0.0] * zeros + [1.0] * 50
            row = analyse(scores_csv(folder / "scores.csv", scores))
            row.update(setup=name, seed=seed, run_dir=str(folder), gradient_steps_to_solve=None)
            row["status"] = "solved" if row["solved"] else "capped"
            if row["solved"]:
                row["gradient_steps_to_solve"] = 4 * row["env_steps_to_solve"]
            rows.append(row)
    return rows


def test_table_counts_unsolved_seeds_as_never_solving(tmp_path):
    rows = cs.parse_markdown_table(cs.markdown_table(synthetic_rows(tmp_path)))
    assert [r["setup"] for r in rows] == ["shared-ddpg", "joint-td3"]  # in the matrix's order
    shared, joint = rows
    assert shared["solved"] == "5/5" and shared["episodes to solve, median (range)"] == "260 (200-350)"
    assert (
        shared["env steps to solve, median"] == "2,600"
        and shared["gradient steps to solve, median"] == "10,400"
    )
    assert shared["wall-clock to solve, median"] == f"{130 / 60:.1f} min"
    assert shared["best 100-episode mean, median"] == "0.50" and shared["collapsed after solving"] == "-"
    assert joint["solved"] == "2/5"  # the median seed did not solve: no median
    assert joint["episodes to solve, median (range)"] == "unsolved (350-unsolved)"
    assert joint["wall-clock to solve, median"] == "unsolved"
    with pytest.raises(ValueError, match="not a Markdown table"):
        cs.parse_markdown_table("| a | b |\n| x | y |\n")


def test_caps_are_reached_at_the_first_of_timesteps_episodes_and_seconds():
    row = {"timesteps": 100, "episodes": 10, "wall_clock_s": 5.0}
    assert cs.Caps(100).reached(row) and not cs.Caps(101).reached(row)
    assert cs.Caps(10**6, episodes=10).reached(row) and not cs.Caps(10**6, episodes=11).reached(row)
    assert cs.Caps(10**6, seconds=5).reached(row) and not cs.Caps(10**6, seconds=5.5).reached(row)
    assert cs.Caps(7, 8, 9.0).record() == {"cap": 7, "cap_episodes": 8, "cap_seconds": 9.0}


RANKING_PLOTS = ("iqm", "performance_profile", "improvement")


def test_publish_replaces_the_readme_table_and_keeps_the_rest(tmp_path, monkeypatch):
    monkeypatch.setattr(stats, "REPS", 100)  # the ranking's bootstrap: fewer resamples, the same tables
    monkeypatch.setattr(stats, "POI_REPS", 100)
    rows = [{**dict.fromkeys(cs.CSV_COLUMNS), **r, "wall_clock_s": 360.0} for r in synthetic_rows(tmp_path)]
    rows[1]["resumes"] = 2
    rows[0]["machine"] = rows[1]["machine"] = "AMD EPYC, 2 cores, torch 2.13.0+cpu AVX2"
    readme = tmp_path / "README.md"
    old = f"{cs.PUBLISH_BEGIN}\n| old | table |\n{cs.PUBLISH_END}"
    readme.write_text(f"# before\n\n{old}\n\n## after\n")
    cs.publish(rows, tmp_path / "docs", readme)
    text = readme.read_text()
    assert text.startswith("# before\n\n") and text.endswith("\n\n## after\n") and "| old |" not in text
    block = text[text.index(cs.PUBLISH_BEGIN) : text.index(cs.PUBLISH_END)]
    line = block.splitlines()[1]
    assert line.startswith("10 runs: 7 solved, 3 capped; 1.0 hours of training")
    assert "maddpg: 0" in line and "joint-td3:" not in line and "shared-ddpg:" not in line
    assert "resumed from a checkpoint: shared-ddpg seed 1." in line
    assert "Machines (where each run's last session ran): AMD EPYC: 2, not recorded: 8." in line
    table = cs.parse_markdown_table(block[block.index("|") : block.index("Court steps to solve")])
    assert {r["setup"]: r["solved"] for r in table} == {"joint-td3": "2/5", "shared-ddpg": "5/5"}
    assert (tmp_path / "docs" / "benchmark" / "summary.md").read_text() in text
    published = cs.read_csv(tmp_path / "docs" / "benchmark" / "runs.csv")
    assert len(published) == 10 and all(r["run_dir"] == f"{r['setup']}/seed{r['seed']}" for r in published)
    for name in ("learning_curves", "episodes_to_solve", *RANKING_PLOTS):
        with Image.open(tmp_path / "docs" / "benchmark" / f"{name}.png") as image:
            assert image.format == "PNG"
    ranking = (tmp_path / "docs" / "benchmark" / "ranking.md").read_text()
    assert (
        ranking in text and "| 1 | shared-ddpg | 5 |" in ranking and "| shared-ddpg | joint-td3 |" in ranking
    )
    cs.publish(rows[:7], tmp_path / "docs", readme)  # again, fewer seeds: the block is replaced, once
    text = readme.read_text()
    assert text.count(cs.PUBLISH_BEGIN) == 1 and "joint-td3: 2, " in text
    readme.write_text("# no markers\n")
    with pytest.raises(ValueError, match="has no .*begin.* line followed by"):
        cs.publish(rows, tmp_path / "docs", readme)
    assert readme.read_text() == "# no markers\n"


@pytest.mark.slow
def test_publish_refuses_a_smoke_benchmark(smoke):
    with pytest.raises(SystemExit, match="holds no full benchmark .*smoke"):
        cs.main(["--publish", "--out", str(smoke[0])])


def test_plots_of_solved_and_unsolved_runs(tmp_path):
    rows = synthetic_rows(tmp_path)
    cs.plot_learning_curves(rows, tmp_path / "curves.png")
    cs.plot_episodes_to_solve(rows, tmp_path / "solve.png")
    for name in ("curves.png", "solve.png"):
        with Image.open(tmp_path / name) as image:
            assert image.format == "PNG"
            image.verify()


@pytest.mark.slow
def test_command_line_refuses_bad_selections(tmp_path, capsys, smoke):
    for argv, match in [
        (["--run", "joint-td3"], "--run NAME and --seed S go together"),
        (["--only", "joint-td4"], r"unknown setup\(s\) \['joint-td4'\].*'joint-ddpg'"),
    ]:
        with pytest.raises(SystemExit, match=match):
            cs.main([*argv, "--out", str(tmp_path)])
    assert not list(tmp_path.iterdir())  # nothing trained
    with pytest.raises(SystemExit, match="holds the results of a smoke benchmark, not of a full one"):
        cs.main(["--run", "joint-td3", "--seed", "1", "--out", str(smoke[0])])
    assert not (smoke[0] / "joint-td3" / "seed1").exists()
    cs.main(["--list"])
    listed = capsys.readouterr().out
    assert "--view independent --algo ddpg --config zoo_configs/ddpg.yml:seed-report" in listed
    assert (
        "--view shared --algo td3 --obs full" in listed and listed.count("python -m sb3_tennis.train") == 13
    )


def test_the_ranking_leaves_out_unfinished_runs_and_names_them(tmp_path, monkeypatch):
    from benchmarks import report

    monkeypatch.setattr(stats, "REPS", 50)
    monkeypatch.setattr(stats, "POI_REPS", 50)
    rows = [{**dict.fromkeys(cs.CSV_COLUMNS), **r} for r in synthetic_rows(tmp_path)]
    text = report.rank(rows, tmp_path)
    assert "| joint-td3 | 5 |" in text and "Left out" not in text
    rows[7]["status"] = "unfinished"  # joint-td3 seed 2: unsolved so far, its caps not reached yet
    text = report.rank(rows, tmp_path)
    assert text.startswith("Left out of the ranking, unfinished: joint-td3 seed 2.\n\n")
    assert "| joint-td3 | 4 |" in text and "| shared-ddpg | 5 |" in text  # 4 runs ranked, not 5
    assert (tmp_path / "ranking.md").read_text() == text
    for row in rows:
        row["status"] = "unfinished"
    assert report.rank(rows, tmp_path / "none").endswith("No finished run to rank yet.\n")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--cap-timesteps", "0"], "--cap-timesteps 0: expected a whole number >= 1"),
        (["--cap-timesteps", "1.7"], "--cap-timesteps 1.7: expected a whole number >= 1"),
        (["--cap-timesteps", "inf"], "--cap-timesteps inf: expected a whole number >= 1"),
        (["--cap-timesteps", "nan"], "--cap-timesteps nan: expected a whole number >= 1"),
        (["--cap-episodes", "-1"], "--cap-episodes -1: expected a whole number >= 0"),
        (["--cap-minutes", "-1"], "--cap-minutes -1: expected minutes > 0"),
        (["--after-solve", "-3"], "--after-solve -3: expected a whole number >= 0"),
        (["--run", "maddpg", "--seed", "0", "--only", "joint-td3"], "exactly one run: leave out --only$"),
        (["--run", "maddpg", "--seed", "0", "--seeds", "5"], "exactly one run: leave out --seeds$"),
        (["--seeds", "0", "-1"], "seed -1: expected an integer from 0 to 2147483647"),
        (["--run", "shared-ddpg", "--seed", str(2**32)], "seed 4294967296: expected an integer from 0"),
        (["--report", "--out", "missing"], "--report reads the run folders under missing: no such folder"),
        (["--report", "--storage", "missing.log"], "storage 'missing.log' does not exist"),
        (["--smoke", "--cap-minutes", "5", "--after-solve", "9"], "leave out --cap-minutes, --after-solve$"),
        (["--smoke", "--cap-episodes", "-1"], "--smoke runs 400 timesteps and stops: leave out --cap-ep"),
        (["--smoke", "--cap-episodes", "2450"], "leave out --cap-episodes$"),  # the default, given: refused
        (["--list", "--smoke"], "--smoke's tiny nets have none"),
    ],
)
def test_bad_flags_are_refused_before_anything_is_written(argv, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = [] if "--out" in argv else ["--out", "results"]
    with pytest.raises(SystemExit, match=message):
        cs.main([*argv, *out])
    assert not list(tmp_path.iterdir())


def test_the_listed_commands_carry_the_caps_and_folder_given(capsys):
    cs.main(["--list", "--out", "/tmp/r", "--cap-episodes", "1000", "--cap-minutes", "30"])
    listed = capsys.readouterr().out
    line = (
        "--seed S --total-timesteps 2000000 --max-episodes 1000 --max-seconds 1800 --out /tmp/r/maddpg/seedS"
    )
    assert line in listed and listed.count("--max-episodes 1000 --max-seconds 1800") == 13
    cs.main(["--list"])
    assert "--max-episodes 2450 --out benchmarks/results/shared-ddpg/seedS" in capsys.readouterr().out


def test_the_list_follows_the_setups_and_seeds_asked_for(capsys):
    cs.main(["--list", "--only", "maddpg", "seed-report", "--seeds", "3", "4"])
    listed = capsys.readouterr().out
    assert listed.count("python -m sb3_tennis.train") == 4 and "--algo td3" not in listed
    assert "--config zoo_configs/ddpg.yml:seed-report --seed 4 " in listed and "/maddpg/seed3" in listed
    cs.main(["--list", "--run", "joint-td3", "--seed", "7"])
    listed = capsys.readouterr().out
    assert listed.count("python -m sb3_tennis.train") == 1 and "--algo td3 --seed 7 " in listed
