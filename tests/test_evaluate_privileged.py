"""evaluate.py's strong guarantee: an agent that needs no ground truth gets none to leak (issue 20).

Every configuration without ``gt`` or ``oracle`` (and not the expert) runs on a
simulator built with ``privileged=False``, and its agent's builder gets only
the simulator's :class:`evaluate.PublicSim` and no task. Only the
configurations that need ground truth get the privileged simulator. Each
configuration is composed by Hydra and run through ``evaluate.run`` on the real
simulator, one short episode each.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from hydra import compose, initialize_config_dir

import evaluate
from envs import RearrangeSim
from evaluate import AGENTS, AgentSpec, PublicSim, run

CONFIGS = Path(evaluate.__file__).resolve().parent / "configs"
#: Agents whose builders need a trained file this checkout may lack: the probe stands in.
NEEDS_TRAINING = ("ppo", "sb3_ppo")
#: Where ground truth lies on a simulator (and on its task, which a builder must not get).
GROUND_TRUTH_ACCESSORS = ("world", "task", "changed_seen", "_episode", "_privileged")


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONFIGS / group).glob("*.yaml"))


def _configurations() -> list[tuple[str, ...]]:
    """Every agent, and every perception and search of ``agent=mass``, as overrides."""
    plain = [(f"agent={name}",) for name in _options("agent") if name != "mass"]
    mass = [
        ("agent=mass", f"perception={perception}", f"search={search}")
        for perception in _options("perception")
        for search in _options("search")
    ]
    return plain + mass


def _needs_ground_truth(overrides: tuple[str, ...]) -> bool:
    """The contract: the expert, GT perception and oracle search, and nothing else."""
    return "agent=expert" in overrides or any(o.endswith(("=gt", "=oracle")) for o in overrides)


class _Probe:
    """Stands in for (or wraps) the built agent: keeps what it was given and what it saw.

    Args:
        sim: the simulator the builder got.
        task: the task the builder got.
        agent: the agent the real builder made from them (``None``: act 0).
    """

    def __init__(self, sim: Any, task: Any, agent: Any = None):
        self.given_sim, self.given_task, self.agent = sim, task, agent
        self.observations: list = []

    def reset(self, obs):
        self.observations.append(obs)
        if self.agent is not None:
            self.agent.reset(obs)

    def act(self, obs):
        self.observations.append(obs)
        return 0 if self.agent is None else self.agent.act(obs)

    def episode_record(self) -> dict:
        record = getattr(self.agent, "episode_record", None)
        return record() if callable(record) else {}

    def __getattr__(self, name: str):  # what a spec's score reads (e.g. ``disagreements``)
        if name == "agent":
            raise AttributeError(name)
        return getattr(self.agent, name)


def _probing(name: str, spec: AgentSpec, probes: list[_Probe]) -> AgentSpec:
    """``spec`` with its privileges and score, building a :class:`_Probe` around its agent."""

    def build(sim, task, key, agent_cfg):
        agent = None if name in NEEDS_TRAINING else spec.build(sim, task, key, agent_cfg)
        probes.append(_Probe(sim, task, agent))
        return probes[-1]

    return AgentSpec(build, privileged=spec.privileged, score=spec.score)


@pytest.mark.parametrize("overrides", _configurations(), ids=" ".join)
def test_only_the_configurations_that_need_ground_truth_get_it(overrides, tmp_path):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONFIGS)):
        cfg = compose(
            "config",
            overrides=[
                *overrides,
                "episodes=1",
                "env.width=32",
                "env.height=32",
                "env.max_steps_walkthrough=2",
                "env.max_steps_unshuffle=2",
                f"output_dir={tmp_path}",
            ],
        )
    sims: list[RearrangeSim] = []

    def make_sim(**options) -> RearrangeSim:
        sims.append(RearrangeSim(**options))
        return sims[-1]

    probes: list[_Probe] = []
    agents = {name: _probing(name, spec, probes) for name, spec in AGENTS.items()}
    run(cfg, make_sim=make_sim, agents=agents, progress=False)
    (sim,), (probe,) = sims, probes
    assert probe.observations, "the agent played"
    if "agent=mass" in overrides:  # scored by the evaluation, from the task, as before
        record = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
        assert {"disagreements", "disagreement_recall", "failure_missed"} <= set(record)
    seen_privileged = ["privileged" in obs for obs in probe.observations]
    if _needs_ground_truth(overrides):
        assert sim.privileged and probe.given_sim is sim and probe.given_task is not None
        assert all(seen_privileged)
        return
    assert not sim.privileged, "built with privileged=False: there is nothing to leak"
    assert not any(seen_privileged)
    given = probe.given_sim
    assert isinstance(given, PublicSim) and probe.given_task is None
    assert [name for name in GROUND_TRUTH_ACCESSORS if hasattr(given, name)] == []
    assert "privileged" not in given.observation_fields()
    assert given.action_names == sim.action_names


def test_a_privileged_simulator_has_no_public_face():
    sim = RearrangeSim(width=32, height=32, privileged=True)
    try:
        with pytest.raises(ValueError, match="privileged"):
            PublicSim.of(sim)
    finally:
        sim.close()
