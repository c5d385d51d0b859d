"""``algo=ppo``'s collection speed with 1 and 2 worker processes, measured in one run.

Prints JSON lines ``{"bench": "ppo_collect", "name", "value", "unit", ...}``:

- ``ppo_frames_per_s_1`` / ``ppo_frames_per_s_2``: frames per second of the
  ``MultiSyncCollector`` ``algo=ppo`` trains with (:func:`baselines.ppo_core.train_ppo_loop`),
  with 1 and 2 workers of one :class:`envs.RearrangeEnv` each, the untrained recurrent
  policy of :func:`baselines.ppo.ppo_modules` acting, and ``set_seed`` (which resets
  every env) before every batch, as in training;
- ``ppo_collect_speedup``: ``ppo_frames_per_s_2 / ppo_frames_per_s_1`` (goal >= 1.8);
- ``async_frames_per_s_2`` and ``async_collect_speedup``: the same with torchrl's
  ``MultiAsyncCollector`` (batches in the order they come, not reproducible; not used
  for training; its workers never wait, so it is not re-seeded between batches), for
  comparison.

The tasks are the first 4 train tasks of each room type (a task is built once per
process; a benchmark over all 4000 would time task generation). Each figure is the
median over rounds of frames over wall time of a batch, after one untimed batch that
starts the workers.

Usage::

    python benchmarks/ppo_collect.py --quick   # 2 rounds of 256 frames per worker
    python benchmarks/ppo_collect.py           # 5 rounds of 512 frames per worker
"""

from __future__ import annotations

import functools
import statistics
import time

from _cli import recorder, run_main  # benchmarks/ is the script's folder
from torchrl.collectors import MultiAsyncCollector, MultiSyncCollector

from baselines.ppo import make_ppo_env, ppo_modules
from envs import ROOM_TYPES, select_tasks

HIDDEN = 128


def _tasks() -> tuple:
    return tuple(key for room in ROOM_TYPES for key in select_tasks("train", room_types=[room])[:4])


def _rate(collector_class, workers: int, frames: int, rounds: int, env_fn) -> float:
    actor = ppo_modules(width=64, height=64, hidden=HIDDEN).actor
    collector = collector_class(
        [env_fn] * workers,
        actor,
        frames_per_batch=frames * workers if collector_class is MultiSyncCollector else frames,
        total_frames=-1,
        cat_results="stack" if collector_class is MultiSyncCollector else None,
        auto_register_policy_transforms=False,
        num_threads=1,
    )
    rates = []
    try:
        batches = iter(collector)
        next(batches)  # workers started, tasks of the first episodes built
        for k in range(rounds):
            if collector_class is MultiSyncCollector:  # as in training; async workers never wait
                collector.set_seed(k)
            start = time.perf_counter()
            # An async batch is one worker's: take `workers` of them for the same frames.
            count = sum(
                next(batches).numel()
                for _ in range(1 if collector_class is MultiSyncCollector else workers)
            )
            rates.append(count / (time.perf_counter() - start))
    finally:
        collector.shutdown()
    return statistics.median(rates)


def run(*, quick: bool, seed: int, width: int, height: int) -> list[dict]:
    """Measure both collectors with 1 and 2 workers; the image size is fixed at 64x64."""
    del width, height  # algo=ppo's default size, so the figures are its
    frames, rounds = (256, 2) if quick else (512, 5)
    env_fn = functools.partial(
        make_ppo_env,
        tasks=_tasks(),
        width=64,
        height=64,
        max_steps=(250, 500),
        hidden=HIDDEN,
        reward_scale=0.1,
    )
    record = recorder(
        "ppo_collect",
        {"width": 64, "height": 64, "frames_per_worker": frames, "rounds": rounds},
        digits=3,
    )
    sync1 = _rate(MultiSyncCollector, 1, frames, rounds, env_fn)
    sync2 = _rate(MultiSyncCollector, 2, frames, rounds, env_fn)
    async2 = _rate(MultiAsyncCollector, 2, frames, rounds, env_fn)
    return [
        record("ppo_frames_per_s_1", sync1, "frames/s"),
        record("ppo_frames_per_s_2", sync2, "frames/s"),
        record("ppo_collect_speedup", sync2 / sync1, "ratio"),
        record("async_frames_per_s_2", async2, "frames/s"),
        record("async_collect_speedup", async2 / sync1, "ratio"),
    ]


if __name__ == "__main__":
    run_main(
        run,
        description=__doc__.splitlines()[0],
        quick_help="2 rounds of 256 frames per worker",
        seed_help="unused (the batches are seeded by round)",
    )
