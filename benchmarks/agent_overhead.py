"""MassAgent's own time per step against the simulator's, and the map comparison's time.

Prints JSON lines ``{"bench": "agent_overhead", "name", "value", "unit", ...}``:

- ``agent_ms_per_step``: :meth:`mass_rl.agent.MassAgent.act` minus its
  segmentation (ground truth here, so nearly free): mapping, traversability,
  search, planning, following, the map comparison and rearrangement logic;
- ``sim_ms_per_step``: :meth:`envs.RearrangeSim.step` (render included);
- ``agent_over_sim``: their ratio (goal <= 0.25);
- ``disagreement_ms``: one :class:`~mass_rl.rearrange.MapDisagreementDetector`
  call on the episode's two final maps (goal <= 100).

The agent runs whole val episodes at 224x224 with ground-truth segmentation
and frontier search, one torch thread, each step timed on both sides, after
one untimed episode (a process's first frames load the compiled map kernels,
about 0.15 s once).

Usage::

    python benchmarks/agent_overhead.py --quick   # one episode
    python benchmarks/agent_overhead.py           # three episodes
"""

from __future__ import annotations

import os
import statistics
import time

import torch
from _cli import recorder, run_main  # benchmarks/ is the script's folder

from envs import RearrangeSim, split_tasks
from mass_rl.agent import MassAgent
from mass_rl.perception import GroundTruthSegmenter
from mass_rl.search import make_search_policy

BENCH = "agent_overhead"


class _TimedSegmenter(GroundTruthSegmenter):
    """Ground truth that keeps the seconds it spent (subtracted from the agent's)."""

    seconds = 0.0

    def __call__(self, semantic):
        start = time.perf_counter()
        out = super().__call__(semantic)
        self.seconds += time.perf_counter() - start
        return out


def _episode(sim: RearrangeSim, key, seed: int) -> tuple[float, float, int, float]:
    """Agent seconds (segmentation excluded), simulator seconds, steps, detection ms."""
    segmenter = _TimedSegmenter()
    agent = MassAgent(segmenter=segmenter, search=make_search_policy("frontier"), seed=seed)
    obs = sim.reset(key.make())
    agent.reset(obs)
    agent_s = sim_s = 0.0
    steps, done = 0, False
    while not done:
        start = time.perf_counter()
        action = agent.act(obs)
        middle = time.perf_counter()
        obs, _, done, _ = sim.step(action)
        agent_s += middle - start
        sim_s += time.perf_counter() - middle
        steps += 1
    start = time.perf_counter()
    agent.detector(agent.maps[0], agent.maps[1])
    detection_ms = (time.perf_counter() - start) * 1e3
    return agent_s - segmenter.seconds, sim_s, steps, detection_ms


def run(*, quick: bool, seed: int, width: int, height: int) -> list[dict]:
    """Run the episodes and return the JSON records (see the module docstring)."""
    torch.set_num_threads(1)
    keys = split_tasks("val")[: 1 if quick else 3]
    sim = RearrangeSim(width=width, height=height, privileged=True)
    try:
        _episode(sim, keys[0], seed)  # untimed: the first frames load the compiled kernels
        results = [_episode(sim, key, seed) for key in keys]
    finally:
        sim.close()
    steps = sum(r[2] for r in results)
    agent_ms = sum(r[0] for r in results) / steps * 1e3
    sim_ms = sum(r[1] for r in results) / steps * 1e3
    common = {
        "resolution": f"{width}x{height}",
        "threads": 1,
        "cpus": os.cpu_count(),
        "episodes": len(keys),
        "steps": steps,
        "quick": quick,
        "seed": seed,
    }

    record = recorder(BENCH, common, digits=3)

    return [
        record("agent_ms_per_step", agent_ms, "ms"),
        record("sim_ms_per_step", sim_ms, "ms"),
        record("agent_over_sim", agent_ms / sim_ms, "ratio"),
        record(
            "disagreement_ms",
            statistics.median(r[3] for r in results),
            "ms",
            per_episode=[round(r[3], 1) for r in results],
        ),
    ]


if __name__ == "__main__":
    run_main(
        run,
        description=__doc__.splitlines()[0],
        quick_help="one val episode (else three)",
        seed_help="the agent's seed",
    )
