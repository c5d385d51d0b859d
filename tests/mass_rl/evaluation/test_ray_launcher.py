"""launcher=ray: mass_rl.evaluation.launcher.ray_map and evaluate.py on Ray actors.

The same contract as launcher=local (test_launcher.py, tests/test_evaluate_launcher.py):
every result once, a dead worker's item run again, the records of an in-process run.
One local Ray of 2 CPUs serves the module (``ray_map`` uses a Ray already
initialized and leaves it open); the workers are Ray actors, which find this
module through the driver's ``sys.path`` that ``ray_map`` hands them. The
evaluations use the real simulator at 32x32 with short phases.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

ray = pytest.importorskip("ray")

from launcher_faults import (  # noqa: E402
    DiesOnce,
    Refused,
    always_dies,
    exit_at_once,
    refuse,
    square,
)

import evaluate  # noqa: E402
from envs.cli import compose_config  # noqa: E402
from evaluate import AGENTS, AgentSpec, ConfigError, run  # noqa: E402
from mass_rl.evaluation.launcher import ray_map  # noqa: E402

ROOT = Path(evaluate.__file__).resolve().parent
SMALL = ["env.width=32", "env.height=32", "env.max_steps_walkthrough=20",
         "env.max_steps_unshuffle=30"]  # fmt: skip
VICTIM = "val/living_room/0/17"  # the second val episode: the one whose worker dies


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_every_result_comes_once():
    assert sorted(ray_map(square, range(7), workers=2)) == [x * x for x in range(7)]
    assert sorted(ray_map(square, [3, 1], workers=None)) == [1, 9]  # one per CPU: 2
    assert list(ray_map(square, [], workers=2)) == []
    with pytest.raises(ValueError, match="workers must be >= 1"):
        list(ray_map(square, [1], workers=0))
    assert ray.is_initialized(), "the caller's Ray stays open"


def test_a_killed_actor_has_its_item_run_again_and_nothing_twice(tmp_path, caplog):
    results = list(ray_map(DiesOnce(2, tmp_path / "died", die=exit_at_once), range(6), workers=2))
    assert (tmp_path / "died").exists(), "an actor's process exited mid-item"
    assert sorted(square for square, _ in results) == [x * x for x in range(6)]  # once each
    assert re.search(r"a Ray worker died \(\w+Error\) running 2; running it again", caplog.text)


def test_an_item_that_kills_every_worker_is_an_error():
    with pytest.raises(RuntimeError, match=r"^1 killed 2 Ray workers .*not run again"):
        list(ray_map(always_dies, [1], workers=1, retries=1))


def test_an_exception_in_an_actor_is_raised_here_with_its_traceback():
    with pytest.raises(Refused, match=r"^no [01]$") as info:
        list(ray_map(refuse, [0, 1], workers=2))
    assert "in refuse" in str(info.value.__cause__)


def _compose(*overrides: str) -> Any:
    return compose_config("config", list(overrides))


def _records(out: Path) -> dict[str, dict]:
    """The stored records by id, without ``wall_s`` (the one field that may differ)."""
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == len({r["id"] for r in records}), "an episode stored twice"
    return {r["id"]: {k: v for k, v in r.items() if k != "wall_s"} for r in records}


def test_the_ray_launcher_config_and_its_errors(tmp_path, monkeypatch):
    launcher = _compose("launcher=ray").launcher
    assert dict(launcher) == {"name": "ray", "workers": "auto", "address": ""}
    out = f"output_dir={tmp_path / 'eval'}"
    with pytest.raises(ConfigError, match="launcher.address must be empty .* got 5"):
        run(_compose("launcher=ray", "launcher.address=5", "episodes=1", out), progress=False)
    with pytest.raises(ConfigError, match="launcher.workers must be a positive integer"):
        run(_compose("launcher=ray", "launcher.workers=0", "episodes=1", out), progress=False)
    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed: `import ray` fails
    with pytest.raises(ConfigError, match=r"needs Ray.*pip install -e \.\[ray\]"):
        run(_compose("launcher=ray", "episodes=1", out), progress=False)
    assert not (tmp_path / "eval").exists()


class _DiesMidEpisode:
    """An agent whose process exits at its third step, the first time (``marker``)."""

    def __init__(self, agent: Any, marker: Path):
        self.agent, self.marker, self.steps = agent, marker, 0

    def reset(self, obs):
        self.agent.reset(obs)

    def act(self, obs):
        self.steps += 1
        if self.steps == 3 and not self.marker.exists():
            self.marker.touch()
            os._exit(1)
        return self.agent.act(obs)

    def __getattr__(self, name: str):
        if name == "agent":
            raise AttributeError(name)
        return getattr(self.agent, name)


def _build_dying_mass(sim, task, key, agent_cfg, *, marker: str, driver: int):
    """``agent=mass``'s agent, dying mid-episode in the actor that first runs :data:`VICTIM`."""
    agent = AGENTS["mass"].build(sim, task, key, agent_cfg)
    if key.id != VICTIM or os.getpid() == driver:
        return agent
    return _DiesMidEpisode(agent, Path(marker))


def test_ray_gives_the_records_of_local_with_an_actor_killed_mid_episode(tmp_path, caplog):
    mass = ["agent=mass", "perception=gt", "search=oracle", "episodes=3", *SMALL]
    here, on_ray = tmp_path / "here", tmp_path / "ray"
    run(_compose(*mass, "launcher.workers=1", f"output_dir={here}"), progress=False)
    marker, spec = tmp_path / "died", AGENTS["mass"]
    build = functools.partial(_build_dying_mass, marker=str(marker), driver=os.getpid())
    dying = {**AGENTS, "mass": AgentSpec(build, spec.privileged, spec.score)}
    cfg = _compose(*mass, "launcher=ray", "launcher.workers=2", f"output_dir={on_ray}")
    summary = run(cfg, agents=dying, progress=False)
    assert marker.exists(), "an actor died mid-episode"
    assert re.search(r"a Ray worker died \(\w+Error\) running TaskKey\(split='val'", caplog.text)
    assert summary["episodes"] == 3
    assert _records(on_ray) == _records(here)
    assert json.loads((on_ray / "summary.json").read_text()) == summary


def _running(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _actors() -> set[int]:
    """The pids of this machine's ``ray_map`` actors (their process title names the class)."""
    pids = set()
    for stat in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if b"ray::_RayWorker" in stat.read_bytes():
                pids.add(int(stat.parent.name))
        except OSError:
            continue
    return pids


def test_a_killed_ray_driver_resumes_with_nothing_lost_or_twice(tmp_path):
    out = tmp_path / "eval"
    command = [sys.executable, "evaluate.py", "agent=random", "episodes=8", "env.width=32",
               "env.height=32", "launcher=ray", "launcher.workers=2", f"output_dir={out}",
               f"hydra.run.dir={tmp_path / 'hydra'}"]  # fmt: skip
    store, log = out / "episodes.jsonl", tmp_path / "driver.log"
    before = _actors()  # this module's Ray has none running now; another test run may
    with open(log, "wb") as output:  # its own session: its local Ray is its process group's
        driver = subprocess.Popen(command, cwd=ROOT, stdout=output, stderr=subprocess.STDOUT,
                                  start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 180
        while not (store.exists() and store.read_text().count("\n") >= 1):
            assert driver.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "no episode stored in time"
            time.sleep(0.02)
        actors = _actors() - before
        driver.kill()  # SIGKILL: no cleanup, no last words
        driver.wait()
        deadline = time.monotonic() + 30
        while any(map(_running, actors)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert actors and not any(map(_running, actors)), "the killed driver's actors live on"
    finally:  # nothing this test started outlives it (Ray's agents outlive a SIGKILL-ed driver)
        if driver.poll() is None:
            driver.kill()
            driver.wait()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(driver.pid, signal.SIGKILL)
    stored = store.read_text().count("\n")
    assert 1 <= stored < 8, "the driver was killed mid-run"

    rerun = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"resuming: {stored} of 8 episodes" in rerun.stdout + rerun.stderr
    assert len(_records(out)) == 8
    assert json.loads((out / "summary.json").read_text())["episodes"] == 8


def test_experiments_run_on_ray_into_the_same_cache_as_local(tmp_path):
    from mass_rl.experiments import load_experiment
    from mass_rl.experiments.run import plan_experiment

    experiment = load_experiment("budget")
    local, _ = plan_experiment(experiment, scale="small", cache_dir=tmp_path)
    on_ray, _ = plan_experiment(
        experiment, scale="small", overrides=["launcher=ray", "launcher.workers=2"],
        cache_dir=tmp_path,
    )  # fmt: skip
    assert [e.output_dir for e in on_ray] == [e.output_dir for e in local]
    assert {e.config.launcher.name for e in on_ray} == {"ray"}
