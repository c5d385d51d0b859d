"""SemanticMapTransform's compact top-down outputs: bytes per frame and what they cost in accuracy.

Prints one JSON line per compact configuration ``{"bench": "map_compact",
"top_down_dtype", "top_down_classes", ...}`` with:

- ``bytes_per_frame_float32`` / ``bytes_per_frame_compact``: one env's
  ``("map", "top_down")`` per frame, the default (float32, 66 classes) and
  the compact one; ``rollout_2048_gb_compact``: 2048 compact frames, GB (1e9 bytes).
  (A torchrl collector batch holds each observation twice, at the root and
  under ``"next"``, unless one copy is dropped.)
- ``max_abs_error``: the largest ``|compact - float32|`` over every frame,
  cell and kept channel, the compact output read as a probability
  (``value / 255`` for uint8);
- ``argmax_changed_fraction``: over the (frame, cell) pairs with any mass in
  the kept channels, the fraction whose argmax over the kept channels differs
  between the compact and the float32 output (the rounding's cost);
- ``dropped_argmax_fraction``: over the (frame, cell) pairs with any mass in
  any class, the fraction whose float32 argmax is a class the compact output
  leaves out (the channel selection's cost; 0 with all classes);
- ``output_us_float32`` / ``output_us_compact``: the median time the
  transform takes to write its output for one frame (copy, select, cast; the
  fusion is not included), ``torch.set_num_threads(1)``.

Every configuration is a :class:`~mass_rl.transforms.SemanticMapTransform`
of its own (GT segmentation, ``ground_truth_map_transform``) in one
``Compose`` after the float32 reference, so all of them fuse the same frames:
``RearrangeEnv(split="val", width=64, height=64, privileged=True)``, seeded
episodes of random navigation (moves, rotations, look up/down): a walkthrough
of ``WALK`` steps, "done", then ``UNSHUFFLE`` steps into the unshuffle map.

Usage::

    python benchmarks/map_compact.py            # 4 episodes, about 30 s
    python benchmarks/map_compact.py --quick    # 1 episode
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch
from map_update import NAVIGATION  # benchmarks/ is the script's folder
from tensordict import TensorDict
from torchrl.envs import Compose, TransformedEnv

from envs import ACTIONS, CLASS_INDEX, RearrangeEnv
from mass_rl.cpu import cpu_description
from mass_rl.transforms import ground_truth_map_transform
from mass_rl.transforms.semantic_map import COMPACT_TOP_DOWN_CLASSES

BENCH = "map_compact"
WALK, UNSHUFFLE = 40, 20
ROLLOUT = 2048
# name -> (top_down_dtype, top_down_classes)
CONFIGS = {
    "float16_all": ("float16", None),
    "uint8_all": ("uint8", None),
    "float32_compact_classes": ("float32", COMPACT_TOP_DOWN_CLASSES),
    "uint8_compact_classes": ("uint8", COMPACT_TOP_DOWN_CLASSES),
}


def _as_probability(out: torch.Tensor) -> torch.Tensor:
    return out.float() / 255 if out.dtype == torch.uint8 else out.float()


def _output_us(transform, reps: int = 200) -> float:
    """Median microseconds of one output write (the kept maps as they are now)."""
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        transform._write(TensorDict({}, batch_size=()))
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6


def run(*, episodes: int, seed: int, width: int, height: int) -> list[dict]:
    torch.set_num_threads(1)
    transforms = {"float32": ground_truth_map_transform()}  # the reference, under "map"
    for name, (dtype, classes) in CONFIGS.items():
        transforms[name] = ground_truth_map_transform(
            out_key=name, top_down_dtype=dtype, top_down_classes=classes
        )
    env = TransformedEnv(
        RearrangeEnv(split="val", width=width, height=height, privileged=True),
        Compose(*transforms.values()),
    )
    env.set_seed(seed)
    rng = torch.Generator().manual_seed(seed)
    stats = {
        name: {"err": 0.0, "kept": 0, "changed": 0, "mass": 0, "dropped": 0} for name in CONFIGS
    }
    frames = 0
    try:
        for _ in range(episodes):
            td = env.reset()
            plan = [NAVIGATION[i] for i in torch.randint(len(NAVIGATION), (WALK,), generator=rng)]
            plan += ["done"]
            plan += [
                NAVIGATION[i] for i in torch.randint(len(NAVIGATION), (UNSHUFFLE,), generator=rng)
            ]
            for action in [None, *plan]:
                if action is not None:
                    td = td.set("action", torch.tensor(ACTIONS.index(action)))
                    td = env.step_mdp(env.step(td))
                frames += 1
                full = td["map", "top_down"]
                full_argmax = full.argmax(0)
                any_mass = full.amax(0) > 0
                for name, (_, classes) in CONFIGS.items():
                    s = stats[name]
                    small = _as_probability(td[name, "top_down"])
                    ref = full if classes is None else full[[CLASS_INDEX[c] for c in classes]]
                    s["err"] = max(s["err"], float((small - ref).abs().max()))
                    kept_mass = ref.amax(0) > 0
                    s["kept"] += int(kept_mass.sum())
                    s["changed"] += int((kept_mass & (small.argmax(0) != ref.argmax(0))).sum())
                    s["mass"] += int(any_mass.sum())
                    if classes is not None:
                        dropped = torch.ones(len(full), dtype=torch.bool)
                        dropped[[CLASS_INDEX[c] for c in classes]] = False
                        s["dropped"] += int((any_mass & dropped[full_argmax]).sum())
        reference_us = _output_us(transforms["float32"])
        records = []
        for name, (dtype, classes) in CONFIGS.items():
            s, transform = stats[name], transforms[name]
            records.append(
                {
                    "bench": BENCH,
                    **cpu_description(),
                    "top_down_dtype": dtype,
                    "top_down_classes": "all" if classes is None else "COMPACT_TOP_DOWN_CLASSES",
                    "channels": transform.top_down_shape[0],
                    "bytes_per_frame_float32": transforms["float32"].top_down_nbytes,
                    "bytes_per_frame_compact": transform.top_down_nbytes,
                    "rollout_2048_gb_compact": round(ROLLOUT * transform.top_down_nbytes / 1e9, 3),
                    "max_abs_error": s["err"],
                    "argmax_changed_fraction": s["changed"] / max(s["kept"], 1),
                    "dropped_argmax_fraction": s["dropped"] / max(s["mass"], 1),
                    "cells_with_mass": s["mass"],
                    "output_us_float32": round(reference_us, 1),
                    "output_us_compact": round(_output_us(transform), 1),
                    "frames": frames,
                    "episodes": episodes,
                    "seed": seed,
                    "resolution": f"{width}x{height}",
                }
            )
        return records
    finally:
        env.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one episode instead of four")
    parser.add_argument("--seed", type=int, default=0, help="task schedule and actions seed")
    parser.add_argument("--width", type=int, default=64, help="image width (default 64)")
    parser.add_argument("--height", type=int, default=64, help="image height (default 64)")
    args = parser.parse_args(argv)
    episodes = 1 if args.quick else 4
    for record in run(episodes=episodes, seed=args.seed, width=args.width, height=args.height):
        print(json.dumps(record), flush=True)


if __name__ == "__main__":
    main()
