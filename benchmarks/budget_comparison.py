"""The equal-budget comparison: MaSS against the PPO baselines with the same simulator steps.

The MaSS side's budget is what its learned parts consumed: the shipped segmenter's
training images plus ``algo=bc``'s collection (``sim_steps_total`` of
``checkpoints/search_metrics.json``, 93,388 steps). Each baseline is trained with
``--multiple`` times that many steps (``python train.py algo=NAME budget.sim_steps=...``),
then every row is evaluated on the same first ``--episodes`` val episodes
(``python evaluate.py ...``), beside MaSS (``agent=mass perception=learned
search=learned``) and ``agent=random``. Every step is a subprocess that resumes: rerun
the command after a crash, or with ``--multiple 10`` on a bigger machine.

The report is ``experiment=sample_efficiency``'s analysis
(:mod:`mass_rl.experiments.sample_efficiency`) over these runs: one JSON line per side
(``{"bench": "budget_comparison", "side": ..., "sim_steps": ..., ...}``, with
``mass_passes_at_fraction``: the fraction of a baseline's steps at which the MaSS side
passes its final ``prop_fixed_strict``, at most) and
``--out``/``budget_comparison/budget_comparison.{md,csv,png}``: the table (simulator
steps, ``prop_fixed_strict``, ``success``, ``energy_prop``, mean ± 68% CI) and the figure
(val ``prop_fixed_strict`` against simulator steps). The MaSS side has two points: the
learned segmenter alone (frontier search, its training images) and the whole method.

Usage::

    python benchmarks/budget_comparison.py                # 1x the MaSS budget, 100 val episodes
    python benchmarks/budget_comparison.py --multiple 10  # PPO with 10x the budget
    python benchmarks/budget_comparison.py --methods ppo --report-only
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAME = "budget_comparison"
METRICS = ("prop_fixed_strict", "success", "energy_prop")
#: The baselines and how each is trained and evaluated (``{out}``: its training run).
PPO_EVAL = ["agent=ppo", "agent.checkpoint={out}/policy.pt", "env.width=64", "env.height=64"]
METHODS = {
    "ppo": {"train": ["algo=ppo"], "eval": PPO_EVAL},
    # The paper's "VRR + Map": the agent keeps the map as in training (its checkpoint says how).
    "ppo_map": {"train": ["algo=ppo", "env.map=true"], "eval": PPO_EVAL},
    "ppo_search": {
        "train": ["algo=ppo_search"],
        "eval": [
            "agent=mass",
            "perception=learned",
            "search=learned",
            "search.checkpoint={out}/search.pt",
        ],
    },
}
FIXED_ROWS = {
    "mass": ["agent=mass", "perception=learned", "search=learned"],
    # The MaSS side before behaviour cloning: the learned segmenter alone, frontier search.
    "segmenter": ["agent=mass", "perception=learned", "search=frontier"],
    "random": ["agent=random", "env.width=64", "env.height=64"],  # blind: any image size
}


def crossing_fraction(
    curve: list[tuple[float, float]], target: float, budget: float
) -> float | None:
    """The fraction of ``budget`` at which ``curve`` first passes ``target`` (``None``: never).

    ``curve`` is one side's measured ``(simulator steps, score)`` points; it passes
    ``target`` (the other side's final score) at its first point, in step order, whose
    score is above it. Between points nothing is measured, so the fraction is an upper
    bound: the side passes ``target`` with at most that share of ``budget`` (the other
    side's steps). MaSS has one point, its whole budget: the fraction is then its budget
    over the baseline's, if it passes at all.

    Examples:
        >>> crossing_fraction([(93388, 0.44)], 0.33, 93388)
        1.0
        >>> crossing_fraction([(10, 0.1), (20, 0.5), (40, 0.6)], 0.3, 80)
        0.25
        >>> crossing_fraction([(10, 0.1)], 0.3, 80) is None
        True
    """
    if budget <= 0:
        raise ValueError(f"budget must be a positive number of steps, got {budget!r}")
    for steps, score in sorted(curve):
        if score is not None and score > target:
            return steps / budget
    return None


def _run(args: list[str], log: Path) -> None:
    """Run ``python args...`` in the repository, output to ``log``; raise if it fails."""
    log.parent.mkdir(parents=True, exist_ok=True)
    print(f"budget_comparison: {' '.join(args)}  (log: {log})", file=sys.stderr, flush=True)
    with log.open("a") as handle:
        code = subprocess.call(
            [sys.executable, *args], cwd=ROOT, stdout=handle, stderr=subprocess.STDOUT
        )
    if code:
        raise SystemExit(f"budget_comparison: {args[0]} failed (exit {code}); see {log}")


def _evaluate(overrides: list[str], out: Path, episodes: int) -> None:
    """Evaluate a row on the first ``episodes`` val episodes (evaluate.py resumes a partial one)."""
    path = out / "summary.json"
    if path.is_file() and json.loads(path.read_text())["episodes"] >= episodes:
        return
    args = ["evaluate.py", *overrides, "split=val", f"episodes={episodes}", f"output_dir={out}"]
    _run(args, out.with_suffix(".log"))


def _train_and_evaluate(args: argparse.Namespace, methods: list[str], budget: int) -> dict:
    """Run whatever is missing; return the analysis options that name every run."""
    runs = ROOT / args.runs
    tag = f"x{args.multiple:g}"
    options = {
        "runs": str(runs),
        "multiple": args.multiple,
        "methods": methods,
        "mass_eval": str(Path(args.mass_eval) if args.mass_eval else runs / "eval_mass"),
        "segmenter_eval": str(
            Path(args.segmenter_eval) if args.segmenter_eval else runs / "eval_mass_frontier"
        ),
        "random_eval": str(runs / "eval_random"),
    }
    if args.report_only:
        return options
    _evaluate(FIXED_ROWS["mass"], Path(options["mass_eval"]), args.episodes)
    _evaluate(FIXED_ROWS["segmenter"], Path(options["segmenter_eval"]), args.episodes)
    for method in methods:
        out = runs / tag / method
        if not (out / "metrics.json").is_file():
            steps = int(round(budget * args.multiple))
            train = ["train.py", *METHODS[method]["train"], f"budget.sim_steps={steps}"]
            _run(
                [*train, "algo.val_episodes=10", f"output_dir={out}"], runs / f"{tag}_{method}.log"
            )
        overrides = [o.format(out=out) for o in METHODS[method]["eval"]]
        _evaluate(overrides, runs / tag / f"eval_{method}", args.episodes)
    _evaluate(FIXED_ROWS["random"], Path(options["random_eval"]), args.episodes)
    return options


def _report(args: argparse.Namespace, options: dict) -> None:
    """The table, plot and crossing fractions: ``experiment=sample_efficiency``'s analysis."""
    from mass_rl.experiments import Experiment, run_experiment

    # The analysis composes evaluate.py's config: a script at the repository root.
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    experiment = Experiment(
        NAME, [], ["val"], list(METRICS), title="The equal-budget comparison",
        analysis="sample_efficiency", options=options,
    )  # fmt: skip
    out = ROOT / args.out
    run_experiment(experiment, scale=str(args.episodes), results_dir=out, results_file=None)
    with open(out / NAME / f"{NAME}.csv", newline="") as handle:
        for row in csv.DictReader(handle):
            values = {key: _number(value) for key, value in row.items()}
            print(json.dumps({"bench": NAME, "multiple": args.multiple, **values}), flush=True)


def _number(text: str) -> str | float | None:
    """A CSV cell as JSON wants it: a number, ``None`` for an empty cell, or the text."""
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def main(argv: list[str] | None = None) -> None:
    """Parse the options, run what is missing, print and write the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--multiple", type=float, default=1.0, help="baseline budget / MaSS budget (default 1)"
    )
    parser.add_argument(
        "--episodes", type=int, default=100, help="val episodes per row (default 100)"
    )
    parser.add_argument(
        "--methods", default="ppo,ppo_map,ppo_search", help="baselines, comma-separated"
    )
    parser.add_argument(
        "--runs", default="outputs/comparison", help="training and evaluation outputs"
    )
    parser.add_argument(
        "--mass-eval", default=None, help="an existing evaluation of the MaSS row to reuse"
    )
    parser.add_argument(
        "--segmenter-eval",
        default=None,
        help="an existing evaluation of the segmenter-only row (frontier search) to reuse",
    )
    parser.add_argument("--out", default="docs/results", help="where the table and figure go")
    parser.add_argument(
        "--report-only", action="store_true", help="run nothing; report what exists"
    )
    args = parser.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    unknown = sorted(set(methods) - set(METHODS))
    if unknown or args.multiple <= 0 or args.episodes < 1:
        valid = ", ".join(METHODS)
        parser.error(f"unknown methods {unknown} (valid: {valid}) or a bad --multiple/--episodes")
    search_metrics = json.loads((ROOT / "checkpoints" / "search_metrics.json").read_text())
    options = _train_and_evaluate(args, methods, int(search_metrics["sim_steps_total"]))
    _report(args, options)


if __name__ == "__main__":
    main()
