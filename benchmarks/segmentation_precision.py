"""Segmenter training: steps per second in float32 and in bfloat16 on this CPU, in one run.

Prints JSON lines ``{"bench": "segmentation_precision", "name", "value", "unit", ...}``:

- ``steps_per_s_float32`` and ``steps_per_s_bfloat16``: optimizer steps a second
  of ``python train.py algo=segmentation``'s step
  (:func:`mass_rl.perception.training.segmentation_step`: forward, cross-entropy
  and Dice loss, backward, AdamW) on the default config's network, batch and
  crop, at the config's thread count;
- ``bfloat16_over_float32``: their ratio. Above 1 only on CPUs with bfloat16
  units (AVX512-BF16, AMX); elsewhere bfloat16 is emulated;
- ``auto_precision``: what ``precision: auto`` picks here (value 1 for bfloat16,
  0 for float32; the ``precision`` field names it), with the CPU flags it read.

The batches are random inputs and labels (the time does not depend on the
images), the same for both precisions; each precision gets one untimed step,
then rounds alternate which precision goes first.

Usage::

    python benchmarks/segmentation_precision.py --quick   # 1 round of 3 steps each
    python benchmarks/segmentation_precision.py           # 3 rounds of 5 steps each
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import torch
from _cli import recorder, run_main  # benchmarks/ is the script's folder
from omegaconf import OmegaConf

from envs import CLASSES
from mass_rl.cpu import cpu_flags
from mass_rl.perception import SegmentationNet
from mass_rl.perception.training import resolve_precision, segmentation_step, training_layout

BENCH = "segmentation_precision"
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "algo" / "segmentation.yaml"
PRECISIONS = ("float32", "bfloat16")
INPUT_CHANNELS = 5  # RGB, depth, height: SegmentationNet.prepare


def _steps_per_s(net, optimizer, batch, *, precision: str, steps: int, dice: float) -> float:
    start = time.perf_counter()
    for _ in range(steps):
        segmentation_step(net, optimizer, *batch, precision=precision, dice_weight=dice)
    return steps / (time.perf_counter() - start)


def run(*, quick: bool, seed: int, width: int, height: int) -> list[dict]:
    """Time the training step in both precisions and return the JSON records.

    ``width`` and ``height`` are not used: the crop size is the config's.

    Examples:
        >>> records = run(quick=True, seed=0, width=224, height=224)  # doctest: +SKIP
        >>> [r["name"] for r in records][:2]  # doctest: +SKIP
        ['steps_per_s_float32', 'steps_per_s_bfloat16']
    """
    cfg = OmegaConf.to_container(OmegaConf.load(CONFIG))
    threads = int(cfg["threads"])
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    size, crop = int(cfg["batch_size"]), int(cfg["crop"])
    batch = (
        torch.rand(size, INPUT_CHANNELS, crop, crop),
        torch.randint(0, len(CLASSES), (size, crop, crop)),
    )
    nets = {
        p: SegmentationNet.from_options(cfg).train().to(memory_format=training_layout(p))
        for p in PRECISIONS
    }
    optimizers = {p: torch.optim.AdamW(nets[p].parameters(), lr=cfg["lr"]) for p in PRECISIONS}
    rounds, steps = (1, 3) if quick else (3, 5)
    dice = float(cfg["dice_weight"])
    rates: dict[str, list[float]] = {p: [] for p in PRECISIONS}
    for p in PRECISIONS:  # untimed: first-call allocations and kernel selection
        _steps_per_s(nets[p], optimizers[p], batch, precision=p, steps=1, dice=dice)
    for r in range(rounds):
        for p in PRECISIONS if r % 2 == 0 else PRECISIONS[::-1]:
            rates[p].append(
                _steps_per_s(nets[p], optimizers[p], batch, precision=p, steps=steps, dice=dice)
            )
    median = {p: statistics.median(v) for p, v in rates.items()}
    auto = resolve_precision("auto")
    common = {"threads": threads, "batch_size": size, "crop": crop, "rounds": rounds,
              "steps_per_round": steps, "quick": quick, "seed": seed}  # fmt: skip
    record = recorder(BENCH, common, digits=3)
    return [
        *(record(f"steps_per_s_{p}", median[p], "steps/s", per_round=rates[p]) for p in PRECISIONS),
        record("bfloat16_over_float32", median["bfloat16"] / median["float32"], "ratio"),
        record(
            "auto_precision",
            float(auto == "bfloat16"),
            "bfloat16",
            precision=auto,
            flags_read=sorted(cpu_flags() & {"avx512_bf16", "amx_bf16"}),
        ),
    ]


if __name__ == "__main__":
    run_main(
        run,
        description=__doc__.splitlines()[0],
        quick_help="one round of 3 steps per precision",
        seed_help="seed of the random weights and batch",
    )
