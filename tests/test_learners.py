"""The registry of views and the independent learners' trainer: phases, opponent swaps at episode
boundaries only, one training for the callbacks, save and load."""

import numpy as np
import pytest
from stable_baselines3 import DDPG
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis import views
from sb3_tennis.learners import IndependentLearners
from sb3_tennis.train import DEFAULT_VIEW, ENV_IDS, VIEWS

TINY = dict(learning_starts=20, batch_size=16, buffer_size=2000, policy_kwargs={"net_arch": [8]}, verbose=0)


def test_the_registry_is_where_the_views_are_named():
    assert VIEWS == tuple(views.REGISTRY) == ("shared", "selfplay", "independent", "joint")
    assert ENV_IDS == {v.name: v.env_id for v in views.REGISTRY.values()} and DEFAULT_VIEW in VIEWS
    assert [v.name for v in views.REGISTRY.values() if v.gym_make] == ["selfplay", "joint"]
    assert views.get("independent").model_names == ("player_0", "player_1")
    assert views.get("joint").model_names == ("",) and not views.get("joint").full_obs
    assert views.of_env_id("sb3_tennis/TennisJoint-v0") is views.get("joint")
    with pytest.raises(ValueError, match=r"unknown view 'central'.*'shared'"):
        views.get("central")


@pytest.mark.parametrize(
    ("view", "kwargs", "match"),
    [
        ("shared", {"n_court": 2}, r"env_kwargs 'n_court' of the shared view .*not an argument.*'n_courts'"),
        ("joint", {"n_courts": 2}, r"'n_courts' of the joint view"),
        ("joint", {"obs": "local"}, r"'obs' of the joint view .*set by the view itself"),
        ("independent", {"side": "player_1"}, r"'side' of the independent view .*set by the view itself"),
        (
            "independent",
            {"pool_size": 3},
            r"'pool_size' of the independent view .*set by the independent learners",
        ),
        (
            "selfplay",
            {"render_mode": "human"},
            r"'render_mode' of the selfplay view .*training renders nothing",
        ),
    ],
)
def test_a_views_build_names_the_key_its_env_does_not_take(view, kwargs, match):
    with pytest.raises(ValueError, match=match):
        views.get(view).build("local", kwargs)


def test_build_gives_each_learner_its_side_and_the_court_settings():
    env = views.get("independent").build("full", {"max_cycles": 7}, seed=0, n_envs=2, model=1)
    assert env.get_attr("side_rule") == ["player_1", "player_1"] and env.observation_space.shape == (48,)
    assert [c.max_cycles for c in env.get_attr("courts")] == [7, 7]
    shared = views.get("shared").build("local", {"n_courts": 3, "observe_ball_velocity": True})
    assert shared.num_envs == 6 and shared.courts.observe_ball_velocity


class Opponents(BaseCallback):
    """Records, per step, which courts changed opponent, and which courts ended an episode."""

    def __init__(self):
        super().__init__()
        self.changes, self.last = [], None

    def _on_step(self):
        now = [id(o) for o in self.training_env.get_attr("opponent")]
        if self.last is not None:
            changed = [k for k, (a, b) in enumerate(zip(self.last, now)) if a != b]
            self.changes.append((changed, np.flatnonzero(self.locals["dones"]).tolist()))
        self.last = now
        return True


class Whole(BaseCallback):
    """What a callback of the trainer sees."""

    def __init__(self):
        super().__init__()
        self.starts = self.ends = 0
        self.timesteps = []
        self.read = set()  # what it read from "the model"

    def _on_training_start(self):
        self.starts += 1

    def _on_training_end(self):
        self.ends += 1

    def _on_step(self):
        self.timesteps.append(self.num_timesteps)
        stepper = self.model.models[self.model.current]
        model = self.model
        self.read.add((id(model.replay_buffer), model.train_freq.frequency, self.logger is stepper.logger))
        return True


def learners(phase_steps, max_cycles=30):
    view = views.get("independent")
    envs = [view.build("local", {"max_cycles": max_cycles}, seed=i, n_envs=2, model=i) for i in (0, 1)]
    models = [DDPG("MlpPolicy", env, seed=i, device="cpu", **TINY) for i, env in enumerate(envs)]
    watchers = [Opponents(), Opponents()]
    return IndependentLearners(models, phase_steps, [[watchers[0]], [watchers[1]]]), watchers


def test_independent_learners_swap_opponents_only_between_episodes():
    trainer, watchers = learners(phase_steps=50)  # 50 timesteps: 25 steps of 2 courts, mid-episode
    whole = Whole()
    trainer.learn(400, callback=[whole])
    assert [int(m.num_timesteps) for m in trainer.models] == [200, 200] and trainer.num_timesteps == 400
    assert (whole.starts, whole.ends) == (1, 1)  # one training, whatever the phases
    assert whole.timesteps == sorted(whole.timesteps) and whole.timesteps[-1] == 400
    assert whole.read == {(id(m.replay_buffer), 1, True) for m in trainer.models}  # the stepper's
    with pytest.raises(AttributeError, match="no_such_thing"):
        _ = trainer.no_such_thing
    with pytest.raises(AttributeError, match=r"no 'action_noise' of its own: set it on a learner"):
        trainer.action_noise = None  # it would reach neither learner
    swaps = 0
    for w in watchers:
        for changed, ended in w.changes:
            assert set(changed) <= set(ended), "an opponent changed inside an episode"
            swaps += len(changed)
    assert swaps > 0  # each learner met the other's newer copies


def test_a_callback_that_stops_ends_every_phase():
    trainer, _ = learners(phase_steps=20)

    class StopAt(BaseCallback):
        def _on_step(self):
            return self.num_timesteps < 70

    trainer.learn(1000, callback=[StopAt()])
    assert 70 <= trainer.num_timesteps < 80


def test_a_model_callback_that_stops_ends_the_training_too():
    trainer, _ = learners(phase_steps=20)

    class StopAt(BaseCallback):
        def _on_step(self):
            return self.num_timesteps < 30  # the learner's own timesteps

    trainer.model_callbacks[0].append(StopAt())
    trainer.learn(1000)
    assert [int(m.num_timesteps) for m in trainer.models] == [30, 20]  # not phase after phase to 1000


def test_a_schedule_runs_over_the_whole_training_not_each_phase():
    trainer, _ = learners(phase_steps=20)
    for m in trainer.models:
        m.learning_rate = m.lr_schedule = lambda progress: 1e-3 * progress
    seen = [[], []]

    class Progress(BaseCallback):
        def __init__(self, i):
            super().__init__()
            self.i = i

        def _on_step(self):
            seen[self.i].append(round(self.model._current_progress_remaining, 3))
            return True

    for i in (0, 1):
        trainer.model_callbacks[i].append(Progress(i))
    trainer.learn(200)  # 100 timesteps each: 50 steps of 2 courts, in phases of 10 steps
    for s in seen:
        assert s == sorted(s, reverse=True) and s[0] > 0.95 and s[-1] < 0.05  # once from 1 to 0


def test_each_learner_keeps_one_tensorboard_writer_over_its_phases(tmp_path):
    trainer, _ = learners(phase_steps=20)
    for m in trainer.models:
        m.tensorboard_log = str(tmp_path)
    trainer.learn(200)  # 5 phases each
    for i in (0, 1):
        assert len(list(tmp_path.glob(f"run_player_{i}_*/events.out.tfevents.*"))) == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"model_callbacks": [[]]}, r"model_callbacks: one list per learner \(two\), got 1"),
        ({"phase_steps": None}, r"phase_steps None: expected an integer >= 1"),
        (
            {"phase_steps": 21},
            r"phase_steps 21: expected a multiple of a learner's rollout \(train_freq 1 x 2 envs",
        ),
    ],
)
def test_bad_trainer_arguments_are_refused_before_any_training(kwargs, match):
    trainer, _ = learners(phase_steps=20)
    with pytest.raises(ValueError, match=match):
        IndependentLearners(trainer.models, **{"phase_steps": 20, **kwargs})
    assert [int(m.num_timesteps) for m in trainer.models] == [0, 0]


def test_independent_learners_save_load_and_go_on_with_their_phase(tmp_path):
    trainer, _ = learners(phase_steps=40)
    trainer.learn(60)  # learner 0: 40, learner 1: 20 of its first phase
    buffers = trainer.save_replay_buffer(tmp_path / "buffer.pkl")  # both, as a CheckpointCallback asks
    assert [p.name for p in buffers] == ["buffer_player_0.pkl", "buffer_player_1.pkl"]
    assert all(p.stat().st_size > 1000 for p in buffers)
    assert [int(m.num_timesteps) for m in trainer.models] == [40, 20]
    paths = trainer.save(tmp_path)
    assert [p.name for p in paths] == ["model_player_0.zip", "model_player_1.zip"]
    view = views.get("independent")
    envs = [view.build("local", {}, seed=i, n_envs=2, model=i) for i in (0, 1)]
    again = IndependentLearners.load(tmp_path, DDPG, envs, phase_steps=40)
    assert again.num_timesteps == 60
    again.learn(20)  # the rest of learner 1's phase
    assert [int(m.num_timesteps) for m in again.models] == [40, 40]


def test_a_checkpoint_callback_saves_both_learners_beside_its_zip_name(tmp_path):
    from stable_baselines3.common.callbacks import CheckpointCallback

    trainer, _ = learners(phase_steps=20)
    trainer.learn(
        40, callback=[CheckpointCallback(save_freq=20, save_path=str(tmp_path), name_prefix="ckpt")]
    )
    saved = sorted(p.name for p in tmp_path.iterdir())
    assert "ckpt_40_steps_player_0.zip" in saved and "ckpt_40_steps_player_1.zip" in saved
    assert all(p.is_file() for p in tmp_path.iterdir())  # files, not a folder named *.zip
    view = views.get("independent")
    envs = [view.build("local", {}, seed=i, n_envs=2, model=i) for i in (0, 1)]
    again = IndependentLearners.load(tmp_path / "ckpt_40_steps.zip", DDPG, envs, phase_steps=20)
    assert [int(m.num_timesteps) for m in again.models] == [20, 20]


def test_a_folder_named_like_a_zip_is_still_a_folder(tmp_path):
    folder = tmp_path / "old_checkpoint.zip"
    folder.mkdir()
    assert IndependentLearners.paths(folder) == [folder / "model_player_0.zip", folder / "model_player_1.zip"]
    assert IndependentLearners.paths(tmp_path / "C.ZIP") == [
        tmp_path / "C_player_0.zip",
        tmp_path / "C_player_1.zip",
    ]
