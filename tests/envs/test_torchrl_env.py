"""RearrangeEnv: the native torchrl env, alone and under SerialEnv / ParallelEnv."""

from __future__ import annotations

import functools
import math
import os

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import ParallelEnv, SerialEnv
from torchrl.envs.utils import check_env_specs
from torchrl.testing import rand_reset

from envs import ACTIONS, FewCoreParallelEnv, RearrangeEnv, RearrangeSim, TaskKey, make_task
from envs.metrics import METRIC_NAMES

RES = 16
KEYS = [TaskKey("val", "bathroom", 0, 20, e) for e in range(3)]
OBS_KEYS = {"rgb", "depth", "intrinsics", "pose", "phase", "held", "action_success"}
ROTATE_LEFT, DONE = ACTIONS.index("rotate_left"), ACTIONS.index("done")


def make_env(**options) -> RearrangeEnv:
    return RearrangeEnv(**{"tasks": KEYS, "width": RES, "height": RES, **options})


@pytest.fixture(scope="module")
def env():
    e = make_env()
    yield e
    e.close()


def step(env, td, action: int):
    td = td.set("action", torch.full(env.batch_size, action, dtype=torch.int64))
    return env.step(td)


class TestSpecs:
    @pytest.mark.parametrize("privileged", [False, True])
    def test_check_env_specs(self, privileged):
        e = make_env(privileged=privileged)
        try:
            check_env_specs(e, seed=0)
        finally:
            e.close()

    def test_observation_keys_and_types(self, env):
        td = env.reset()
        assert OBS_KEYS <= set(td.keys())
        assert td["rgb"].dtype == torch.uint8 and td["rgb"].shape == (RES, RES, 3)
        assert td["depth"].dtype == torch.float32 and td["depth"].shape == (RES, RES)
        assert td["intrinsics"].shape == (3, 3) and td["pose"].shape == (5,)
        assert td["phase"].item() == 0 and td["held"].item() == -1
        assert td["action_success"].dtype == torch.bool
        assert set(td["info"].keys()) == set(METRIC_NAMES)
        assert env.action_spec.n == len(ACTIONS) == len(env.action_names)

    def test_privileged_only_when_asked(self, env):
        assert "privileged" not in env.observation_spec.keys()
        assert "privileged" not in env.reset().keys()
        e = make_env(privileged=True)
        try:
            td = e.reset()
            assert td["privileged", "semantic"].shape == (RES, RES)
            assert td["privileged", "object_classes"].dtype == torch.int64
        finally:
            e.close()


class TestEpisode:
    def test_adds_no_rule_to_the_simulator(self, env):
        """Same task, same actions: the env reports what RearrangeSim does, metrics at the end."""
        task = make_task("bathroom", 20, 4)
        sim = RearrangeSim(width=RES, height=RES)
        try:
            td = env.reset(task=task)
            expected = sim.reset(task)
            np.testing.assert_array_equal(td["rgb"].numpy(), expected["rgb"])
            actions = [ROTATE_LEFT, ACTIONS.index("move_ahead"), DONE, ROTATE_LEFT, DONE]
            for k, action in enumerate(actions):
                td = step(env, td, action)
                obs, reward, done, info = sim.step(action)
                nxt = td["next"]
                assert nxt["reward"].item() == pytest.approx(reward, abs=1e-6)
                np.testing.assert_array_equal(nxt["pose"].numpy(), obs["pose"])
                assert nxt["phase"].item() == obs["phase"] and nxt["done"].item() == done
                last = k == len(actions) - 1
                assert nxt["terminated"].item() == last and not nxt["truncated"].item()
                td = env.step_mdp(td) if not last else td
            for name in METRIC_NAMES:
                assert nxt["info", name].item() == pytest.approx(info["metrics"][name], abs=1e-5)
            assert nxt["info", "prop_obj_seen"].item() > 0
        finally:
            sim.close()

    def test_metrics_are_zero_before_the_end(self, env):
        td = step(env, env.reset(), ROTATE_LEFT)
        assert not td["next", "done"].item()
        assert all(td["next", "info", name].item() == 0 for name in METRIC_NAMES)

    def test_step_budget_truncates(self):
        e = make_env(max_steps=(2, 3))
        try:
            rollout = e.rollout(10, policy=lambda td: td.set("action", torch.tensor(ROTATE_LEFT)))
            assert rollout.batch_size == (5,)
            assert rollout["next", "phase"].squeeze(-1).tolist() == [0, 1, 1, 1, 1]
            assert rollout["next", "truncated"][-1].item() and rollout["next", "done"][-1].item()
            assert not rollout["next", "terminated"].any()
            assert rollout["next", "info", "prop_visited"][-1].item() > 0
        finally:
            e.close()

    def test_reset_follows_the_seed(self):
        a, b = make_env(tasks=None, split="val"), make_env(tasks=None, split="val")
        try:
            sequences = []
            for e, seed in ((a, 7), (b, 7)):
                e.set_seed(seed)
                sequences.append([(e.reset(), e.sim.task)[1] for _ in range(4)])
            assert sequences[0] == sequences[1]
            a.set_seed(8)
            assert [(a.reset(), a.sim.task)[1] for _ in range(4)] != sequences[0]
        finally:
            a.close()
            b.close()

    def test_same_seed_same_rollout(self):
        rollouts = []
        for _ in range(2):
            e = make_env()
            try:
                e.set_seed(3)
                torch.manual_seed(3)
                rollouts.append(e.rollout(25, break_when_any_done=False))
            finally:
                e.close()
        assert (rollouts[0] == rollouts[1]).all()


BATCHED = [SerialEnv, ParallelEnv, FewCoreParallelEnv]


@pytest.fixture(scope="module", params=BATCHED, ids=["serial", "parallel", "fewcore"])
def batched(request):
    e = request.param(2, functools.partial(make_env, privileged=True))
    yield e
    e.close()


class TestBatched:
    def test_check_env_specs(self, batched):
        check_env_specs(batched, seed=0)

    @pytest.mark.parametrize("batched_cls", BATCHED)
    def test_check_env_specs_unprivileged(self, batched_cls):
        e = batched_cls(2, functools.partial(make_env))
        try:
            check_env_specs(e, seed=0)
        finally:
            e.close()

    def test_random_partial_resets_touch_only_their_envs(self, batched):
        """Each step turns every env a quarter; a reset env restarts at heading 0, others go on."""
        torch.manual_seed(0)
        td = batched.reset()
        quarters = torch.zeros(2, dtype=torch.long)
        for _ in range(8):
            td = batched.step_mdp(step(batched, td, ROTATE_LEFT))
            quarters += 1
            np.testing.assert_allclose(_quarters(td["pose"][:, 3]), quarters % 4)
            reset = rand_reset(batched)
            mask = reset["_reset"].squeeze(-1)
            td = batched.reset(td.update(reset))
            assert batched.observation_spec.is_in(td.select(*batched.observation_spec.keys()))
            quarters[mask] = 0
            np.testing.assert_allclose(_quarters(td["pose"][:, 3]), quarters % 4)
            assert torch.all(td["phase"][mask] == 0)

    def test_rollout_with_auto_reset(self, batched):
        rollout = batched.rollout(
            8,
            policy=lambda td: td.set("action", torch.tensor([DONE, ROTATE_LEFT])),
            break_when_any_done=False,
        )
        assert rollout.batch_size == (2, 8)
        done = rollout["next", "done"].squeeze(-1)
        assert done[0].tolist() == [False, True] * 4  # done twice ends an episode
        assert not done[1].any()
        yaw = rollout["next", "pose"][1, :, 3]
        assert yaw[0].item() == pytest.approx(math.pi / 2)


def test_fewcore_pins_each_worker_to_its_own_core_and_leaves_the_parent():
    cores = sorted(os.sched_getaffinity(0))
    env = FewCoreParallelEnv(2, functools.partial(make_env))
    try:
        env.reset()  # starts the workers
        pinned = [os.sched_getaffinity(w.pid) for w in env._workers]
        assert pinned == [{cores[0]}, {cores[1 % len(cores)]}]
        assert all(os.sched_getscheduler(w.pid) == os.SCHED_BATCH for w in env._workers)
        assert sorted(os.sched_getaffinity(0)) == cores
        assert env.rollout(3).batch_size == (2, 3)
    finally:
        env.close()


def _quarters(yaw: torch.Tensor) -> np.ndarray:
    """Relative yaw (radians, wrapped to [-pi, pi)) as quarter turns in 0..3."""
    return np.round(yaw.numpy() / (math.pi / 2)) % 4


class TestBadInput:
    @pytest.mark.parametrize(
        ("action", "match"),
        [
            (torch.tensor(len(ACTIONS)), r"outside \[0, 59\)"),
            (torch.tensor(-1), r"outside \[0, 59\)"),
            (torch.tensor(1.0), "integer index"),
            (torch.tensor([1, 2]), "integer index"),
        ],
    )
    def test_bad_action(self, env, action, match):
        td = env.reset().set("action", action)
        with pytest.raises(ValueError, match=match):
            env._step(td)

    def test_wrong_batch_size(self, env):
        td = TensorDict({"action": torch.zeros(3, dtype=torch.int64)}, batch_size=(3,))
        with pytest.raises(RuntimeError, match="batch"):
            env.step(td)

    def test_unknown_option_names_the_valid_ones(self):
        with pytest.raises(TypeError, match="'widht'; valid options: split, tasks, width"):
            RearrangeEnv(widht=32)

    def test_unknown_reset_option(self, env):
        with pytest.raises(TypeError, match="valid: task"):
            env.reset(scene=3)

    @pytest.mark.parametrize(
        ("options", "match"),
        [({"split": "dev"}, "valid: train"), ({"renderer": "gl"}, "valid: tiny, egl")],
    )
    def test_bad_option_value(self, options, match):
        with pytest.raises(ValueError, match=match):
            RearrangeEnv(**options)
