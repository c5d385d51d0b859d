"""``algo=ppo``'s collection speed with 1 and 2 worker processes, measured in one run.

Prints JSON lines ``{"bench": "ppo_collect", "name", "value", "unit", ...}``:

- ``ppo_frames_per_s_1`` / ``ppo_frames_per_s_2``: frames per second of the
  ``MultiSyncCollector`` ``algo=ppo`` trains with (:func:`baselines.ppo_core.train_ppo_loop`),
  with 1 and 2 workers of one :class:`envs.RearrangeEnv` each, the untrained recurrent
  policy of :func:`baselines.ppo.ppo_modules` acting, and ``set_seed`` (which resets
  every env) before every batch, as in training;
- ``ppo_collect_speedup``: the median over rounds of each round's 2-worker over
  1-worker rate (goal >= 1.8); ``per_round_sync1`` / ``per_round_sync2`` give the
  rates;
- ``async_frames_per_s_2`` and ``async_collect_speedup``: the same with torchrl's
  ``MultiAsyncCollector`` (batches in the order they come, not reproducible; not used
  for training; its workers never wait, so it is not re-seeded between batches), for
  comparison.

The tasks are the first 4 train tasks of each room type (a task is built once per
process; a benchmark over all 4000 would time task generation). Each rate is the
median over rounds of frames over wall time of a batch, after one untimed batch that
starts the workers. The 1- and 2-worker batches alternate, round by round, with the
same seed, so load from elsewhere and the tasks drawn hit both alike; the
asynchronous collector runs after them (its workers never stop collecting).

Usage::

    python benchmarks/ppo_collect.py --quick   # 2 rounds of 256 frames per worker
    python benchmarks/ppo_collect.py           # 8 rounds of 512 frames per worker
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


def _collector(collector_class, workers: int, frames: int, env_fn):
    """A started collector of ``frames`` per worker a batch (its first batch taken, untimed)."""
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
    batches = iter(collector)
    next(batches)  # workers started, tasks of the first episodes built
    return collector, batches


def _batch_rate(collector, batches, workers: int, seed: int) -> float:
    """Frames per second of one batch (as in training, a synchronous batch starts re-seeded)."""
    synchronous = isinstance(collector, MultiSyncCollector)
    if synchronous:  # async workers never wait, so they are never re-seeded
        collector.set_seed(seed)
    start = time.perf_counter()
    # An async batch is one worker's: take `workers` of them for the same frames.
    count = sum(next(batches).numel() for _ in range(1 if synchronous else workers))
    return count / (time.perf_counter() - start)


def _interleaved_rates(sides: dict, rounds: int, frames: int, seed: int, env_fn) -> dict:
    """Each side's batch rates, ``rounds`` of them, the sides' batches interleaved.

    Each round's order rotates and every side gets the same seed: a change of load or
    of tasks hits all sides alike, so per-round ratios compare like with like (a
    synchronous collector's idle workers wait on a pipe and take no CPU).
    """
    collectors = {}
    rates: dict[str, list[float]] = {name: [] for name in sides}
    try:
        for name, (collector_class, workers) in sides.items():
            collectors[name] = _collector(collector_class, workers, frames, env_fn)
        names = list(sides)
        for k in range(rounds):
            shift = k % len(names)
            for name in names[shift:] + names[:shift]:
                collector, batches = collectors[name]
                rates[name].append(_batch_rate(collector, batches, sides[name][1], seed + k))
    finally:
        for collector, _ in collectors.values():
            collector.shutdown()
    return rates


def run(*, quick: bool, seed: int, width: int, height: int) -> list[dict]:
    """Measure both collectors with 1 and 2 workers; the image size is fixed at 64x64."""
    del width, height  # algo=ppo's default size, so the figures are its
    frames, rounds = (256, 2) if quick else (512, 8)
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
    sides = {"sync1": (MultiSyncCollector, 1), "sync2": (MultiSyncCollector, 2)}
    rates = _interleaved_rates(sides, rounds, frames, seed, env_fn)
    # Async workers collect ahead without waiting, so they run alone, after the others.
    rates |= _interleaved_rates({"async2": (MultiAsyncCollector, 2)}, rounds, frames, seed, env_fn)

    def median_ratio(name: str) -> float:
        return statistics.median(a / b for a, b in zip(rates[name], rates["sync1"], strict=True))

    per_round = {f"per_round_{name}": [round(r, 1) for r in rates[name]] for name in rates}
    return [
        record("ppo_frames_per_s_1", statistics.median(rates["sync1"]), "frames/s"),
        record("ppo_frames_per_s_2", statistics.median(rates["sync2"]), "frames/s"),
        record("ppo_collect_speedup", median_ratio("sync2"), "ratio", **per_round),
        record("async_frames_per_s_2", statistics.median(rates["async2"]), "frames/s"),
        record("async_collect_speedup", median_ratio("async2"), "ratio"),
    ]


if __name__ == "__main__":
    run_main(
        run,
        description=__doc__.splitlines()[0],
        quick_help="2 rounds of 256 frames per worker",
        seed_help="the synchronous batches' first seed (round k: seed + k)",
    )
