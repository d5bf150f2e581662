"""roverhat.gym.RoverEnv: a Gymnasium environment on the virtual-time twin."""

from __future__ import annotations

import numpy as np
from gymnasium.utils.env_checker import check_env

from roverhat.gym import RoverEnv


def test_check_env() -> None:
    env = RoverEnv()
    check_env(env, skip_render_check=True)
    env.close()


def rollout(seed: int, steps: int = 30) -> list:
    env = RoverEnv()
    obs, info = env.reset(seed=seed)
    out: list = [obs.tobytes()]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        action = rng.uniform(-1, 1, size=4).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        out.append((obs.tobytes(), reward, terminated, truncated))
    env.close()
    return out


def test_same_seed_same_observations() -> None:
    assert rollout(3) == rollout(3)
    assert rollout(3) != rollout(4)


def test_spaces_and_reward() -> None:
    env = RoverEnv(dt=0.1, max_steps=5)
    obs, info = env.reset(seed=1)
    assert obs.shape == (11,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert abs(obs[2] - 9.8) < 0.5  # gravity on Z
    assert obs[6] > 0  # MODI on: the TOF sees the wall ahead
    total = 0.0
    for i in range(5):
        obs, reward, terminated, truncated, info = env.step(np.ones(4, dtype=np.float32))
        total += reward
        assert truncated == (i == 4)
    assert total > 0.05  # full throttle forward for 0.5 s
    assert info["time_s"] > 1.0
    env.close()


def test_driving_into_a_wall_ends_the_episode() -> None:
    env = RoverEnv(dt=0.1, max_steps=1000)
    env.reset(seed=2)
    for _ in range(1000):
        _, reward, terminated, truncated, _ = env.step(np.ones(4, dtype=np.float32))
        if terminated:
            assert reward < 0
            break
    else:
        raise AssertionError("never reached the wall")
    env.close()
