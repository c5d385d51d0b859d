"""The privileged expert solves tasks; the random agent is reproducible."""

from __future__ import annotations

import pytest

from envs import RearrangeSim, make_task
from envs.agents import RandomAgent
from envs.expert import GreedyExpert, grid_path_actions
from envs.sim.world import AgentPose


def run(sim, agent, task):
    obs = sim.reset(task)
    agent.reset(obs)
    done = False
    while not done:
        obs, _, done, info = sim.step(agent.act(obs))
    return info["metrics"]


@pytest.fixture(scope="module")
def sim():
    sim = RearrangeSim(width=48, height=48)
    yield sim
    sim.close()


class TestGreedyExpert:
    @pytest.mark.parametrize(
        ("room_type", "seed", "episode"),
        [("bathroom", 20, 1), ("kitchen", 21, 23), ("bedroom", 22, 40), ("living_room", 24, 17)],
    )
    def test_solves_task(self, sim, room_type, seed, episode):
        task = make_task(room_type, seed, episode)
        metrics = run(sim, GreedyExpert(sim), task)
        assert metrics["num_initially_misplaced"] == len(task.changed)
        assert metrics["success"] == 1.0
        assert metrics["prop_fixed_strict"] == 1.0

    def test_uses_budget_sparingly(self, sim):
        task = make_task("kitchen", 20, 2)
        run(sim, GreedyExpert(sim), task)
        walkthrough, unshuffle = sim.steps_per_phase
        assert walkthrough < 250 and unshuffle < 500


class TestGridPathActions:
    def test_moves_need_no_turns(self):
        agent = AgentPose(2, 2, yaw_index=1)  # facing +y
        cells = [(3, 2), (3, 3), (2, 3)]  # +x, +y, -x
        goal = AgentPose(2, 3, yaw_index=3, pitch_index=2, standing=False)
        actions = grid_path_actions(agent, cells, goal)
        assert actions == [
            "move_right",
            "move_ahead",
            "move_left",
            "rotate_left",
            "rotate_left",
            "look_down",
            "crouch",
        ]


class TestRandomAgent:
    def test_same_seed_same_actions(self, sim):
        task = make_task("bathroom", 20, 0)
        a = RandomAgent(num_actions=len(sim.action_names), seed=3)
        first = run(sim, a, task)
        steps = sim.steps_per_phase
        second = run(sim, a, task)
        assert first == second and sim.steps_per_phase == steps

    def test_rejects_empty_action_set(self):
        with pytest.raises(ValueError, match="num_actions"):
            RandomAgent(num_actions=0)
