"""The high-level search env's time per simulator step against MassAgent's on the same episodes.

Prints JSON lines ``{"bench": "search_env", "name", "value", "unit", ...}``:

- ``mass_agent_ms_per_step``: :class:`mass_rl.agent.MassAgent` driven on
  ``envs.RearrangeSim(privileged=True)`` with ground-truth segmentation and
  :class:`~mass_rl.search.LearnedSearchPolicy` (``argmax=True``): the whole
  episode's wall time (reset, simulator, agent, search, the map comparison and
  rearrangement) divided by its simulator steps;
- ``search_env_ms_per_step``: :class:`mass_rl.search.env.SemanticSearchEnv`
  (``segmenter=None``: ground-truth maps through the map Transform) played on
  the same episodes with the argmax of the same network's masked logits:
  wall time divided by the low-level steps (``td["next", "low_level_steps"]``,
  plus the reset's);
- ``search_env_overhead``: ``search_env_ms_per_step / mass_agent_ms_per_step - 1``
  (goal <= 0.15), the median over rounds of each round's ratio (both sides of
  a round ran under the same load; ``of_medians``: the ratio of the two medians);
- ``low_level_steps``: the simulator steps of each side, per episode
  (``mass_agent_steps`` and ``search_env_steps``; equal when both played the
  same episode, ``steps_match``).

Both sides get the same goals: a ``torch.manual_seed(0)``
``SemanticSearchPolicy(hidden=16)``, argmax over the reachable cells, and the
same agent seed per episode (the env seeds its agent with its reset count).
Val episodes at 224x224, one torch thread, after one untimed episode on each
side (a process's first frames load the compiled map kernels). Each round
plays every episode on both sides, who goes first flipping every episode and
round; figures are medians over rounds of each round's total wall time over
its total steps.

Usage::

    python benchmarks/search_env.py --quick   # one episode, one round
    python benchmarks/search_env.py           # three episodes, three rounds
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
from mass_rl.search import LearnedSearchPolicy, SemanticSearchPolicy, masked_log_probs
from mass_rl.search.env import SemanticSearchEnv

BENCH = "search_env"


def _mass_agent_episode(
    sim: RearrangeSim, key, net: SemanticSearchPolicy, seed: int
) -> tuple[float, int]:
    """Seconds and simulator steps of one MassAgent episode (reset to the last step)."""
    task = key.make()  # task generation is no part of either side's time
    agent = MassAgent(
        segmenter=GroundTruthSegmenter(),
        search=LearnedSearchPolicy(net=net, argmax=True),
        seed=seed,
    )
    start = time.perf_counter()
    obs = sim.reset(task)
    agent.reset(obs)
    steps, done = 0, False
    while not done:
        obs, _, done, _ = sim.step(agent.act(obs))
        steps += 1
    return time.perf_counter() - start, steps


def _search_env_episode(
    env: SemanticSearchEnv, key, net: SemanticSearchPolicy, seed: int
) -> tuple[float, int]:
    """Seconds and low-level steps of one SemanticSearchEnv episode, goals from ``net``'s argmax."""
    task = key.make()
    # The env seeds its agent with its seed + the resets since: give it MassAgent's seed.
    env.set_seed(seed)
    start = time.perf_counter()
    td = env.reset(task=task)
    steps = int(td["low_level_steps"])
    while True:
        with torch.no_grad():
            logits = net(td["observation"][None])[0]
        log_probs = masked_log_probs(logits, td["action_mask"].reshape(logits.shape))
        td.set("action", log_probs.flatten().argmax())
        td = env.step(td)["next"]
        steps += int(td["low_level_steps"])
        if td["done"].item():
            return time.perf_counter() - start, steps


def run(*, quick: bool, seed: int, width: int, height: int) -> list[dict]:
    """Play the episodes on both sides and return the JSON records (see the module docstring).

    Args:
        quick: one episode and one round (else three of each), under a minute.
        seed: the agent's seed of the first timed episode (then ``seed + 1``, ...).
        width: image width in pixels.
        height: image height in pixels.

    Returns:
        One dict per figure, ready for ``json.dumps``.
    """
    torch.set_num_threads(1)
    keys = split_tasks("val")[: 1 if quick else 3]
    rounds = 1 if quick else 3
    torch.manual_seed(0)
    net = SemanticSearchPolicy(hidden=16).eval()
    sim = RearrangeSim(width=width, height=height, privileged=True)
    env = SemanticSearchEnv(segmenter=None, tasks=list(keys), width=width, height=height)
    agent_ms, env_ms = [], []
    try:
        # Untimed: the first frames load the compiled kernels, the first resets warm caches.
        _mass_agent_episode(sim, keys[0], net, seed)
        _search_env_episode(env, keys[0], net, seed)
        for r in range(rounds):
            agent_s = env_s = 0.0
            agent_steps, env_steps = [], []
            for e, key in enumerate(keys):
                sides = [
                    lambda key=key, e=e: _mass_agent_episode(sim, key, net, seed + e),
                    lambda key=key, e=e: _search_env_episode(env, key, net, seed + e),
                ]
                agent_first = (r + e) % 2 == 0
                results = [side() for side in (sides if agent_first else sides[::-1])]
                (a_s, a_n), (e_s, e_n) = results if agent_first else results[::-1]
                agent_s, env_s = agent_s + a_s, env_s + e_s
                agent_steps.append(a_n)
                env_steps.append(e_n)
            agent_ms.append(agent_s / sum(agent_steps) * 1e3)
            env_ms.append(env_s / sum(env_steps) * 1e3)
    finally:
        sim.close()
        env.close()
    agent, searched = statistics.median(agent_ms), statistics.median(env_ms)
    # Paired by round: both sides of a round ran under the same load from other processes.
    overheads = [e / a - 1 for e, a in zip(env_ms, agent_ms, strict=True)]
    common = {
        "resolution": f"{width}x{height}",
        "threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
        "episodes": len(keys),
        "rounds": rounds,
        "quick": quick,
        "seed": seed,
    }

    record = recorder(BENCH, common, digits=3)

    return [
        record("mass_agent_ms_per_step", agent, "ms", per_round=agent_ms, steps=sum(agent_steps)),
        record("search_env_ms_per_step", searched, "ms", per_round=env_ms, steps=sum(env_steps)),
        record(
            "search_env_overhead",
            statistics.median(overheads),
            "ratio",
            per_round=overheads,
            of_medians=searched / agent - 1,
        ),
        record(
            "low_level_steps",
            sum(env_steps),
            "steps",
            mass_agent_steps=agent_steps,
            search_env_steps=env_steps,
            steps_match=agent_steps == env_steps,
        ),
    ]


if __name__ == "__main__":
    run_main(
        run,
        description=__doc__.splitlines()[0],
        quick_help="one val episode and one round (else three of each)",
        seed_help="the agent's seed of the first episode",
    )
