"""RoomRearrange-v0: the gymnasium env, its checkers, stable-baselines3 and torchrl's GymEnv."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from torchrl.envs import GymEnv
from torchrl.envs.utils import check_env_specs

import envs
from envs import ACTIONS, GYM_ID, RearrangeSim, TaskKey, make_task
from envs.metrics import METRIC_NAMES

RES = 16
KEYS = [TaskKey("val", "bedroom", 0, 20, e) for e in range(3)]
IMAGE_RES = 36  # the smallest image SB3's NatureCNN takes
DONE = ACTIONS.index("done")
# SB3 suggests flattening 2D non-image Boxes; its CombinedExtractor flattens them itself.
SB3_SHAPE_ADVICE = "has an unconventional shape"


def make(**options) -> gym.Env:
    return gym.make(GYM_ID, **{"tasks": KEYS, "width": RES, "height": RES, **options})


def test_make_by_id_with_split():
    env = gym.make(GYM_ID, split="val", width=RES, height=RES)
    try:
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert info["room_type"] in envs.ROOM_TYPES
    finally:
        env.close()
    env = gym.make(f"envs:{GYM_ID}", width=RES, height=RES)  # imports envs itself
    env.close()


@pytest.mark.parametrize("privileged", [False, True])
def test_gymnasium_checker_passes_without_warnings(privileged):
    env = make(privileged=privileged)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            gym_check_env(env.unwrapped)
    finally:
        env.close()


def test_sb3_checker_passes():
    env = make(width=IMAGE_RES, height=IMAGE_RES)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sb3_check_env(env.unwrapped, warn=True)
        messages = [str(w.message) for w in caught]
        assert all(SB3_SHAPE_ADVICE in m for m in messages), messages
    finally:
        env.close()


def test_sb3_ppo_runs_a_few_hundred_steps():
    env = make(width=IMAGE_RES, height=IMAGE_RES)
    try:
        model = PPO("MultiInputPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0)
        model.learn(total_timesteps=256)
        assert model.num_timesteps >= 256
        obs, _ = env.reset(seed=1)
        action, _ = model.predict(obs, deterministic=True)
        assert env.action_space.contains(int(action))
    finally:
        env.close()


def test_torchrl_gym_env_as_a_foreign_client():
    env = GymEnv(GYM_ID, tasks=KEYS, width=RES, height=RES, categorical_action_encoding=True)
    try:
        check_env_specs(env, seed=0)
        assert env.rollout(5)["next", "rgb"].shape == (5, RES, RES, 3)
    finally:
        env.close()


def test_episode_flags_rewards_and_metrics_match_the_simulator():
    env = make()
    task = make_task("bedroom", 20, 5)
    sim = RearrangeSim(width=RES, height=RES)
    try:
        obs, _ = env.reset(options={"task": task})
        np.testing.assert_array_equal(obs["rgb"], sim.reset(task)["rgb"])
        for action in (ACTIONS.index("rotate_right"), DONE, DONE):
            obs, reward, terminated, truncated, info = env.step(action)
            expected = sim.step(action)
            assert isinstance(reward, float) and reward == pytest.approx(expected[1])
            assert type(terminated) is bool and type(truncated) is bool
            assert obs["phase"].shape == (1,) and obs["phase"][0] == expected[0]["phase"]
        assert terminated and not truncated
        assert set(info["metrics"]) == set(METRIC_NAMES)
        assert info["metrics"] == sim.episode_metrics()
    finally:
        env.close()
        sim.close()


def test_step_budget_truncates():
    env = make(max_steps=(1, 2))
    try:
        env.reset(seed=0)
        flags = [env.step(ACTIONS.index("rotate_left"))[2:4] for _ in range(3)]
        assert flags == [(False, False), (False, False), (False, True)]
    finally:
        env.close()


def test_same_seed_same_episode():
    env = make()
    try:
        runs = []
        for _ in range(2):
            obs, _ = env.reset(seed=4)
            env.action_space.seed(4)
            trace = [obs["rgb"]]
            for _ in range(10):
                obs, reward, *_ = env.step(env.action_space.sample())
                trace += [obs["rgb"], reward]
            runs.append(trace)
        for a, b in zip(*runs, strict=True):
            np.testing.assert_array_equal(a, b)
    finally:
        env.close()


def test_render_rgb_array():
    env = make(render_mode="rgb_array")
    try:
        obs, _ = env.reset(seed=0)
        np.testing.assert_array_equal(env.render(), obs["rgb"])
    finally:
        env.close()


@pytest.mark.parametrize("action", [len(ACTIONS), -1, 2.5, "done"])
def test_bad_action(action):
    env = make()
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="Discrete"):
            env.unwrapped.step(action)
    finally:
        env.close()


@pytest.mark.filterwarnings("ignore:.*render_mode='video'")
def test_bad_options():
    with pytest.raises(TypeError, match="'colour'; valid options: split"):
        gym.make(GYM_ID, colour="red")
    with pytest.raises(ValueError, match="render_mode"):
        gym.make(GYM_ID, render_mode="video")
    env = make()
    try:
        with pytest.raises(ValueError, match="valid: task"):
            env.reset(options={"scene": 1})
    finally:
        env.close()
