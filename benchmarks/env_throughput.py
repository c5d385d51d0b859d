"""Simulator, torchrl env and batched torchrl env steps per second, against the render rate.

Prints JSON lines ``{"bench": "env_throughput", "name", "value", "unit", ...}``:

- ``render_fps``: bare ``p.getCameraImage`` calls at the benchmark resolution
  with TinyRenderer, the same view/projection matrices and flags as
  :meth:`envs.sim.world.World.render`, over the agent poses the core run
  visited (the frames the simulator rendered);
- ``core_steps_per_s``: :meth:`envs.RearrangeSim.step` with actions drawn
  uniformly from every action, reset to another episode of the same scene
  when an episode ends (reset time is counted); ``env_steps_per_s`` is the
  same figure under its earlier name;
- ``env_over_render``: ``core_steps_per_s / render_fps`` (1.0 would mean zero
  overhead beyond rendering);
- ``torchrl_steps_per_s``: :class:`envs.RearrangeEnv` driven as a collector
  drives it (``rand_action`` then ``step_and_maybe_reset``), on the same
  episodes;
- ``serial2_steps_per_s`` / ``parallel2_steps_per_s``: the same loop on
  ``SerialEnv(2)`` / ``ParallelEnv(2)`` of that env, counting the steps of
  both sub-envs; the ParallelEnv is :class:`envs.FewCoreParallelEnv`, and
  ``parallel2_stock_steps_per_s`` is torchrl's own, whose parent spin-polls;
- ``torchrl_overhead``: ``1 - torchrl_steps_per_s / core_steps_per_s``;
- ``parallel2_speedup``: ``parallel2_steps_per_s / torchrl_steps_per_s`` (and
  ``parallel2_stock_speedup`` for the stock ParallelEnv);
- ``process2_steps_per_s`` / ``process2_speedup``: two simulators in two
  processes stepping at once without lockstep, against ``core_steps_per_s``:
  how well the machine's two cores scale this work;
- ``lockstep2_ceiling``: ``2 * mean / mean(max)`` of paired single-env step
  times: the most a batched env that steps its workers in lockstep (as
  ``ParallelEnv`` does) can reach even with zero overhead.

Everything is measured in one process tree, interleaved per scene in each
round (the order of the variants rotates every round), on one val scene per
room type (two with ``--quick``); the figures are medians over rounds, ratios
of those medians.

Usage::

    python benchmarks/env_throughput.py --quick   # under a minute and a half
    python benchmarks/env_throughput.py           # about 4 minutes
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
import statistics
import time
from collections import defaultdict

import numpy as np
import pybullet as p
import torch
from _cli import run_main  # benchmarks/ is the script's folder
from torchrl.envs import ParallelEnv, SerialEnv

from envs import ACTIONS, FewCoreParallelEnv, RearrangeEnv, RearrangeSim, TaskKey
from envs.tasks import scene_seeds
from mass_rl.cpu import cpu_description

BENCH = "env_throughput"
EPISODES = 6  # distinct episodes per scene every variant cycles through
WARMUP = 25  # untimed steps per scene and variant before the first round
VARIANTS = ("core", "torchrl", "serial2", "parallel2", "parallel2_stock", "process2")
PARALLEL_CLASSES = {
    "parallel2": "envs.FewCoreParallelEnv",
    "parallel2_stock": "torchrl.envs.ParallelEnv",
}


def _scenes(per_type: int = 1) -> list[tuple[str, int]]:
    """The first ``per_type`` val scenes of every room type."""
    seen: dict[str, int] = {}
    out = []
    for room_type, seed in scene_seeds("val"):
        if seen.get(room_type, 0) < per_type:
            seen[room_type] = seen.get(room_type, 0) + 1
            out.append((room_type, seed))
    return out


class _CoreRunner:
    """One simulator on one scene, stepping random actions and recording poses."""

    def __init__(self, keys: list[TaskKey], *, width: int, height: int, rng):
        self.tasks = [key.make() for key in keys]
        self.sim = RearrangeSim(width=width, height=height)
        self.rng = rng
        self.resets = 0
        self.poses: list = []
        self.step_seconds: list[float] = []  # of every step, for the lockstep ceiling
        self._reset()

    def _reset(self) -> None:
        self.sim.reset(self.tasks[int(self.rng.integers(len(self.tasks)))])
        self.resets += 1

    def chunk(self, steps: int) -> tuple[float, int]:
        """Step ``steps`` random actions; the seconds taken and the steps (poses kept)."""
        sim, rng, n = self.sim, self.rng, len(ACTIONS)
        actions = rng.integers(n, size=steps)
        poses, ticks = [], [time.perf_counter()]
        for action in actions:
            _, _, done, _ = sim.step(int(action))
            poses.append(sim.agent)
            if done:
                self._reset()
            ticks.append(time.perf_counter())
        self.poses = poses
        self.step_seconds += np.diff(ticks).tolist()
        return ticks[-1] - ticks[0], steps

    def render_chunk(self) -> tuple[float, int]:
        """Bare ``getCameraImage`` calls at the last chunk's poses (World.render's arguments)."""
        world, camera = self.sim.world, self.sim.camera
        projection = camera.projection_matrix()
        views = [camera.view_matrix(pose.eye(), pose.yaw, pose.pitch) for pose in self.poses]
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
        return time.perf_counter() - start, len(views)

    def close(self) -> None:
        self.sim.close()


class _TorchRLRunner:
    """A torchrl env (single or batched) driven the way a collector drives it."""

    def __init__(self, env, *, seed: int):
        self.env = env
        env.set_seed(seed)
        self.td = env.reset()
        self.batch = max(env.batch_size.numel(), 1)

    def chunk(self, steps: int) -> tuple[float, int]:
        """About ``steps`` env steps of random actions; the seconds and the steps taken."""
        env, td = self.env, self.td
        calls = max(steps // self.batch, 1)
        start = time.perf_counter()
        for _ in range(calls):
            td = env.rand_action(td)
            _, td = env.step_and_maybe_reset(td)
        seconds = time.perf_counter() - start
        self.td = td
        return seconds, calls * self.batch

    def close(self) -> None:
        self.env.close()


class _ProcessPairRunner:
    """Two simulators in two processes stepping at once, with no lockstep: the ceiling of 2 workers.

    Each process runs a :class:`_CoreRunner`; the parent sends both a chunk and
    times until both are done.
    """

    def __init__(self, keys: list[TaskKey], *, width: int, height: int, seed: int):
        context = mp.get_context("spawn")
        self.pipes, self.processes = [], []
        for k in range(2):
            parent, child = context.Pipe()
            process = context.Process(
                target=_core_worker, args=(child, keys, width, height, seed + k), daemon=True
            )
            process.start()
            self.pipes.append(parent)
            self.processes.append(process)

    def chunk(self, steps: int) -> tuple[float, int]:
        start = time.perf_counter()
        for pipe in self.pipes:
            pipe.send(steps // 2)
        counts = [pipe.recv() for pipe in self.pipes]
        return time.perf_counter() - start, sum(counts)

    def close(self) -> None:
        for pipe in self.pipes:
            pipe.send(None)
        for process in self.processes:
            process.join(timeout=10)


def _core_worker(pipe, keys: list[TaskKey], width: int, height: int, seed: int) -> None:
    runner = _CoreRunner(keys, width=width, height=height, rng=np.random.default_rng(seed))
    while (steps := pipe.recv()) is not None:
        pipe.send(runner.chunk(steps)[1])
    runner.close()


def _runners(keys: list[TaskKey], *, width: int, height: int, seed: int, rng) -> dict:
    make = functools.partial(RearrangeEnv, tasks=keys, width=width, height=height)
    core = _CoreRunner(keys, width=width, height=height, rng=rng)
    return {
        "core": core,
        "torchrl": _TorchRLRunner(make(), seed=seed),
        "serial2": _TorchRLRunner(SerialEnv(2, make), seed=seed),
        "parallel2": _TorchRLRunner(FewCoreParallelEnv(2, make), seed=seed),
        "parallel2_stock": _TorchRLRunner(ParallelEnv(2, make), seed=seed),
        "process2": _ProcessPairRunner(keys, width=width, height=height, seed=seed),
    }


def run(*, quick: bool, seed: int, width: int, height: int) -> list[dict]:
    """Measure every variant interleaved and return the JSON records.

    Args:
        quick: the short configuration (2 scenes, 3 rounds of 60 steps per scene;
            else 4 scenes, 5 rounds of 200).
        seed: seeds the random actions and episode choices.
        width: image width in pixels.
        height: image height in pixels.

    Returns:
        One dict per figure, ready for ``json.dumps``.

    Examples:
        >>> records = run(quick=True, seed=0, width=64, height=64)  # doctest: +SKIP
        >>> [r["name"] for r in records][:3]  # doctest: +SKIP
        ['render_fps', 'core_steps_per_s', 'env_steps_per_s']
    """
    rounds, steps = (3, 60) if quick else (5, 200)
    scenes = _scenes()[:2] if quick else _scenes()
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    per_scene: list[dict] = []
    try:
        for room_type, scene_seed in scenes:
            keys = [TaskKey("val", room_type, 0, scene_seed, e) for e in range(EPISODES)]
            per_scene.append(_runners(keys, width=width, height=height, seed=seed, rng=rng))
        _round(per_scene, VARIANTS, WARMUP)  # caches, first frames, worker start-up
        rates = defaultdict(list)
        for r in range(rounds):
            k = r % len(VARIANTS)
            for variant, rate in _round(per_scene, VARIANTS[k:] + VARIANTS[:k], steps).items():
                rates[variant].append(rate)
        ceiling = _lockstep2_ceiling([runners["core"].step_seconds for runners in per_scene])
    finally:
        resets = sum(runners["core"].resets for runners in per_scene)
        for runners in per_scene:
            for runner in runners.values():
                runner.close()
    common = {
        "resolution": f"{width}x{height}",
        "threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
        "renderer": "tiny",
        "scenes": [f"{t}/{s}" for t, s in scenes],
        "rounds": rounds,
        "steps_per_scene_per_round": steps,
        "quick": quick,
        "seed": seed,
    }
    return _records(rates, ceiling=ceiling, resets=resets, common=common)


def _round(per_scene: list[dict], order: tuple[str, ...], steps: int) -> dict[str, float]:
    """One chunk of every variant on every scene; steps per second by variant.

    The bare renders replay the poses of the core chunk just before them.
    """
    seconds, counts = defaultdict(float), defaultdict(int)
    for runners in per_scene:
        for variant in order:
            s, n = runners[variant].chunk(steps)
            seconds[variant] += s
            counts[variant] += n
            if variant == "core":
                s, n = runners["core"].render_chunk()
                seconds["render"] += s
                counts["render"] += n
    return {variant: counts[variant] / seconds[variant] for variant in seconds}


def _lockstep2_ceiling(step_seconds: list[list[float]]) -> float:
    """The speed-up two workers stepping in lockstep could reach, from single-env step times.

    In lockstep a batched step lasts as long as its slower worker, so pairing
    two independent stretches ``a``, ``b`` of step times gives
    ``2 * mean(a, b) / mean(max(a, b))`` (2.0 if every step took the same time).
    """
    singles = maxima = 0.0
    for seconds in step_seconds:
        half = len(seconds) // 2
        a, b = np.array(seconds[:half]), np.array(seconds[half : 2 * half])
        singles += a.sum() + b.sum()
        maxima += np.maximum(a, b).sum()
    return float(singles / maxima)


def _records(
    rates: dict[str, list[float]], *, ceiling: float, resets: int, common: dict
) -> list[dict]:
    median = {variant: statistics.median(values) for variant, values in rates.items()}

    def record(name: str, value: float, unit: str, per_round: list[float], **extra) -> dict:
        digits = 4 if unit == "ratio" else 2
        return {
            "bench": BENCH,
            "name": name,
            "value": round(value, digits),
            "unit": unit,
            "per_round": [round(v, digits) for v in per_round],
            **extra,
            **common,
            **cpu_description(),
        }

    def ratio(a: str, b: str) -> list[float]:
        return [x / y for x, y in zip(rates[a], rates[b], strict=True)]

    core = record("core_steps_per_s", median["core"], "steps/s", rates["core"], resets=resets)
    return [
        record("render_fps", median["render"], "frames/s", rates["render"]),
        core,
        {**core, "name": "env_steps_per_s", "alias_of": "core_steps_per_s"},
        record(
            "env_over_render",
            median["core"] / median["render"],
            "ratio",
            ratio("core", "render"),
        ),
        record("torchrl_steps_per_s", median["torchrl"], "steps/s", rates["torchrl"]),
        record("serial2_steps_per_s", median["serial2"], "steps/s", rates["serial2"]),
        record(
            "torchrl_overhead",
            1.0 - median["torchrl"] / median["core"],
            "ratio",
            [1.0 - v for v in ratio("torchrl", "core")],
        ),
        record("process2_steps_per_s", median["process2"], "steps/s", rates["process2"]),
        record(
            "process2_speedup",
            median["process2"] / median["core"],
            "ratio",
            ratio("process2", "core"),
        ),
        *[
            record(name, value, unit, per_round, env_class=env_class)
            for variant, env_class in PARALLEL_CLASSES.items()
            for name, value, unit, per_round in (
                (f"{variant}_steps_per_s", median[variant], "steps/s", rates[variant]),
                (
                    f"{variant}_speedup",
                    median[variant] / median["torchrl"],
                    "ratio",
                    ratio(variant, "torchrl"),
                ),
            )
        ],
        record(
            "lockstep2_ceiling",
            ceiling,
            "ratio",
            [],
            note="the most parallel2_speedup can reach given the spread of step times",
        ),
    ]


if __name__ == "__main__":
    run_main(
        run,
        description=__doc__.splitlines()[0],
        quick_help="short run, about a minute",
        seed_help="seed of actions and episodes",
    )
