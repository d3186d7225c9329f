import base64
import json
import os
import zipfile

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis import core
from sb3_tennis.tennis import TennisParallelEnv

A, B = core.AGENT_A, core.AGENT_B
torch.set_num_threads(1)  # tiny networks: one thread is fastest, as train() sets (two spin on a busy machine)


def place(env_or_courts, ball=None, rackets=None, last_hitter=None, court=0):
    """Put bodies where a test wants them. ``ball`` is (x, y, vx, vy); ``rackets`` maps an agent
    index to its (x, y, vx, vy)."""
    courts = getattr(env_or_courts, "core", env_or_courts)
    if ball is not None:
        courts.bodies[court, 0:4] = ball
    for agent, state in (rackets or {}).items():
        c = core.racket_column(agent)
        courts.bodies[court, c : c + 4] = state
    if last_hitter is not None:
        courts.flags[court, core.LAST_HITTER] = last_hitter
    courts.flags[court, core.PREV_OVERLAP] = 0


def park_rackets(env, **kw):
    """Both rackets at rest on the floor, far from the net and from the ball's usual path."""
    rest = float(core.RACKET_REST_Y)
    place(env, rackets={A: (-10.0, rest, 0, 0), B: (10.0, rest, 0, 0)}, **kw)


def act(a_b=(0.0, 0.0), a_a=(0.0, 0.0)):
    """Action dict: racket B (player_0) and racket A (player_1)."""
    return {"player_0": np.array(a_b, np.float32), "player_1": np.array(a_a, np.float32)}


def in_ci() -> bool:
    """CI sets ``CI`` (``CI=true``), and provides the services the tests need."""
    return os.environ.get("CI", "").lower() not in ("", "0", "false")


def service_missing(message: str) -> None:
    """A test's external service (a database server) is unreachable: skip the test with the
    reason, except in CI, which provides the service, where the test fails."""
    if in_ci():
        pytest.fail(f"{message} (CI must provide it: .ci/run starts it)")
    pytest.skip(f"{message} (skipped outside CI)")


@pytest.fixture
def env():
    e = TennisParallelEnv()
    e.reset(seed=0)
    return e


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """Run folders of ``python -m sb3_tennis.train``, 300 timesteps with 16-unit networks each: a
    self-play DDPG, a MADDPG, an independent DDPG and a joint-view TD3 (one 48-in/4-out network)."""
    import yaml

    from sb3_tennis.train import Setup, train

    root = tmp_path_factory.mktemp("runs")
    entry = dict(learning_starts=50, batch_size=32, buffer_size=5000, policy_kwargs="dict(net_arch=[16])")
    (root / "tiny.yml").write_text(yaml.safe_dump({"tiny": entry}))
    setups = {
        "selfplay": Setup(view="selfplay"),
        "maddpg": Setup(view="joint", algo="maddpg"),
        "independent": Setup(view="independent", phase_steps=100),
        "joint": Setup(view="joint", algo="td3"),
    }
    for name, setup in setups.items():
        setup.config, setup.total_timesteps = f"{root / 'tiny.yml'}:tiny", 300
        train(setup, root / name, progress_bar=False, verbose=0)
    return {name: root / name for name in setups}


class FailBeforeTraining(BaseCallback):
    """A callback that raises while ``learn()`` sets up, before the first episode (and before
    scores.csv exists). A config names it ``tests.conftest.FailBeforeTraining``."""

    def _init_callback(self) -> None:
        raise RuntimeError("the callback failed before the first episode")

    def _on_step(self) -> bool:
        return True


class Touch:
    """A pickle that runs code when it is read: it creates the file ``path``."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.path}",))


def with_item(model_zip, out, key, obj):
    """A copy of the SB3 model file ``model_zip`` whose pickled item ``key`` is ``obj``."""
    import cloudpickle

    with zipfile.ZipFile(model_zip) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            content = src.read(info)
            if info.filename == "data":
                data = json.loads(content)
                raw = obj if isinstance(obj, bytes) else cloudpickle.dumps(obj)
                data[key] = {":type:": "x", ":serialized:": base64.b64encode(raw).decode()}
                content = json.dumps(data).encode()
            dst.writestr(info, content)
    return out
