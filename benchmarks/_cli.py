"""The command line every benchmark shares: ``--quick``, ``--seed``, ``--width``, ``--height``."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable

from mass_rl.cpu import cpu_description


def recorder(bench: str, common: dict, *, digits: int | None = None) -> Callable[..., dict]:
    """A ``record(name, value, unit, **extra)`` building one JSON line of docs/design.md's format.

    Every line also names the CPU (:func:`mass_rl.cpu.cpu_description`: model, torch's
    kernel level, AVX-512/AMX/bfloat16 flags).

    Args:
        bench: the benchmark's name (the ``bench`` field).
        common: fields every line of the run carries (resolution, threads, ...).
        digits: keyword-only; round ``value`` and an extra ``per_round`` list to
            this many digits (None: as given).
    """

    def record(name: str, value: float, unit: str, **extra) -> dict:
        if digits is not None:
            value = round(value, digits)
            if "per_round" in extra:
                extra["per_round"] = [round(v, digits) for v in extra["per_round"]]
        line = {"bench": bench, "name": name, "value": value, "unit": unit, **extra, **common}
        return {**line, **cpu_description()}  # figures of different hosts are never mixed up

    return record


def run_main(
    run: Callable[..., list[dict]],
    *,
    description: str,
    quick_help: str,
    seed_help: str,
    argv: list[str] | None = None,
) -> None:
    """Parse the shared options, call ``run`` with them and print its records as JSON lines.

    Args:
        run: the benchmark's ``run(*, quick, seed, width, height) -> records``.
        description: keyword-only; the ``--help`` description.
        quick_help: keyword-only; what ``--quick`` does.
        seed_help: keyword-only; what ``--seed`` seeds.
        argv: keyword-only; the arguments (``sys.argv[1:]`` when ``None``).
    """
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--quick", action="store_true", help=quick_help)
    parser.add_argument("--seed", type=int, default=0, help=seed_help)
    parser.add_argument("--width", type=int, default=224, help="image width (default 224)")
    parser.add_argument("--height", type=int, default=224, help="image height (default 224)")
    args = parser.parse_args(argv)
    for record in run(quick=args.quick, seed=args.seed, width=args.width, height=args.height):
        print(json.dumps(record), flush=True)
