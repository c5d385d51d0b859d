"""Env steps per second under random actions versus the raw pybullet render rate.

Prints JSON lines ``{"bench": "env_throughput", "name", "value", "unit", ...}``:

- ``render_fps``: bare ``p.getCameraImage`` calls at the benchmark resolution
  with TinyRenderer, the same view/projection matrices and flags as
  :meth:`envs.sim.world.World.render`, over the agent poses the random run
  visited (the frames the env rendered);
- ``env_steps_per_s``: :meth:`envs.RearrangeSim.step` with actions drawn
  uniformly from every action, the env reset to another episode of the same
  scene when an episode ends (reset time is counted);
- ``env_over_render``: ``env_steps_per_s / render_fps``, the share of the bare
  render rate the whole env keeps (1.0 would mean zero overhead beyond
  rendering).

Both are measured in the same process, interleaved per scene in each round
(the order of the two flips every round), on one val scene per room type;
the figures are medians over rounds.

Usage::

    python benchmarks/env_throughput.py --quick   # under a minute
    python benchmarks/env_throughput.py           # about 2-3 minutes
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np
import pybullet as p

from envs import ACTIONS, RearrangeSim, make_task
from envs.tasks import scene_seeds

BENCH = "env_throughput"
EPISODES = 6  # distinct episodes per scene the env cycles through
WARMUP = 25  # untimed steps per scene before the first round


def _scenes(per_type: int = 1) -> list[tuple[str, int]]:
    """The first ``per_type`` val scenes of every room type."""
    seen: dict[str, int] = {}
    out = []
    for room_type, seed in scene_seeds("val"):
        if seen.get(room_type, 0) < per_type:
            seen[room_type] = seen.get(room_type, 0) + 1
            out.append((room_type, seed))
    return out


class _Runner:
    """One simulator on one scene, stepping random actions and recording poses."""

    def __init__(self, room_type: str, seed: int, *, width: int, height: int, rng):
        self.tasks = [make_task(room_type, seed, e) for e in range(EPISODES)]
        self.sim = RearrangeSim(width=width, height=height)
        self.rng = rng
        self.resets = 0
        self._reset()

    def _reset(self) -> None:
        self.sim.reset(self.tasks[int(self.rng.integers(len(self.tasks)))])
        self.resets += 1

    def env_chunk(self, steps: int) -> tuple[float, list]:
        """Step ``steps`` random actions; the seconds taken and the poses rendered."""
        sim, rng, n = self.sim, self.rng, len(ACTIONS)
        actions = rng.integers(n, size=steps)
        poses = []
        start = time.perf_counter()
        for action in actions:
            _, _, done, _ = sim.step(int(action))
            poses.append(sim.agent)
            if done:
                self._reset()
        seconds = time.perf_counter() - start
        return seconds, poses

    def render_chunk(self, poses: list) -> float:
        """Seconds for bare ``getCameraImage`` calls at ``poses`` (World.render's arguments)."""
        world, camera = self.sim.world, self.sim.camera
        projection = camera.projection_matrix()
        views = [camera.view_matrix(pose.eye(), pose.yaw, pose.pitch) for pose in poses]
        width, height, client = camera.width, camera.height, world.client
        start = time.perf_counter()
        for view in views:
            p.getCameraImage(
                width,
                height,
                view,
                projection,
                renderer=p.ER_TINY_RENDERER,
                shadow=0,
                physicsClientId=client,
            )
        return time.perf_counter() - start

    def close(self) -> None:
        self.sim.close()


def run(*, quick: bool, seed: int, width: int, height: int) -> list[dict]:
    """Measure both rates interleaved and return the JSON records.

    Args:
        quick: the short configuration (3 rounds of 80 steps per scene; else 7 of 200).
        seed: seeds the random actions and episode choices.
        width: image width in pixels.
        height: image height in pixels.

    Returns:
        One dict per figure, ready for ``json.dumps``.

    Examples:
        >>> records = run(quick=True, seed=0, width=64, height=64)  # doctest: +SKIP
        >>> [r["name"] for r in records]  # doctest: +SKIP
        ['render_fps', 'env_steps_per_s', 'env_over_render']
    """
    rounds, steps = (3, 80) if quick else (7, 200)
    scenes = _scenes()
    rng = np.random.default_rng(seed)
    runners = [_Runner(t, s, width=width, height=height, rng=rng) for t, s in scenes]
    try:
        poses = {}
        for k, runner in enumerate(runners):  # warm-up: caches, first frames
            poses[k] = runner.env_chunk(WARMUP)[1]
            runner.render_chunk(poses[k])
        env_rates, render_rates = [], []
        for r in range(rounds):
            env_s = render_s = 0.0
            env_n = render_n = 0
            for k, runner in enumerate(runners):
                if r % 2 == 1:  # render first: the poses of this runner's previous env chunk
                    render_s += runner.render_chunk(poses[k])
                    render_n += len(poses[k])
                seconds, poses[k] = runner.env_chunk(steps)
                env_s += seconds
                env_n += len(poses[k])
                if r % 2 == 0:
                    render_s += runner.render_chunk(poses[k])
                    render_n += len(poses[k])
            env_rates.append(env_n / env_s)
            render_rates.append(render_n / render_s)
    finally:
        resets = sum(runner.resets for runner in runners)
        for runner in runners:
            runner.close()
    env_rate, render_rate = statistics.median(env_rates), statistics.median(render_rates)
    ratios = [e / f for e, f in zip(env_rates, render_rates, strict=True)]
    common = {
        "resolution": f"{width}x{height}",
        "threads": 1,
        "cpus": os.cpu_count(),
        "renderer": "tiny",
        "scenes": [f"{t}/{s}" for t, s in scenes],
        "rounds": rounds,
        "steps_per_scene_per_round": steps,
        "quick": quick,
        "seed": seed,
    }
    return [
        {
            "bench": BENCH,
            "name": "render_fps",
            "value": round(render_rate, 2),
            "unit": "frames/s",
            "per_round": [round(v, 2) for v in render_rates],
            **common,
        },
        {
            "bench": BENCH,
            "name": "env_steps_per_s",
            "value": round(env_rate, 2),
            "unit": "steps/s",
            "per_round": [round(v, 2) for v in env_rates],
            "resets": resets,
            "privileged": False,
            **common,
        },
        {
            "bench": BENCH,
            "name": "env_over_render",
            "value": round(env_rate / render_rate, 4),
            "unit": "ratio",
            "per_round": [round(v, 4) for v in ratios],
            "median_of_round_ratios": round(statistics.median(ratios), 4),
            **common,
        },
    ]


def main(argv: list[str] | None = None) -> None:
    """Parse the command line, run the benchmark and print its JSON lines.

    Args:
        argv: command-line arguments; ``sys.argv[1:]`` when ``None``.

    Examples:
        >>> main(["--quick"])  # doctest: +SKIP
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run, under a minute")
    parser.add_argument("--seed", type=int, default=0, help="seed of actions and episodes")
    parser.add_argument("--width", type=int, default=224, help="image width (default 224)")
    parser.add_argument("--height", type=int, default=224, help="image height (default 224)")
    args = parser.parse_args(argv)
    for record in run(quick=args.quick, seed=args.seed, width=args.width, height=args.height):
        print(json.dumps(record), flush=True)


if __name__ == "__main__":
    main()
