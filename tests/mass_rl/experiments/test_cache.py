"""The cache key: what an evaluation's records depend on, and nothing else."""

from __future__ import annotations

import threading

from envs.cli import compose_config
from mass_rl.experiments import configuration, configuration_dir, configuration_hash
from mass_rl.experiments.cache import locked


def _hash(overrides):
    return configuration_hash(configuration(compose_config("config", overrides)))


def test_the_key_is_the_split_seed_agent_and_env():
    base = _hash(["agent=random"])
    assert base == _hash(["agent=random", "launcher.workers=1", "threads=2", "figures=true"])
    assert base == _hash(["agent=random", "perception=learned"])  # random has no perception
    assert base == _hash(["agent=random", "episodes=7", "output_dir=elsewhere"])
    others = [["seed=1"], ["split=test"], ["env.width=64"], ["env=easy"]]
    hashes = {_hash(["agent=random", *more]) for more in others}
    assert len(hashes) == len(others) and base not in hashes


def test_custom_tasks_and_checkpoint_contents_enter_the_key(tmp_path):
    custom = ["agent=random", "split=custom", "tasks.scene_seeds=[100]"]
    assert _hash(custom) != _hash([*custom[:2], "tasks.scene_seeds=[101]"])
    checkpoint = tmp_path / "policy.pt"
    ppo = ["agent=ppo", f"agent.checkpoint={checkpoint}"]
    missing = _hash(ppo)
    checkpoint.write_bytes(b"one")
    first = _hash(ppo)
    checkpoint.write_bytes(b"two")  # retrained: its episodes are another configuration's
    assert len({missing, first, _hash(ppo)}) == 3
    cfg = compose_config("config", ppo)
    assert list(configuration(cfg)["files"]) == [str(checkpoint)]
    assert configuration_dir(tmp_path, cfg) == tmp_path / _hash(ppo)


def test_one_evaluation_at_a_time_per_directory(tmp_path, caplog):
    caplog.set_level("INFO", logger="mass_rl.experiments.cache")
    order = []

    def second():
        with locked(tmp_path / "abc"):
            order.append("second")

    with locked(tmp_path / "abc"):
        thread = threading.Thread(target=second)
        thread.start()
        thread.join(timeout=0.5)
        assert thread.is_alive()  # waiting for the first
        order.append("first")
    thread.join(timeout=5)
    assert order == ["first", "second"]
    assert "is being evaluated by another process: waiting for it" in caplog.text
