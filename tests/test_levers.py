"""benchmarks/levers.py: a variant is the default entry with its overrides, and a run is recorded."""

import csv

import pytest
import yaml

from benchmarks import levers


def test_a_variant_trains_the_base_entry_with_its_overrides(tmp_path, monkeypatch):
    calls = []

    def fake_train(setup, **kwargs):
        calls.append((setup, kwargs))
        return {"solved_at": 321, "episodes": 421, "env_steps": 9000, "timesteps": 18000,
                "gradient_steps": 36000, "wall_clock": 12.5, "best_mean": 0.61, "stopped_by": "solved",
                "machine": "x"}  # fmt: skip

    monkeypatch.setattr(levers, "train", fake_train)
    row = levers.run_variant("full-2courts", 3, tmp_path, cap_episodes=50, cap_seconds=7)
    ((setup, kwargs),) = calls
    assert (setup.view, setup.algo, setup.obs, setup.seed) == ("shared", "ddpg", "full", 3)
    file, entry = setup.config.rsplit(":", 1)
    written = yaml.safe_load(open(file))[entry]
    base = levers.base_entry(entry="ddpg:shared-8courts")
    assert written == {**base, "env_kwargs": {"n_courts": 2}} and "obs" not in written
    assert kwargs["out"] == tmp_path / "full-2courts" / "seed3"
    assert (setup.max_episodes, setup.max_seconds) == (50, 7) and "callbacks" not in kwargs
    assert setup.total_timesteps == 10**8 and row["cap_steps"] == ""  # no step cap: the caps above stop it
    assert row["solved_at"] == 321 and row["variant"] == "full-2courts"
    rows = list(csv.DictReader(open(tmp_path / "levers.csv")))
    assert rows == [{k: str(v) for k, v in row.items()}]


def test_an_unknown_variant_is_refused_with_the_known_ones(tmp_path):
    with pytest.raises(ValueError, match=r"unknown variant 'fast'.*'base'"):
        levers.run_variant("fast", 0, tmp_path, 10, 10)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["base", "nope"], r"unknown variant\(s\) \['nope'\]"),
        (["base", "--seed", "0", "-1"], "--seed -1: expected an integer from 0 to 2147483647"),
        (["base", "--cap-episodes", "0"], "--cap-episodes 0: expected an integer >= 1"),
        (["base", "--cap-seconds", "0"], "--cap-seconds 0: expected seconds > 0"),
        (["base", "--cap-steps", "0"], "--cap-steps 0: expected an integer >= 1"),
    ],
)
def test_bad_variants_seeds_and_caps_are_refused_before_any_run(argv, message, tmp_path, monkeypatch):
    monkeypatch.setattr(levers, "train", lambda *a, **k: pytest.fail("trained"))
    with pytest.raises(SystemExit, match=message):
        levers.main([*argv, "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


def test_a_step_cap_is_the_runs_budget_of_timesteps_and_is_recorded(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(levers, "train", lambda setup, **kw: calls.append(setup) or {"env_steps": 40000})
    levers.main(["joint-entry", "--cap-steps", "40000", "--cap-seconds", "5400", "--out", str(tmp_path)])
    (setup,) = calls
    assert (setup.view, setup.algo) == ("joint", "maddpg")
    assert (setup.total_timesteps, setup.max_seconds) == (40000, 5400)
    written = yaml.safe_load(open(setup.config.rsplit(":", 1)[0]))["joint-entry"]
    assert (written["learning_rate"], written["tau"]) == (2e-4, 0.005)  # the hand-set joint entry's
    (row,) = csv.DictReader(open(tmp_path / "levers.csv"))
    assert (row["cap_steps"], row["cap_seconds"]) == ("40000", "5400.0")


def test_course_variants_start_from_the_course_entry(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(levers, "train", lambda setup, **kw: calls.append(setup) or {})
    levers.run_variant("course-td3-no-delay", 0, tmp_path, 10, 10)
    (setup,) = calls
    assert (setup.view, setup.algo) == ("shared", "td3")
    file, name = setup.config.rsplit(":", 1)
    written = yaml.safe_load(open(file))[name]
    assert written == {**levers.base_entry(entry="ddpg:course"), "policy_delay": 1}
    assert written["policy"] == "CoursePolicy"


def test_a_rerun_skips_the_runs_already_recorded(tmp_path, monkeypatch, capsys):
    seeds = []
    monkeypatch.setattr(levers, "train", lambda setup, **kw: seeds.append(setup.seed) or {"solved_at": 5})
    levers.main(["course", "--seed", "0", "1", "--out", str(tmp_path)])
    levers.main(["course", "--seed", "0", "1", "2", "--out", str(tmp_path)])
    assert seeds == [0, 1, 2]
    assert "course seed 1: in" in capsys.readouterr().out


def test_the_ablation_table_counts_an_unsolved_seed_as_never_solving():
    def row(variant, seed, solved_at, steps, wall):
        counts = {"env_steps": str(steps), "gradient_steps": str(4 * steps), "wall_clock": str(wall)}
        return {"variant": variant, "seed": str(seed), "solved_at": str(solved_at or ""), **counts}

    rows = [
        row("course", 0, 600, 30_000, 600),
        row("course", 1, None, 90_000, 1800),
        row("course", 2, 500, 20_000, 300),
    ]
    rows += [row("course-utd8", 0, 400, 15_000, 900), row("course-utd8", 1, None, 50_000, 1800)]
    rows += [row("course-utd8", 2, None, 50_000, 1800)]
    lines = levers.table(rows).splitlines()
    assert lines[2] == "| course | - | 2/3 | 600 | 30,000 | 120,000 | 10.0 min |"
    assert lines[3] == (
        "| course-utd8 | gradient_steps: 8 | 1/3 | unsolved | unsolved | unsolved | unsolved |"
    )


def test_the_table_names_a_callback_lever_by_its_class_and_arguments():
    row = {"variant": "course-episode200", "seed": "0", "solved_at": "274", "env_steps": "26526"}
    row.update(gradient_steps="66992", wall_clock="661")
    line = levers.table([row]).splitlines()[2]
    lever = "callback: UpdatesPerEpisodeCallback(updates=200, max_per_step=32)"
    assert line.startswith(f"| course-episode200 | {lever} | 1/1 | 274 |")
    row = {**row, "variant": "seed-report", "solved_at": ""}  # another entry than the baseline's: named
    line = levers.table([row]).splitlines()[2]
    assert line.startswith("| seed-report | view: independent, entry: ddpg:seed-report | 0/1 | unsolved |")


def test_a_row_joins_an_older_levers_csv_under_todays_columns(tmp_path, monkeypatch):
    old = levers.COLUMNS[: levers.COLUMNS.index("best_mean")]  # the columns before best_mean
    (tmp_path / "levers.csv").write_text(",".join(old) + "\ncourse,0,888,888,42200,84400,168668,1454.3\n")
    monkeypatch.setattr(levers, "train", lambda setup, **kw: {"solved_at": 5, "machine": "AMD EPYC, 2 cores"})
    levers.run_variant("course", 1, tmp_path, 10, 10)
    rows = list(csv.DictReader(open(tmp_path / "levers.csv")))
    assert [(r["seed"], r["solved_at"], r["machine"]) for r in rows] == [
        ("0", "888", ""),
        ("1", "5", "AMD EPYC, 2 cores"),
    ]
    assert rows[0]["wall_clock"] == "1454.3" and list(rows[0]) == list(levers.COLUMNS)


def test_runs_of_two_cpus_get_a_row_each_and_a_machine_column():
    def row(seed, solved_at, machine):
        return {"variant": "course", "seed": str(seed), "solved_at": str(solved_at), "env_steps": "100",
                "gradient_steps": "400", "wall_clock": "60", "machine": machine}  # fmt: skip

    rows = [row(0, 800, "Intel Xeon"), row(1, 900, "Intel Xeon"), row(0, 500, "AMD EPYC, 2 cores, torch")]
    lines = levers.table(rows).splitlines()
    assert lines[0].startswith("| variant | what it changes | machine | solved |")
    assert lines[2].startswith("| course | - | Intel Xeon | 2/2 | 850 |")
    assert lines[3].startswith("| course | - | AMD EPYC | 1/1 | 500 |")
    assert "machine" not in levers.table(rows[:2]).splitlines()[0]  # one CPU: no column


def test_a_seed_counts_once_a_cpu_group_by_its_furthest_run():
    def row(seed, solved_at, steps, machine, wall="60"):
        return {"variant": "course", "seed": str(seed), "solved_at": solved_at, "env_steps": str(steps),
                "gradient_steps": "1", "wall_clock": wall, "machine": machine}  # fmt: skip

    epyc, newer_epyc = "AMD EPYC family 23 model 1, 2 cores", "AMD EPYC family 26 model 2, 2 cores"
    rows = [row(3, "", 26_763, epyc, wall="1200"), row(3, "405", 30_000, newer_epyc, wall="600")]
    rows += [row(4, "", 50_000, epyc), row(4, "", 20_000, newer_epyc)]  # unsolved both: the longer
    rows += [row(3, "", 90_000, "Intel Xeon")]  # another group: another run of seed 3
    assert [(r["seed"], r["env_steps"]) for r in levers.distinct_runs(rows, ["course"])] == [
        ("3", "30000"), ("4", "50000"), ("3", "90000"),
    ]  # fmt: skip
    lines = levers.table(rows).splitlines()
    assert lines[2] == "| course | - | AMD EPYC | 1/2 | unsolved | unsolved | unsolved | unsolved |"
    assert lines[3].startswith("| course | - | Intel Xeon | 0/1 |") and len(lines) == 4
    one_group = levers.table(rows[:2]).splitlines()
    assert one_group[2] == "| course | - | 1/1 | 405 | 30,000 | 1 | 10.0 min |"  # the cut-short run left out
    again = [row(3, "405", 30_000, epyc, wall="900"), row(5, "300", 20_000, epyc, wall="1500")]
    cells = levers.table(rows[:2] + again).splitlines()[2].split(" | ")  # each CPU's wall-clock
    assert cells[2:5] == ["2/2", "352", "25,000"]
    assert cells[6] == "10.0 min (AMD EPYC family 26 model 2, 1); 20.0 min (AMD EPYC family 23 model 1, 2) |"


def test_rank_orders_variants_by_court_steps_with_rliables_intervals():
    def row(variant, seed, steps, solved=True):
        solved_at = "100" if solved else ""
        return {"variant": variant, "seed": str(seed), "solved_at": solved_at, "env_steps": str(steps)}

    rows = [row("slow", s, 40_000 + 1000 * s) for s in range(4)] + [row("slow", 4, 90_000, solved=False)]
    rows += [row("fast", s, 10_000 + 1000 * s) for s in range(5)] + [row("other", 0, 5)]
    rows += [{**row("fast", 0, 10_000), "machine": "another CPU"}]  # the same run reproduced: counted once
    text = levers.rank(rows, ["slow", "fast"], reps=200)
    assert "| 1 | fast | 5 |" in text and "| 2 | slow | 5 |" in text  # "other" is not asked for
    assert "unsolved runs count as 90.0k" in text
    assert "| fast | slow | 1.00 (1.00-1.00) | 0.008 | 0.008 | yes |" in text  # 5 beat 5: p = 2/252
    with pytest.raises(ValueError, match=r"variants with runs; got \['fast', 'nope'\] \(nope: no runs"):
        levers.rank(rows, ["fast", "nope"])


def test_rank_compares_runs_of_one_cpu_with_each_other_only():
    def row(variant, seed, steps, machine):
        return {"variant": variant, "seed": str(seed), "solved_at": "100", "env_steps": str(steps),
                "machine": machine}  # fmt: skip

    rows = [row("base", s, 30_000 + s, "Intel Xeon") for s in range(4)]
    rows += [row("base", s, 20_000 + s, "AMD EPYC") for s in range(4)]
    rows += [row("lever", s, 25_000 + s, "AMD EPYC") for s in range(4)]
    text = levers.rank(rows, ["base", "lever"], reps=100)
    assert "| 1 | base (AMD EPYC) | 4 |" in text and "| 2 | lever (AMD EPYC) | 4 |" in text
    assert "| 3 | base (Intel Xeon) | 4 |" in text  # not pooled with the EPYC runs
    assert "| 2 | lever | 4 |" in levers.rank(rows[4:], ["base", "lever"], reps=100)  # one CPU: plain names
    newer = [row("lever", s, 26_000 + s, "AMD EPYC family 26 model 2") for s in range(4, 6)]  # the same runs
    text = levers.rank(rows + newer, ["base", "lever"], reps=100)
    assert "| 2 | lever (AMD EPYC) | 6 |" in text and "family 26" not in text


def test_power_takes_a_variants_distinct_solved_runs_and_refuses_unsolved_ones(capsys, tmp_path):
    def row(variant, seed, steps, solved=True, machine=""):
        return {"variant": variant, "seed": str(seed), "solved_at": "100" if solved else "",
                "env_steps": str(steps), "gradient_steps": "9", "machine": machine}  # fmt: skip

    rows = [row("base", s, 30_000 + 5_000 * s) for s in range(4)] + [row("base", 0, 30_000, machine="other")]
    text = levers.power(rows + [row("lever", 0, 1, solved=False)], "base", 2.0)
    assert text.startswith("base: 4 runs, court steps to solve 30,000 to 45,000\n")  # the reproduced run once
    assert "| 4 | 1.00 | 0.00 |" in text  # 4 a side, every faster run under every base run: p = 2/70
    with pytest.raises(ValueError, match="lever has 1 in levers.csv, 1 of them unsolved"):
        levers.power(rows + [row("lever", 0, 1, solved=False)], "lever", 1.5)
    for r in rows:
        levers.append_row(tmp_path / "levers.csv", r)
    levers.main(["--power", "base", "--ratio", "2", "--out", str(tmp_path)])
    assert "| 2 | 0.00 |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        levers.main(["--power", "base", "--ratio", "1", "--out", str(tmp_path)])
    assert "a --ratio above 1 (got 1)" in capsys.readouterr().err


def test_rank_with_plots_writes_rliables_plots_and_plots_alone_is_refused(capsys, tmp_path):
    rows = [
        {"variant": v, "seed": str(s), "solved_at": "100", "env_steps": str(base + 1000 * s), "machine": ""}
        for v, base in (("slow", 40_000), ("fast", 10_000))
        for s in range(4)
    ]
    for r in rows:
        levers.append_row(tmp_path / "levers.csv", r)
    levers.main(["--rank", "slow", "fast", "--out", str(tmp_path), "--plots", str(tmp_path / "plots")])
    assert "| 1 | fast | 4 |" in capsys.readouterr().out
    pngs = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert pngs == ["improvement.png", "iqm.png", "performance_profile.png"]
    assert all((tmp_path / "plots" / p).stat().st_size > 1000 for p in pngs)
    with pytest.raises(SystemExit):
        levers.main(["--report", "--out", str(tmp_path), "--plots", str(tmp_path / "other")])
    assert "--plots goes with --rank" in capsys.readouterr().err
    assert not (tmp_path / "other").exists()


def test_a_variant_or_seed_named_twice_runs_once_and_a_finished_run_is_not_resumed(tmp_path, monkeypatch):
    seeds = []

    def fake_train(setup, **kwargs):
        seeds.append(setup.seed)
        return {"solved_at": 5, "episodes": 5, "stopped_by": "solved"}

    monkeypatch.setattr(levers, "train", fake_train)
    levers.main(["course", "course", "--seed", "0", "0", "1", "--out", str(tmp_path)])
    assert seeds == [0, 1]
    rows = list(csv.DictReader(open(tmp_path / "levers.csv")))
    assert [(r["variant"], r["seed"]) for r in rows] == [("course", "0"), ("course", "1")]
    # seed 2 finished (summary.json written, a checkpoint beside it) and was killed before its row
    folder = tmp_path / "course" / "seed2"
    (folder / "checkpoint").mkdir(parents=True)
    (folder / "checkpoint" / "state.json").write_text("{}")
    (folder / "summary.json").write_text('{"solved_at": 77, "episodes": 77, "stopped_by": "solved"}')
    (folder / "run.yml").write_text(yaml.safe_dump({"setup": {"max_episodes": 300, "max_seconds": 60}}))
    row = levers.run_variant("course", 2, tmp_path, cap_episodes=999, cap_seconds=999)
    assert seeds == [0, 1] and row["solved_at"] == 77 and row["resumes"] == 0
    assert (row["stopped_by"], row["cap_episodes"], row["cap_seconds"]) == ("solved", 300, 60)


def test_a_refused_resume_does_not_count_as_one(tmp_path, monkeypatch):
    def refused(setup, **kwargs):
        raise ValueError("another process holds the run")

    monkeypatch.setattr(levers, "train", refused)
    folder = tmp_path / "course" / "seed0"
    (folder / "checkpoint").mkdir(parents=True)
    (folder / "checkpoint" / "state.json").write_text("{}")
    (folder / "resumes.txt").write_text("2")
    with pytest.raises(ValueError, match="another process"):
        levers.run_variant("course", 0, tmp_path, cap_episodes=30, cap_seconds=9)
    assert (folder / "resumes.txt").read_text() == "2"


def test_a_run_another_process_trains_is_skipped_and_the_next_runs(tmp_path, monkeypatch, capsys):
    from sb3_tennis.run import Run

    trained = []

    def fake_train(setup, out=None, **kwargs):
        with Run(out).claimed():  # seed 0's folder is held below: refused as train() refuses it
            trained.append(setup.seed)
        return {"solved_at": 5, "episodes": 5, "stopped_by": "solved"}

    monkeypatch.setattr(levers, "train", fake_train)
    with Run(tmp_path / "course" / "seed0").claimed():  # another process's run (a lock is per open file)
        levers.main(["course", "--seed", "0", "1", "--out", str(tmp_path)])
    assert trained == [1]
    assert "course seed 0: skipped, run folder" in capsys.readouterr().out
    rows = list(csv.DictReader(open(tmp_path / "levers.csv")))
    assert [(r["variant"], r["seed"]) for r in rows] == [("course", "1")]


@pytest.mark.parametrize("flag", ["--report", "--rank"])
def test_report_and_rank_without_runs_say_so(flag, tmp_path, capsys):
    with pytest.raises(SystemExit):
        levers.main([flag, *(["a", "b"] if flag == "--rank" else []), "--out", str(tmp_path)])
    assert f"no levers.csv in --out {tmp_path}" in capsys.readouterr().err


def test_a_command_with_nothing_to_do_says_so(tmp_path, capsys):
    with pytest.raises(SystemExit):
        levers.main(["--out", str(tmp_path)])
    assert "name the variants to run" in capsys.readouterr().err


def test_a_run_killed_before_its_row_is_continued_from_its_checkpoint(tmp_path, monkeypatch):
    calls = []

    def fake_train(setup, **kwargs):
        calls.append((setup, kwargs))
        return {"solved_at": None, "episodes": 30, "env_steps": 900, "wall_clock": 9.0, "machine": "x"}

    monkeypatch.setattr(levers, "train", fake_train)
    folder = tmp_path / "course" / "seed4"
    levers.run_variant("course", 4, tmp_path, cap_episodes=30, cap_seconds=9)
    assert calls[-1][1]["out"] == folder and calls[-1][1]["overwrite"]  # no checkpoint: nothing to keep
    (folder / "checkpoint").mkdir()
    (folder / "checkpoint" / "state.json").write_text("{}")  # a checkpoint, and no row since: killed
    for n in (1, 2):
        row = levers.run_variant("course", 4, tmp_path, cap_episodes=40, cap_seconds=12)
        setup, kwargs = calls[-1]
        assert kwargs["resume"] == folder and "out" not in kwargs
        assert (setup.max_episodes, setup.max_seconds) == (40, 12)  # the caps given now
        assert row["resumes"] == n
    rows = list(csv.DictReader(open(tmp_path / "levers.csv")))
    assert [r["resumes"] for r in rows] == ["0", "1", "2"]


def test_cpu_keeps_one_groups_runs_and_an_unknown_group_is_refused_naming_the_groups(capsys, tmp_path):
    for variant, base in (("slow", 40_000), ("fast", 10_000)):
        for s in range(4):
            for machine, shift in (
                ("AMD EPYC family 26 model 2, 2 cores", 0),
                ("Intel Xeon, 2 cores", 50_000),
            ):
                row = {"variant": variant, "seed": str(s), "solved_at": "100", "episodes": "100",
                       "env_steps": str(base + shift + 1000 * s), "gradient_steps": "9", "wall_clock": "60",
                       "machine": machine}  # fmt: skip
                levers.append_row(tmp_path / "levers.csv", row)
    levers.main(["--rank", "slow", "fast", "--out", str(tmp_path), "--cpu", "AMD EPYC"])
    text = capsys.readouterr().out
    assert "| 1 | fast | 4 |" in text and "| 2 | slow | 4 |" in text and "Xeon" not in text
    levers.main(["--report", "--out", str(tmp_path), "--cpu", "Intel Xeon"])
    assert "| slow | - | 4/4 | 100 | 91,500 |" in capsys.readouterr().out  # one group: no machine column
    with pytest.raises(
        SystemExit, match=r"--cpu 'Intel': levers.csv has runs of \['AMD EPYC', 'Intel Xeon'\]"
    ):
        levers.main(["--report", "--out", str(tmp_path), "--cpu", "Intel"])
    with pytest.raises(SystemExit):
        levers.main(["slow", "--out", str(tmp_path), "--cpu", "AMD EPYC"])
    assert "--cpu goes with --report, --rank or --power" in capsys.readouterr().err


def test_the_default_variant_is_the_entry_make_train_trains():
    """course-episode200-tau005 is the default's row of the ablation: the shared view's zoo entry."""
    overrides = dict(levers.VARIANTS["course-episode200-tau005"])
    base = levers.base_entry(entry=overrides.pop("entry"))
    assert {**base, **overrides} == levers.base_entry()  # base_entry(): TennisShared-v0 of ddpg.yml
