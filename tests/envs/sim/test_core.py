"""The two-phase simulator (envs.sim.core.RearrangeSim): observations, rules and RoomR actions.

Interaction tests place the agent like an oracle would: they read privileged geometry
(``sim.world.interactable_poses``, renders of candidate poses) and set
``sim._episode.agent``; the action under test is always taken through ``sim.step``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pybullet as p
import pytest

from envs import metrics as M
from envs.classes import CLASS_INDEX, OPENABLE_TYPES, PICKUPABLE_TYPES
from envs.metrics import METRIC_NAMES
from envs.sim import ACTIONS, AgentPose, RearrangeSim
from envs.sim.world import VISIBILITY_DISTANCE
from envs.tasks import make_task

RES = 48
OBS_KEYS = {"rgb", "depth", "intrinsics", "pose", "phase", "held", "action_success"}
PRIVILEGED_KEYS = {
    "semantic",
    "instance",
    "object_positions",
    "object_goal_positions",
    "object_classes",
    "openness",
    "goal_openness",
    "agent_cell",
}
ROOMR_METRICS = set(METRIC_NAMES)


@pytest.fixture(scope="module")
def sim():
    s = RearrangeSim(width=RES, height=RES)
    yield s
    s.close()


@pytest.fixture(scope="module")
def psim():
    s = RearrangeSim(width=RES, height=RES, privileged=True)
    yield s
    s.close()


# -- helpers ---------------------------------------------------------------------------------------
def teleport(sim: RearrangeSim, pose: AgentPose) -> dict:
    """Put the agent at ``pose`` with a fresh frame: a quarter turn off, then ``rotate_left``."""
    sim._episode.agent = replace(pose, yaw_index=(pose.yaw_index - 1) % 4)
    obs, _, _, info = sim.step("rotate_left")
    assert info["action_success"]
    assert sim.agent == pose
    return obs


def to_unshuffle(sim: RearrangeSim, task) -> dict:
    sim.reset(task)
    obs, _, done, info = sim.step("done")
    assert info["phase_done"] and not done and sim.phase == 1
    assert info["phase"] == 0 and obs["phase"] == 1, "the action's phase; the next obs's"
    return obs


def object_index(sim: RearrangeSim, name: str) -> int:
    return [o.name for o in sim.world.objects].index(name)


def openable_index(sim: RearrangeSim, name: str) -> int:
    return [f.name for f in sim.world.openables].index(name)


def reachable(sim: RearrangeSim) -> np.ndarray:
    return sim.world.reachable(*sim.task.start_cell)


def pickup_pose(sim: RearrangeSim, k: int) -> AgentPose:
    """A pose from which object ``k`` is visible (the sim's rule) and the nearest of its type."""
    world = sim.world
    object_type = world.objects[k].object_type
    poses = world.interactable_poses(
        world.sample_points(k), reachable(sim), target=world.body_of_object(k)
    )
    for pose in poses:
        visible = [m for m in world.visible(pose)[0] if world.objects[m].object_type == object_type]
        if k not in visible:
            continue
        eye = pose.eye()
        dist = {m: np.linalg.norm(np.asarray(world.placements[m].position) - eye) for m in visible}
        if dist[k] == min(dist.values()):
            return pose
    raise AssertionError(f"no pose sees {world.objects[k].name}")


def drop_pose(sim: RearrangeSim, k: int) -> AgentPose:
    """A pose from which object ``k``'s goal (with ``k`` held) is visible within reach."""
    world = sim.world
    assert world.held == k
    goal = sim.task.goal_placements[k]
    poses = world.interactable_poses(
        world.sample_points(k, goal), reachable(sim), target=None, first_only=True
    )
    assert poses, "the goal of a moved object is visible from somewhere (task rule)"
    return poses[0]


def far_pose(sim: RearrangeSim, point, min_distance: float = 2.0) -> AgentPose:
    """A reachable pose whose eye is far from ``point`` (so nothing there is within reach)."""
    cells = np.argwhere(reachable(sim))
    xy = (cells + 0.5) * 0.25
    far = cells[np.hypot(*(xy - np.asarray(point)[:2]).T) > min_distance]
    assert len(far), "the room is big enough"
    i, j = far[0]
    return AgentPose(int(i), int(j), 0)


def open_pose(sim: RearrangeSim, indices: list[int], *, check_doors=True) -> AgentPose:
    """A pose from which the openables ``indices`` are all visible and a door can open."""
    world = sim.world
    for i, j in np.argwhere(reachable(sim)):
        for standing in (True, False):
            eye = AgentPose(int(i), int(j), 0, 1, standing).eye()
            if any(world.openable_distance(m, eye) > VISIBILITY_DISTANCE for m in indices):
                continue
            for yaw in range(4):
                for pitch in range(4):
                    pose = AgentPose(int(i), int(j), yaw, pitch, standing)
                    if not set(indices) <= set(world.visible(pose)[1]):
                        continue
                    if not check_doors or _doors_clear_cell(sim, indices, (int(i), int(j))):
                        return pose
    raise AssertionError("no pose sees the openables")


def _doors_clear_cell(sim: RearrangeSim, indices, cell) -> bool:
    """Whether the agent's cell stays free with each openable toggled (privileged check)."""
    world = sim.world
    ok = True
    for m in indices:
        name = world.openables[m].name
        before = world.openness[name]
        for value in sim._episode.toggles[name]:
            world.set_open(name, value)
            ok &= bool(world.free[cell])
        world.set_open(name, before)
    return ok


def penetration(world, body: int) -> tuple[float, str]:
    worst, who = 0.0, ""
    for other in range(p.getNumBodies(physicsClientId=world.client)):
        if other == body:
            continue
        pts = p.getClosestPoints(body, other, 0.0, physicsClientId=world.client)
        depth = min((q[8] for q in pts), default=0.0)
        if depth < worst:
            worst, who = depth, world.built.body_names[other]
    return worst, who


def assert_unchanged(before: dict, after: dict) -> None:
    np.testing.assert_array_equal(after["rgb"], before["rgb"])
    np.testing.assert_array_equal(after["depth"], before["depth"])
    np.testing.assert_array_equal(after["pose"], before["pose"])
    assert after["held"] == before["held"]
    assert after["phase"] == before["phase"]
    assert not after["action_success"]


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


# -- observations ----------------------------------------------------------------------------------
class TestObservations:
    def test_keys_dtypes_shapes(self, sim):
        obs = sim.reset(make_task("kitchen", 0, 0))
        assert set(obs) == OBS_KEYS
        assert obs["rgb"].shape == (RES, RES, 3) and obs["rgb"].dtype == np.uint8
        assert obs["depth"].shape == (RES, RES) and obs["depth"].dtype == np.float32
        assert obs["intrinsics"].shape == (3, 3) and obs["intrinsics"].dtype == np.float32
        assert obs["pose"].shape == (5,) and obs["pose"].dtype == np.float32
        assert obs["phase"].dtype == np.int64 and obs["phase"] == 0
        assert obs["held"].dtype == np.int64 and obs["held"] == -1
        assert obs["action_success"].dtype == np.bool_ and obs["action_success"]
        np.testing.assert_allclose(obs["intrinsics"], sim.camera.intrinsics())
        assert (obs["depth"] >= 0).all() and (obs["depth"] > 0).any()

    def test_non_square_resolution(self):
        s = RearrangeSim(width=40, height=24)
        try:
            obs = s.reset(make_task("bathroom", 0, 0))
            assert obs["rgb"].shape == (24, 40, 3)
            assert obs["depth"].shape == (24, 40)
            assert obs["intrinsics"][0, 2] == pytest.approx(19.5)
            assert obs["intrinsics"][1, 2] == pytest.approx(11.5)
        finally:
            s.close()

    def test_default_is_benchmark_resolution(self):
        s = RearrangeSim()
        try:
            assert (s.camera.width, s.camera.height, s.camera.fov_deg) == (224, 224, 90.0)
            assert s.max_steps == (250, 500)
        finally:
            s.close()

    def test_observations_stay_within_their_fields(self, psim):
        fields = psim.observation_fields()
        assert set(fields) == OBS_KEYS | {"privileged"}
        assert set(fields["privileged"]) == PRIVILEGED_KEYS
        rng = np.random.default_rng(3)
        obs = psim.reset(make_task("living_room", 3, 7))
        for action in [*rng.integers(len(ACTIONS), size=30), ACTIONS.index("done")]:
            for name, field in [*fields.items(), *fields["privileged"].items()]:
                if isinstance(field, dict):
                    continue
                value = np.asarray(obs[name] if name in obs else obs["privileged"][name])
                assert value.shape == field.shape and value.dtype == field.dtype, name
                assert field.low <= value.min() and value.max() <= field.high, name
            obs, _, done, _ = psim.step(int(action))
            if done:
                break

    def test_renderers(self):
        with pytest.raises(ValueError, match="tiny"):
            RearrangeSim(width=32, height=32, renderer="vulkan")
        task = make_task("bathroom", 0, 0)
        tiny = RearrangeSim(width=32, height=32)
        try:
            egl = RearrangeSim(width=32, height=32, renderer="egl")
        except RuntimeError as error:  # no EGL on this machine: the error says what to use
            assert "renderer='tiny'" in str(error)
            return
        finally:
            reference = tiny.reset(task)
            tiny.close()
        try:  # OpenGL shades differently; geometry must agree
            depth = egl.reset(task)["depth"]
            assert np.median(np.abs(depth - reference["depth"])) < 0.01
        finally:
            egl.close()

    def test_privileged_absent_by_default(self, sim):
        obs = sim.reset(make_task("kitchen", 0, 0))
        assert "privileged" not in obs
        obs, *_ = sim.step("rotate_left")
        assert "privileged" not in obs

    def test_privileged_keys(self, psim):
        task = make_task("kitchen", 0, 1)
        obs = psim.reset(task)
        assert set(obs) == OBS_KEYS | {"privileged"}
        priv = obs["privileged"]
        assert set(priv) == PRIVILEGED_KEYS
        assert priv["semantic"].shape == (RES, RES) and priv["instance"].shape == (RES, RES)
        world = psim.world
        np.testing.assert_array_equal(priv["semantic"], world.built.class_lut[priv["instance"]])
        n = len(world.objects)
        assert priv["object_classes"][:n].tolist() == [
            CLASS_INDEX[o.object_type] for o in world.objects
        ]
        assert (priv["object_classes"][n:] == -1).all()
        np.testing.assert_allclose(
            priv["object_positions"][:n], [pl.position for pl in task.goal_placements], atol=1e-5
        )
        np.testing.assert_array_equal(priv["agent_cell"], task.start_cell)
        obs, *_ = psim.step("done")
        priv = obs["privileged"]
        np.testing.assert_allclose(
            priv["object_positions"][:n], [pl.position for pl in task.start_placements], atol=1e-5
        )
        np.testing.assert_allclose(
            priv["object_goal_positions"][:n],
            [pl.position for pl in task.goal_placements],
            atol=1e-5,
        )
        m = len(world.openables)
        np.testing.assert_allclose(
            priv["openness"][:m], [task.start_openness[f.name] for f in world.openables]
        )
        np.testing.assert_allclose(
            priv["goal_openness"][:m], [task.goal_openness[f.name] for f in world.openables]
        )

    def test_privileged_instances_match_scene_bodies(self, psim):
        obs = psim.reset(make_task("living_room", 1, 0))
        priv = obs["privileged"]
        built = psim.world.built
        for value in np.unique(priv["instance"]):
            if value == 0:
                continue
            name = built.body_names[value - 1]
            kind = {**built.furniture_ids, **built.object_ids}
            expected = (
                CLASS_INDEX["structure"] if name == "structure" else built.class_lut[kind[name] + 1]
            )
            assert (priv["semantic"][priv["instance"] == value] == expected).all()


# -- navigation ------------------------------------------------------------------------------------
class TestNavigation:
    def test_start_pose(self, sim):
        task = make_task("bedroom", 0, 0)
        obs = sim.reset(task)
        np.testing.assert_allclose(obs["pose"], [0, 0, 1.5, 0, 0], atol=1e-6)
        assert sim.agent == AgentPose(*task.start_cell, task.start_yaw_index)
        assert sim.agent.pitch == 0 and sim.agent.standing
        assert task.start_yaw_index in range(4)

    @pytest.mark.parametrize(
        ("move", "quarter_turns"),
        [("move_ahead", 0), ("move_left", 1), ("move_back", 2), ("move_right", 3)],
    )
    def test_moves_are_grid_steps(self, sim, move, quarter_turns):
        task = make_task("living_room", 0, 0)
        obs = sim.reset(task)
        start = sim.agent
        direction = (start.yaw_index + quarter_turns) % 4
        di, dj = ((1, 0), (0, 1), (-1, 0), (0, -1))[direction]
        target = (start.i + di, start.j + dj)
        inside = (
            0 <= target[0] < sim.world.free_shape[0] and 0 <= target[1] < sim.world.free_shape[1]
        )
        free = inside and bool(sim.world.free[target])
        after, _, _, info = sim.step(move)
        assert info["action_success"] == free == bool(after["action_success"])
        if free:
            expected = 0.25 * np.array(
                [math.cos(quarter_turns * math.pi / 2), math.sin(quarter_turns * math.pi / 2)]
            )
            np.testing.assert_allclose(after["pose"][:2], expected, atol=1e-6)
            np.testing.assert_allclose(after["pose"][2:], obs["pose"][2:], atol=1e-6)
            assert (sim.agent.i, sim.agent.j) == target
        else:
            assert_unchanged(obs, after)

    def test_move_ahead_changes_x_by_a_quarter_metre(self, sim):
        """From a cell with a free cell ahead, move_ahead gives x = 0.25 in the start frame."""
        task = make_task("living_room", 2, 0)
        sim.reset(task)
        world = sim.world
        cells = np.argwhere(reachable(sim))
        cell = next(
            (int(i), int(j))
            for i, j in cells
            if i + 1 < world.free_shape[0] and world.free[i + 1, j]
        )
        # the start frame is the task's; teleport keeps it, so compare relative offsets
        before = teleport(sim, AgentPose(*cell, 0))
        after, _, _, info = sim.step("move_ahead")
        assert info["action_success"]
        start_yaw = task.start_yaw_index * math.pi / 2
        delta = np.array([math.cos(-start_yaw), math.sin(-start_yaw)]) * 0.25
        np.testing.assert_allclose(after["pose"][:2] - before["pose"][:2], delta, atol=1e-6)

    def test_relative_pose_follows_the_agent(self, sim):
        task = make_task("kitchen", 3, 0)
        sim.reset(task)
        rng = np.random.default_rng(0)
        moves = [
            "move_ahead",
            "move_left",
            "move_right",
            "move_back",
            "rotate_left",
            "rotate_right",
        ]
        start = AgentPose(*task.start_cell, task.start_yaw_index)
        for _ in range(30):
            obs, *_ = sim.step(moves[int(rng.integers(len(moves)))])
            delta = sim.agent.eye()[:2] - start.eye()[:2]
            c, s = math.cos(start.yaw), math.sin(start.yaw)
            np.testing.assert_allclose(
                obs["pose"][:2],
                [c * delta[0] + s * delta[1], -s * delta[0] + c * delta[1]],
                atol=1e-5,
            )
            assert wrap(obs["pose"][3] - (sim.agent.yaw - start.yaw)) == pytest.approx(0, abs=1e-5)

    @pytest.mark.parametrize(("action", "sign"), [("rotate_left", 1), ("rotate_right", -1)])
    def test_rotate_changes_yaw_by_quarter_turn(self, sim, action, sign):
        obs = sim.reset(make_task("bathroom", 0, 0))
        yaw = float(obs["pose"][3])
        for _ in range(4):
            after, _, _, info = sim.step(action)
            assert info["action_success"]
            assert wrap(after["pose"][3] - yaw - sign * math.pi / 2) == pytest.approx(0, abs=1e-5)
            np.testing.assert_allclose(after["pose"][:3], obs["pose"][:3], atol=1e-6)
            yaw = float(after["pose"][3])
        assert wrap(yaw) == pytest.approx(0, abs=1e-5)

    def test_look_limits(self, sim):
        obs = sim.reset(make_task("bathroom", 0, 0))
        obs, _, _, info = sim.step("look_up")
        assert info["action_success"] and obs["pose"][4] == pytest.approx(math.radians(-30))
        after, _, _, info = sim.step("look_up")  # beyond -30
        assert not info["action_success"]
        assert_unchanged(obs, after)
        for degrees in (0, 30, 60):
            obs, _, _, info = sim.step("look_down")
            assert info["action_success"] and obs["pose"][4] == pytest.approx(math.radians(degrees))
        after, _, _, info = sim.step("look_down")  # beyond 60
        assert not info["action_success"]
        assert_unchanged(obs, after)

    def test_pitch_positive_looks_down(self, sim):
        """The rendered centre depth matches a ray cast along the pose's (downward) axis."""
        sim.reset(make_task("bathroom", 0, 0))
        obs, *_ = sim.step("look_down")
        assert obs["pose"][4] > 0
        world, agent = sim.world, sim.agent
        eye = agent.eye()
        centre = float(
            obs["depth"][RES // 2 - 1 : RES // 2 + 1, RES // 2 - 1 : RES // 2 + 1].mean()
        )

        def ray(pitch):
            forward = np.array(
                [
                    math.cos(agent.yaw) * math.cos(pitch),
                    math.sin(agent.yaw) * math.cos(pitch),
                    -math.sin(pitch),
                ]
            )
            hit = p.rayTest(
                eye.tolist(), (eye + 20 * forward).tolist(), physicsClientId=world.client
            )[0]
            return 20 * hit[2]

        down, up = ray(agent.pitch), ray(-agent.pitch)
        assert abs(centre - down) < abs(centre - up)

    def test_stand_and_crouch(self, sim):
        obs = sim.reset(make_task("kitchen", 1, 0))
        after, _, _, info = sim.step("stand")  # already standing
        assert not info["action_success"]
        assert_unchanged(obs, after)
        crouched, _, _, info = sim.step("crouch")
        assert info["action_success"]
        assert crouched["pose"][2] < obs["pose"][2]
        assert crouched["pose"][2] == pytest.approx(sim.agent.eye()[2])
        again, _, _, info = sim.step("crouch")
        assert not info["action_success"]
        assert_unchanged(crouched, again)
        stood, _, _, info = sim.step("stand")
        assert info["action_success"] and stood["pose"][2] == pytest.approx(obs["pose"][2])

    def test_failed_move_into_wall_changes_nothing(self, sim):
        sim.reset(make_task("bedroom", 1, 0))
        obs = None
        for _ in range(40):  # walk ahead until blocked
            after, _, _, info = sim.step("move_ahead")
            if not info["action_success"]:
                break
            obs = after
        else:
            raise AssertionError("never blocked")
        if obs is not None:
            assert_unchanged(obs, after)

    def test_moves_never_leave_free_floor(self, sim):
        task = make_task("kitchen", 2, 0)
        sim.reset(task)
        rng = np.random.default_rng(1)
        for _ in range(60):
            sim.step(["move_ahead", "move_left", "move_right", "rotate_left"][int(rng.integers(4))])
            assert sim.world.free[sim.agent.i, sim.agent.j]

    def test_same_start_pose_both_phases(self, sim):
        task = make_task("living_room", 3, 0)
        sim.reset(task)
        for action in ("rotate_left", "move_ahead", "crouch", "look_down", "move_left"):
            sim.step(action)
        obs, *_ = sim.step("done")
        assert obs["phase"] == 1
        np.testing.assert_allclose(obs["pose"], [0, 0, 1.5, 0, 0], atol=1e-6)
        assert sim.agent == AgentPose(*task.start_cell, task.start_yaw_index, 1, True)


# -- phases, budget, errors ------------------------------------------------------------------------
class TestPhases:
    def test_states_per_phase(self, sim):
        task = make_task("kitchen", 0, 11)
        sim.reset(task)
        world = sim.world
        assert world.placements == list(task.goal_placements)
        assert world.openness == dict(task.goal_openness)
        sim.step("done")
        assert world.placements == list(task.start_placements)
        assert world.openness == dict(task.start_openness)

    def test_object_poses_api(self):
        s = RearrangeSim(width=32, height=32)
        try:
            with pytest.raises(RuntimeError, match="reset"):
                s.goal_poses()
            task = make_task("kitchen", 0, 11)
            s.reset(task)
            assert s.goal_poses() == task.goal_poses and s.start_poses() == task.start_poses
            changed = sorted(task.changed)
            assert sorted(M.misplaced_names(s.goal_poses(), s.start_poses())) == changed
            assert M.misplaced_names(s.goal_poses(), s.current_poses()) == []  # the goal room
            s.step("done")
            assert sorted(M.misplaced_names(s.goal_poses(), s.current_poses())) == changed
            assert [q.name for q in s.start_poses()] == [q.name for q in task.start_poses]
            assert M.misplaced_names(s.start_poses(), s.current_poses()) == []
        finally:
            s.close()

    def test_budget_ends_each_phase(self):
        s = RearrangeSim(width=32, height=32, max_steps=(3, 4))
        try:
            s.reset(make_task("bathroom", 1, 0))
            for k in range(3):
                obs, _, done, info = s.step("rotate_left")
                assert not done
                assert info["phase_done"] == (k == 2)
            assert s.phase == 1 and obs["phase"] == 1
            for k in range(4):
                obs, _, done, info = s.step("rotate_right")
                assert done == (k == 3)
            assert s.done and s.steps_per_phase == (3, 4)
            assert info["truncated"]
            assert ROOMR_METRICS <= set(info["metrics"])
            assert set(s.episode_metrics()) == set(info["metrics"])
            with pytest.raises(RuntimeError):
                s.step("rotate_left")
        finally:
            s.close()

    def test_done_ends_each_phase(self, sim):
        task = make_task("bedroom", 2, 0)
        sim.reset(task)
        sim.step("move_ahead")
        _, _, done, info = sim.step("done")
        assert info["phase_done"] and not done and sim.steps_per_phase == (2, 0)
        _, _, done, info = sim.step("done")
        assert done and sim.steps_per_phase == (2, 1) and not info["truncated"]
        assert ROOMR_METRICS <= set(info["metrics"])
        for key in ROOMR_METRICS:
            assert isinstance(info["metrics"][key], float)
        # nothing was fixed: the changed objects are still misplaced
        assert info["metrics"]["num_initially_misplaced"] == len(task.changed)
        assert info["metrics"]["num_fixed"] == 0 and info["metrics"]["success"] == 0

    def test_step_after_done_raises(self, sim):
        sim.reset(make_task("bathroom", 0, 0))
        sim.step("done")
        sim.step("done")
        with pytest.raises(RuntimeError):
            sim.step("done")
        with pytest.raises(RuntimeError):
            sim.step("move_ahead")

    def test_unknown_action_name(self, sim):
        sim.reset(make_task("bathroom", 0, 0))
        with pytest.raises(ValueError) as err:
            sim.step("jump")
        assert "move_ahead" in str(err.value) and "pickup_mug" in str(err.value)

    @pytest.mark.parametrize("index", [-1, len(ACTIONS), 1000])
    def test_action_index_out_of_range(self, sim, index):
        sim.reset(make_task("bathroom", 0, 0))
        with pytest.raises(ValueError) as err:
            sim.step(index)
        assert str(len(ACTIONS) - 1) in str(err.value)

    def test_bad_action_costs_no_step(self, sim):
        sim.reset(make_task("bathroom", 0, 0))
        with pytest.raises(ValueError):
            sim.step("jump")
        assert sim.steps_per_phase == (0, 0)

    def test_actions_by_index(self, sim):
        sim.reset(make_task("bathroom", 0, 0))
        _, _, _, info = sim.step(ACTIONS.index("rotate_left"))
        assert info["action"] == "rotate_left"

    def test_action_set(self):
        assert ACTIONS[:12] == (
            "done",
            "move_ahead",
            "move_left",
            "move_right",
            "move_back",
            "rotate_right",
            "rotate_left",
            "stand",
            "crouch",
            "look_up",
            "look_down",
            "drop_held_object_with_snap",
        )
        assert {f"open_by_type_{t}" for t in OPENABLE_TYPES} <= set(ACTIONS)
        assert {f"pickup_{t}" for t in PICKUPABLE_TYPES} <= set(ACTIONS)
        assert len(ACTIONS) == 12 + len(OPENABLE_TYPES) + len(PICKUPABLE_TYPES)
        assert RearrangeSim.action_names == ACTIONS

    def test_step_before_reset(self):
        s = RearrangeSim(width=32, height=32)
        try:
            with pytest.raises(RuntimeError):
                s.step("done")
        finally:
            s.close()

    @pytest.mark.parametrize(
        ("kwargs", "word"),
        [
            ({"width": 8}, "width"),
            ({"height": 5000}, "height"),
            ({"fov_deg": 5.0}, "fov_deg"),
            ({"max_steps": (0, 10)}, "max_steps"),
            ({"max_steps": (10,)}, "max_steps"),
            ({"width": 32.5}, "width"),
        ],
    )
    def test_bad_config(self, kwargs, word):
        with pytest.raises(ValueError, match=word):
            RearrangeSim(**kwargs)

    def test_same_actions_same_trajectory(self, sim):
        task = make_task("kitchen", 4, 10)
        actions = ["rotate_left", "move_ahead", "look_down", "move_left", "done", "move_back"]
        runs = []
        for _ in range(2):
            sim.reset(task)
            runs.append([sim.step(a) for a in actions])
        for (o1, r1, d1, _), (o2, r2, d2, _) in zip(*runs, strict=True):
            np.testing.assert_array_equal(o1["rgb"], o2["rgb"])
            np.testing.assert_array_equal(o1["pose"], o2["pose"])
            assert r1 == r2 and d1 == d2


# -- interaction -----------------------------------------------------------------------------------
class TestWalkthroughInteraction:
    def test_pickup_open_drop_fail(self, sim):
        task = make_task("kitchen", 0, 11)  # one moved object, one changed openable
        sim.reset(task)
        k = object_index(sim, task.moved[0])
        obs = teleport(sim, pickup_pose(sim, k))
        after, _, _, info = sim.step(f"pickup_{sim.world.objects[k].object_type}")
        assert not info["action_success"]
        assert_unchanged(obs, after)
        assert sim.world.held is None
        m = openable_index(sim, task.opened[0])
        obs = teleport(sim, open_pose(sim, [m], check_doors=False))
        before = dict(sim.world.openness)
        after, _, _, info = sim.step(f"open_by_type_{sim.world.openables[m].object_type}")
        assert not info["action_success"]
        assert sim.world.openness == before
        assert_unchanged(obs, after)
        after, _, _, info = sim.step("drop_held_object_with_snap")
        assert not info["action_success"]


class TestPickupAndSnap:
    def test_pickup_then_snap_fixes_the_object(self, sim):
        task = make_task("kitchen", 0, 0)
        assert len(task.moved) == 1 and not task.opened
        to_unshuffle(sim, task)
        world = sim.world
        k = object_index(sim, task.moved[0])
        object_type = world.objects[k].object_type
        rewards = []
        teleport(sim, pickup_pose(sim, k))
        obs, reward, _, info = sim.step(f"pickup_{object_type}")
        rewards.append(reward)
        assert info["action_success"] and obs["action_success"]
        assert obs["held"] == CLASS_INDEX[object_type]
        assert world.held == k
        # the held object left the room: it is not rendered any more
        assert world.body_of_object(k) not in world.render(sim.agent)[2]
        teleport(sim, drop_pose(sim, k))
        obs, reward, _, info = sim.step("drop_held_object_with_snap")
        rewards.append(reward)
        assert info["action_success"]
        assert obs["held"] == -1 and world.held is None
        assert world.placements[k] == task.goal_placements[k]
        goal = task.goal_poses[k]
        assert M.object_energy(goal, world.object_pose(k)) == 0.0
        assert M.poses_equal(goal, world.object_pose(k))
        _, reward, done, info = sim.step("done")
        assert done
        metrics = info["metrics"]
        assert metrics["num_initially_misplaced"] == 1
        assert metrics["num_fixed"] == 1
        assert metrics["success"] == 1.0 and metrics["end_energy"] == 0.0
        assert metrics["prop_fixed_strict"] == 1.0
        assert sum(rewards) == pytest.approx(metrics["start_energy"], abs=1e-6)

    @pytest.mark.parametrize(("room_type", "seed"), [("kitchen", 0), ("bedroom", 0)])
    def test_pickup_takes_the_nearest_visible_instance(self, sim, room_type, seed):
        task = make_task(room_type, seed, 0)
        to_unshuffle(sim, task)
        world = sim.world
        found = None
        for i, j in np.argwhere(reachable(sim)):
            for yaw in range(4):
                pose = AgentPose(int(i), int(j), yaw, 2)
                visible = world.visible(pose)[0]
                types = [world.objects[k].object_type for k in visible]
                twice = [t for t in set(types) if types.count(t) > 1]
                if twice:
                    found = (
                        pose,
                        twice[0],
                        [k for k in visible if types[visible.index(k)] == twice[0]],
                    )
                    break
            if found:
                break
        assert found, "some pose sees two instances of a type"
        pose, object_type, instances = found
        eye = pose.eye()
        nearest = min(
            instances, key=lambda k: np.linalg.norm(np.asarray(world.placements[k].position) - eye)
        )
        teleport(sim, pose)
        obs, _, _, info = sim.step(f"pickup_{object_type}")
        assert info["action_success"]
        assert world.held == nearest
        assert obs["held"] == CLASS_INDEX[object_type]

    def test_pickup_fails_when_holding(self, sim):
        task = make_task("bedroom", 0, 10)
        to_unshuffle(sim, task)
        a, b = (object_index(sim, n) for n in task.moved)
        teleport(sim, pickup_pose(sim, a))
        obs, _, _, info = sim.step(f"pickup_{sim.world.objects[a].object_type}")
        assert info["action_success"]
        obs = teleport(sim, pickup_pose(sim, b))
        after, _, _, info = sim.step(f"pickup_{sim.world.objects[b].object_type}")
        assert not info["action_success"]
        assert sim.world.held == a
        assert_unchanged(obs, after)

    def test_pickup_of_absent_type_fails(self, sim):
        task = make_task("kitchen", 0, 0)
        to_unshuffle(sim, task)
        present = {o.object_type for o in sim.world.objects}
        absent = next(t for t in PICKUPABLE_TYPES if t not in present)
        obs, *_ = sim.step("rotate_left")
        after, _, _, info = sim.step(f"pickup_{absent}")
        assert not info["action_success"]
        assert_unchanged(obs, after)
        placements = list(sim.world.placements)
        after, _, _, info = sim.step("drop_held_object_with_snap")  # empty hands
        assert not info["action_success"]
        assert sim.world.placements == placements

    def test_pickup_out_of_reach_fails(self, sim):
        task = make_task("living_room", 0, 0)
        to_unshuffle(sim, task)
        world = sim.world
        k = object_index(sim, task.moved[0])
        pose = far_pose(sim, world.placements[k].position)
        for yaw in range(4):
            obs = teleport(sim, replace(pose, yaw_index=yaw))
            after, _, _, info = sim.step(f"pickup_{world.objects[k].object_type}")
            if not info["action_success"]:
                assert_unchanged(obs, after)
            else:  # another instance of the type was within reach
                assert world.held != k
                world.place(world.held, task.start_placements[world.held])
                break

    def test_failed_drop_lands_in_front(self, sim):
        task = make_task("kitchen", 0, 0)
        to_unshuffle(sim, task)
        world = sim.world
        k = object_index(sim, task.moved[0])
        teleport(sim, pickup_pose(sim, k))
        sim.step(f"pickup_{world.objects[k].object_type}")
        assert world.held == k
        goal = task.goal_placements[k]
        teleport(sim, far_pose(sim, goal.position))
        obs, _, _, info = sim.step("drop_held_object_with_snap")
        assert not info["action_success"] and not obs["action_success"]
        assert obs["held"] == -1 and world.held is None
        landed = world.placements[k]
        assert landed != goal
        half = world.objects[k].half_extents
        x, y, z = landed.position
        assert 0 < x < world.scene.width and 0 < y < world.scene.depth
        assert z - half[2] >= -1e-6
        pos, _ = p.getBasePositionAndOrientation(
            world.body_of_object(k), physicsClientId=world.client
        )
        np.testing.assert_allclose(pos, landed.position, atol=1e-6)  # back in the room
        for action in ("rotate_left", "rotate_left", "move_ahead"):
            sim.step(action)
        assert world.placements[k] == landed  # stays where it landed
        _, _, done, info = sim.step("done")
        assert info["metrics"]["num_fixed"] == 0

    def test_failed_drop_names_its_support_like_the_layout(self, sim):
        """Placement.support is "floor" or a furniture/object name (as make_scene writes it)."""
        task = make_task("bedroom", 2, 0)
        to_unshuffle(sim, task)
        world = sim.world
        k = object_index(sim, task.moved[0])
        names = (
            {"floor"} | {f.name for f in world.scene.furniture} | {o.name for o in world.objects}
        )
        goal = np.asarray(task.goal_placements[k].position)
        supports = set()
        for i, j in np.argwhere(reachable(sim))[::7]:
            if np.hypot(*((np.array([i, j]) + 0.5) * 0.25 - goal[:2])) <= 2.0:
                continue
            world.hold(k)
            teleport(sim, AgentPose(int(i), int(j), 0))
            sim.step("drop_held_object_with_snap")
            pl = world.placements[k]
            supports.add(pl.support)
            if abs(pl.position[2] - world.objects[k].half_extents[2]) < 1e-6:  # on the floor
                assert pl.support == "floor", pl
        assert supports <= names, supports - names

    @pytest.mark.parametrize(
        ("room_type", "seed"), [("bedroom", 0), ("bedroom", 2), ("kitchen", 1)]
    )
    def test_failed_drop_penetrates_nothing(self, sim, room_type, seed):
        """A dropped object rests on what is ahead; it must not sink into other bodies."""
        task = make_task(room_type, seed, 0)
        to_unshuffle(sim, task)
        world = sim.world
        k = object_index(sim, task.moved[0])
        goal = np.asarray(task.goal_placements[k].position)
        cells = np.argwhere(reachable(sim))
        cells = cells[np.hypot(*((cells + 0.5) * 0.25 - goal[:2]).T) > 2.0]
        rng = np.random.default_rng(seed)
        clashes = []
        for c in rng.choice(len(cells), size=min(12, len(cells)), replace=False):
            for yaw in range(4):
                world.hold(k)  # an oracle puts the object in hand
                teleport(sim, AgentPose(int(cells[c][0]), int(cells[c][1]), yaw))
                _, _, _, info = sim.step("drop_held_object_with_snap")
                assert not info["action_success"] and world.held is None
                depth, who = penetration(world, world.body_of_object(k))
                if depth < -0.01:
                    clashes.append((tuple(cells[c]), yaw, who, round(depth, 3)))
        assert not clashes, clashes


class TestOpen:
    def test_open_toggles_changed_openable_to_goal_first(self, sim):
        task = make_task("kitchen", 0, 1)
        assert task.opened and not task.moved
        to_unshuffle(sim, task)
        world = sim.world
        name = task.opened[0]
        m = openable_index(sim, name)
        kind = world.openables[m].object_type
        teleport(sim, open_pose(sim, [m]))
        start, goal = task.start_openness[name], task.goal_openness[name]
        assert abs(start - goal) > 0.2
        _, _, _, info = sim.step(f"open_by_type_{kind}")
        assert info["action_success"]
        assert world.openness[name] == pytest.approx(goal)
        assert M.total_energy(task.goal_poses, world.poses()) == 0.0
        _, _, _, info = sim.step(f"open_by_type_{kind}")
        assert info["action_success"]
        assert world.openness[name] == pytest.approx(start)
        _, _, _, info = sim.step(f"open_by_type_{kind}")
        assert world.openness[name] == pytest.approx(goal)
        _, _, done, info = sim.step("done")
        assert done and info["metrics"]["success"] == 1.0 and info["metrics"]["num_fixed"] == 1

    @pytest.mark.parametrize(
        ("room_type", "seed", "episode"), [("bedroom", 20, 1), ("bedroom", 28, 1)]
    )
    def test_changed_instance_comes_before_its_sibling(self, sim, room_type, seed, episode):
        """Two visible drawers, one changed: the changed one toggles, whatever the order."""
        task = make_task(room_type, seed, episode)
        to_unshuffle(sim, task)
        world = sim.world
        (changed,) = task.opened
        kind = world.openables[openable_index(sim, changed)].object_type
        same = [f.name for f in world.openables if f.object_type == kind]
        assert len(same) == 2
        (sibling,) = set(same) - {changed}
        teleport(sim, open_pose(sim, [openable_index(sim, n) for n in same]))
        before = world.openness[sibling]
        _, _, _, info = sim.step(f"open_by_type_{kind}")
        assert info["action_success"]
        assert world.openness[changed] == pytest.approx(task.goal_openness[changed])
        assert world.openness[sibling] == before

    def test_unchanged_openable_toggles_by_more_than_threshold(self, sim):
        task = make_task("kitchen", 0, 0)  # nothing opened: every openable is correct
        to_unshuffle(sim, task)
        world = sim.world
        fridge = next(k for k, f in enumerate(world.openables) if f.object_type == "fridge")
        name = world.openables[fridge].name
        teleport(sim, open_pose(sim, [fridge]))
        start = world.openness[name]
        _, _, _, info = sim.step("open_by_type_fridge")
        assert info["action_success"]
        assert abs(world.openness[name] - start) >= 0.2 - 1e-9
        assert 0.0 <= world.openness[name] <= 1.0
        _, _, done, info = sim.step("done")
        assert info["metrics"]["num_newly_misplaced"] == 1
        assert info["metrics"]["prop_fixed_strict"] == 0.0

    def test_open_into_the_agent_fails_and_changes_nothing(self, sim):
        # Find an opened-openable episode with a pose that sees the openable and that its
        # toggled door would hit; which scene has one depends on the layouts.
        for seed, episode in ((s, e) for s in range(6) for e in range(1, 12, 2)):
            task = make_task("kitchen", seed, episode)
            to_unshuffle(sim, task)
            world = sim.world
            (name,) = task.opened
            m = openable_index(sim, name)
            pose = next(
                (
                    AgentPose(int(i), int(j), yaw, pitch)
                    for i, j in np.argwhere(reachable(sim))
                    if world.openable_distance(m, AgentPose(int(i), int(j), 0).eye())
                    <= VISIBILITY_DISTANCE
                    and not _doors_clear_cell(sim, [m], (int(i), int(j)))
                    for yaw in range(4)
                    for pitch in range(4)
                    if m in world.visible(AgentPose(int(i), int(j), yaw, pitch))[1]
                ),
                None,
            )
            if pose is not None:
                break
        assert pose is not None, "no kitchen episode puts the agent in a door's way"
        obs = teleport(sim, pose)
        before, free = dict(world.openness), world.free.copy()
        after, _, _, info = sim.step(f"open_by_type_{world.openables[m].object_type}")
        assert not info["action_success"]
        assert world.openness == before
        np.testing.assert_array_equal(world.free, free)
        assert_unchanged(obs, after)

    def test_open_not_visible_fails(self, sim):
        task = make_task("kitchen", 0, 1)
        to_unshuffle(sim, task)
        world = sim.world
        m = openable_index(sim, task.opened[0])
        f = world.openables[m]
        pose = far_pose(sim, (f.x, f.y), min_distance=2.5)
        obs = teleport(sim, pose)
        before = dict(world.openness)
        after, _, _, info = sim.step(f"open_by_type_{f.object_type}")
        if not info["action_success"]:
            assert world.openness == before
            assert_unchanged(obs, after)
        else:  # another instance of the type was in reach
            assert world.openness[f.name] == before[f.name]
