"""The Gymnasium views and the PettingZoo env import neither torch nor SB3 (the package's base
install has neither); what needs them loads on first use. Each check runs in a fresh interpreter."""

import subprocess
import sys
import textwrap

import pytest

BLOCK = """
import sys

class Blocked:
    '''Refuses torch and SB3, as an interpreter without the [train] extra would.'''

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("torch", "stable_baselines3"):
            raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)", name=name)
        return None

sys.meta_path.insert(0, Blocked())
"""


def run(code: str) -> str:
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def test_views_and_pettingzoo_env_work_without_torch_and_sb3():
    out = run(
        BLOCK
        + """
import gymnasium as gym
import numpy as np

import sb3_tennis
from sb3_tennis import tennis_v0
from sb3_tennis.wrappers import OpponentPool, TennisJointEnv, TennisSelfPlayEnv, full_observations

for env_id in ("sb3_tennis/TennisJoint-v0", "sb3_tennis/TennisSelfPlay-v0"):
    for kwargs in ({}, {"obs": "full"}):
        env = gym.make(env_id, max_cycles=20, **kwargs)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            done = terminated or truncated
        assert "episode_score" in info
        env.close()
selfplay = gym.make("sb3_tennis/TennisSelfPlay-v0", opponent=lambda obs: np.zeros(2, np.float32))
selfplay.reset(seed=1)
selfplay.step(np.zeros(2, np.float32))
for factory in (tennis_v0.parallel_env, tennis_v0.env, tennis_v0.raw_env):
    env = factory()
    env.reset(seed=0)
par = tennis_v0.parallel_env()
par.reset(seed=0)
par.step({agent: par.action_space(agent).sample() for agent in par.agents})
try:
    from sb3_tennis.wrappers import SelfPlayCallback  # noqa: F401
except ModuleNotFoundError as e:
    print("lazy:", e.name)
print("torch" in sys.modules, "stable_baselines3" in sys.modules)
"""
    )
    assert out.splitlines() == ["lazy: torch", "False False"]


def test_gym_make_leaves_torch_unimported():
    out = run(
        """
import sys

import gymnasium as gym

import sb3_tennis
from sb3_tennis import tennis_v0

gym.make("sb3_tennis/TennisJoint-v0").reset(seed=0)
gym.make("sb3_tennis/TennisSelfPlay-v0").reset(seed=0)
tennis_v0.env().reset(seed=0)
print(sorted(name for name in ("torch", "stable_baselines3") if name in sys.modules))
"""
    )
    assert out.strip() == "[]"


def test_the_torch_names_are_exported_where_they_were():
    import sb3_tennis.wrappers
    from sb3_tennis.wrappers import FrozenPolicy, SelfPlayCallback, TennisSharedVecEnv, selfplay, snapshots
    from sb3_tennis.wrappers.selfplay import SelfPlayCallback as ZooName  # the zoo configs' dotted name

    assert ZooName is SelfPlayCallback is snapshots.SelfPlayCallback
    assert selfplay.FrozenPolicy is FrozenPolicy is snapshots.FrozenPolicy
    assert TennisSharedVecEnv.__module__ == "sb3_tennis.wrappers.shared"
    assert set(sb3_tennis.wrappers.__all__) <= set(dir(sb3_tennis.wrappers))
    for module in (sb3_tennis.wrappers, selfplay):
        with pytest.raises(AttributeError, match=f"module '{module.__name__}' has no attribute 'NoSuchName'"):
            module.NoSuchName  # noqa: B018


def test_the_learning_curve_leaves_the_users_matplotlib_backend_alone(tmp_path):
    """Reading scores imports no matplotlib, and drawing the curve (as train() does) sets no backend:
    a notebook's inline plots or a window of render_mode="human" keep theirs."""
    csv = tmp_path / "scores.csv"
    csv.write_text("episode,score,mean_100\n1,0.1,0.1\n2,0.0,0.05\n")
    out = run(
        f"""
import os, sys
import sb3_tennis.plot as plot
print("matplotlib" in sys.modules, len(plot.read_scores({str(csv)!r})["score"]))
import matplotlib
matplotlib.use("svg")
plot.plot_scores({str(csv)!r}, {str(tmp_path / "scores.png")!r})
print(matplotlib.get_backend(), os.path.getsize({str(tmp_path / "scores.png")!r}) > 0)
"""
    )
    assert out.split() == ["False", "2", "svg", "True"]


def test_the_views_that_are_not_gymnasium_envs_say_so_after_a_plain_import():
    """gym.make on the shared or independent view's id explains what to use, without rl_zoo3, torch or
    SB3 (rather than Gymnasium's "doesn't exist")."""
    out = run(
        BLOCK
        + """
import gymnasium as gym
import sb3_tennis
for env_id in ("sb3_tennis/TennisShared-v0", "sb3_tennis/TennisIndependent-v0"):
    try:
        gym.make(env_id)
    except gym.error.Error as e:
        print(type(e).__name__, "|", str(e).split(":")[0])
print("rl_zoo3" in sys.modules)
"""
    )
    assert out.splitlines() == [
        "Error | sb3_tennis/TennisShared-v0 is a VecEnv (two rows per court, one model for both rackets), "
        "not a gym.Env",
        "Error | sb3_tennis/TennisIndependent-v0 is two learners, each playing a frozen copy of the other in "
        "alternating phases",
        "False",
    ]


@pytest.mark.parametrize(
    "imports",
    ["import sb3_tennis\nimport stable_baselines3", "import stable_baselines3\nimport sb3_tennis"],
)
def test_the_policy_alias_works_whichever_is_imported_first(imports):
    out = run(
        imports
        + """
import gymnasium as gym
from stable_baselines3 import DDPG, TD3

for algo in (DDPG, TD3):
    model = algo("CoursePolicy", gym.make("sb3_tennis/TennisJoint-v0"), learning_starts=0)
    print(type(model.policy).__name__)
"""
    )
    assert out.split() == ["CoursePolicy", "CoursePolicy"]
