"""The PPO loop's correctness check: ``algo=ppo``'s code, unchanged, solves CartPole-v1.

Prints JSON lines ``{"bench": "ppo_sanity", "name", "value", "unit", ...}``:

- ``cartpole_eval_mean_return``: mean return of the greedy policy over 20 evaluation
  episodes after training (solved: >= 475; the episode cap is 500);
- ``cartpole_frames``: the env steps trained on (the budget);
- ``cartpole_first_solved_frames``: simulator steps at the first batch whose finished
  training episodes averaged >= 475 (``null`` if none did);
- ``cartpole_wall_s``: wall-clock seconds of training.

The loop is :func:`baselines.ppo_core.train_ppo_loop` with
:func:`baselines.networks.actor_critic`'s GRU core (the settings in
:data:`baselines.cartpole.CARTPOLE_SETTINGS`), 2 collector workers.

Usage::

    python benchmarks/ppo_sanity.py --quick   # 40,960 frames, about 4 minutes
    python benchmarks/ppo_sanity.py           # 81,920 frames, about 8 minutes
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from _cli import recorder, run_main  # benchmarks/ is the script's folder

from baselines.cartpole import train_cartpole


def run(*, quick: bool, seed: int, width: int, height: int) -> list[dict]:
    """Train and score CartPole; the image size options do not apply."""
    del width, height
    frames = 40_960 if quick else 81_920
    with tempfile.TemporaryDirectory() as tmp:
        metrics = train_cartpole(Path(tmp), frames=frames, seed=seed)
        rows = [json.loads(line) for line in (Path(tmp) / "curve.jsonl").read_text().splitlines()]
    solved = next((r["sim_steps"] for r in rows if (r.get("episode_return") or 0) >= 475), None)
    record = recorder("ppo_sanity", {"env": "CartPole-v1", "seed": seed, "eval_episodes": 20})
    return [
        record("cartpole_eval_mean_return", metrics["eval_mean_return"], "return"),
        record("cartpole_frames", metrics["sim_steps"], "frames"),
        record("cartpole_first_solved_frames", solved, "frames"),
        record("cartpole_wall_s", metrics["wall_s"], "s"),
    ]


if __name__ == "__main__":
    run_main(
        run,
        description=__doc__.splitlines()[0],
        quick_help="train 40,960 frames instead of 81,920",
        seed_help="the training seed",
    )
