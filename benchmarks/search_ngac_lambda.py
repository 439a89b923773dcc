"""The search behind ``ngac-lambda``'s frozen defaults: grids of its settings on two envs, a
one-axis and an eight-axis one (Pendulum-v1 and arm-8: a grid of 20 cells, and one of 10⁸),
judged by training reward only.

Each grid point trains ``--seeds`` runs from seed ``--first-seed`` (100: apart from the seeds
0-4 that the benchmarks report) for ``--steps`` decision steps through ``rrcc sweep``
(:func:`~rrcc_torch.trainers.grid.run_grid`, resumable: finished runs are skipped), with every
other setting at ``ngac-lambda``'s defaults. A point's score on an env is its mean training
reward per step over the last fifth of the run (``end_of_training``; no evaluation episodes
are played); the points are ranked on each env. A point whose score is above the uniform
random policy's mean reward per step on both envs (``--floor-steps`` steps from the same seed)
comes before any that is not; among those, the lowest mean rank wins. Writes ``<out>/<env>/``
(the sweep's curves and ``summary.csv``) and ``<out>/search.csv`` (one row per point: its score
on each env, its ranks, the mean rank, whether it is above random on both).

The grids (``--grid``): ``entropy``, the first search (the target entropy, λ and the target's
annealing, 50,000 steps, one seed); then, each from the first's winner at the benchmarks'
length (100,000 steps, two seeds): ``centring`` (the step ``η`` of the average reward
subtracted from every reward), ``optimism`` (V's initial value in scaled reward units),
``floor`` (``axis_choices``, a floor under the target entropy), ``explore`` (``epsilon``,
uniformly random actions mixed into the samples), ``repeat`` (``uniform_on_repeat``, a
uniform action where the coded state repeats), ``patience`` (the uniform action only after
``k`` repeats in a row, ranked beside the explore grid's ``epsilon=0.02`` and the repeat
grid's ``uniform_on_repeat=True``, read from their folders) and ``stall`` (as ``patience``,
with the repeat judged on the observation itself, ``repeat_of="observation"``; ranked beside
the same two and the patience grid's winner); ``optimism-escape``, V's initial value again
from the stall grid's winner (the defaults), ranked beside that winner's own runs; ``hold``,
the Gibbs draws held for ``noise_hold`` steps in a row, from the defaults, ranked beside the
same runs.

Usage: ``python benchmarks/search_ngac_lambda.py [--grid entropy] [--steps 50000] [--seeds 1]
[--out results/learners/search]``; the later ones: ``--grid G --steps 100000 --seeds 2``
(written to ``results/learners/search-G``).
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

from _timing import write_rows  # benchmarks/_timing.py

ENVS = ["Pendulum-v1", "arm-8"]
GRIDS = {
    # the first search: the target entropy, its annealing and λ (50,000 steps, one seed)
    "entropy": {"target_entropy": [0.2, 0.3, 0.5], "lmbda": [0.7, 0.9],
                "entropy_anneal": [0, 10_000, 25_000]},
    # the second, at the benchmarks' length from the first's winner: reward centring, the
    # average reward's step η (0: none)
    "centring": {"average_reward_step": [0.0, 0.001, 0.01]},
    # the third, also from the first's winner: optimism, V's initial value in units of the
    # scaled reward (rewards are divided by their running std)
    "optimism": {"v_init": [0.0, 5.0, 20.0]},
    # the fourth, also from the first's winner: a floor under the target entropy, about k
    # likely values per action axis
    "floor": {"axis_choices": [1.0, 2.0, 3.0]},
    # the fifth, also from the first's winner: uniformly random actions mixed into the samples
    "explore": {"epsilon": [0.0, 0.02, 0.1]},
    # the sixth, from the first's winner with epsilon 0: a uniform action only where the
    # coded state repeats the last one's
    "repeat": {"uniform_on_repeat": [False, True]},
    # the seventh, as the sixth: the uniform action only after k repeats in a row
    "patience": {"uniform_on_repeat": [4, 16, 64]},
    # the eighth, as the sixth and seventh, with the repeat judged on the observation itself
    # (a step after which nothing moved) instead of its coding
    "stall": {"uniform_on_repeat": [1, 4]},
    # the ninth, from the stall grid's winner (the defaults): optimism again, now beside the
    # uniform action after a step that moved nothing
    "optimism-escape": {"v_init": [5.0, 20.0]},
    # the tenth, from the defaults: the Gibbs draws held for k steps in a row (temporally
    # correlated exploration), beside the defaults' own runs (k = 1)
    "hold": {"noise_hold": [4, 16, 64]},
}
# what each grid held fixed when it ran, so that a rerun reproduces it: epsilon 0 but in its
# own grid, no uniform action on repeats but in the grids of it, judged on the coding but in
# the last ones, and (all but the hold grid) no held draws
FIXED = {name: {"epsilon": 0.0, "uniform_on_repeat": 0} for name in GRIDS}
FIXED["explore"] = {"uniform_on_repeat": 0}
FIXED["repeat"] = {"epsilon": 0.0, "repeat_of": "coding"}
FIXED["patience"] = dict(FIXED["repeat"])
FIXED["stall"] = {"epsilon": 0.0, "repeat_of": "observation"}
FIXED["optimism-escape"] = {"epsilon": 0.0, "repeat_of": "observation", "uniform_on_repeat": 1}
FIXED["hold"] = dict(FIXED["optimism-escape"])
for name in GRIDS:  # every grid before the hold grid drew anew at every step
    if name != "hold":
        FIXED[name]["noise_hold"] = 1
# points of earlier grids (same seeds and steps) ranked beside a grid's own: the
# patience grid is judged against the defaults it would replace and the repeat it refines
RIVALS = {"patience": {"explore": ["epsilon=0.02"], "repeat": ["uniform_on_repeat=True"]}}
RIVALS["stall"] = {**RIVALS["patience"], "patience": ["uniform_on_repeat=64"]}
RIVALS["optimism-escape"] = {"stall": ["uniform_on_repeat=1"]}  # V starting at 0
RIVALS["hold"] = RIVALS["optimism-escape"]  # draws not held


def random_reward(env: str, seed: int, steps: int) -> float:
    """The uniform random policy's mean reward per step over ``steps`` steps of ``env``
    seeded ``seed`` (episodes restart as in training)."""
    from rrcc_torch.trainers import average_reward, get_task

    instance = get_task(env).env(seed)
    try:
        return average_reward(instance, None, steps=steps, seed=seed)
    finally:
        instance.close()


def _read_scores(summary: Path, steps: int, seeds: int) -> dict[str, list[float]]:
    """Each label's ``end_of_training`` scores in a sweep's ``summary.csv``; a rival's file
    must hold runs of the same length and seeds."""
    by_label: dict[str, list[float]] = {}
    with summary.open() as fh:
        for row in csv.DictReader(fh):
            if int(float(row["steps"])) != steps:
                raise ValueError(f"{summary} holds runs of {row['steps']} steps, not {steps}")
            by_label.setdefault(row["label"], []).append(float(row["end_of_training"]))
    short = [label for label, v in by_label.items() if len(v) < seeds]
    if short:
        raise ValueError(f"{summary}: fewer than {seeds} seeds for {short}")
    return by_label


def main() -> None:
    from rrcc_torch.trainers.grid import run_grid

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", choices=sorted(GRIDS), default="entropy")
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--window", type=int, default=5_000)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--first-seed", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--floor-steps", type=int, default=20_000,
                        help="steps of the uniform random policy measured on each env")
    parser.add_argument("--out", type=Path, default=None,
                        help="default: results/learners/search (the entropy grid), "
                             "results/learners/search-<grid> (another)")
    args = parser.parse_args()
    if args.out is None:
        args.out = Path("results/learners/search" if args.grid == "entropy"
                        else f"results/learners/search-{args.grid}")
    scores: dict[str, dict[str, float]] = {}
    for env in ENVS:
        summary = run_grid(GRIDS[args.grid], **FIXED[args.grid], seeds=args.seeds,
                           results=args.out / env,
                           first_seed=args.first_seed, workers=args.workers,
                           task=env, algo="ngac-lambda", steps=args.steps, window=args.window)
        by_label = _read_scores(summary, args.steps, args.seeds)
        for grid, labels in RIVALS.get(args.grid, {}).items():
            rival = _read_scores(args.out.parent / f"search-{grid}" / env / "summary.csv",
                                 args.steps, args.seeds)
            by_label.update({f"{label} ({grid})": rival[label] for label in labels})
        scores[env] = {label: statistics.fmean(v) for label, v in by_label.items()}
    floors = {env: random_reward(env, args.first_seed, args.floor_steps) for env in ENVS}
    labels = list(scores[ENVS[0]])
    ranks = {env: {label: 1 + sorted(scores[env].values(), reverse=True).index(score)
                   for label, score in scores[env].items()} for env in ENVS}
    rows = []
    for label in labels:
        row = {"label": label}
        for env in ENVS:
            row[f"{env} reward/step"] = round(scores[env][label], 4)
            row[f"{env} rank"] = ranks[env][label]
        row["mean rank"] = statistics.fmean(ranks[env][label] for env in ENVS)
        row["above random on both"] = all(scores[env][label] > floors[env] for env in ENVS)
        rows.append(row)
    # the issue this learner answers first: above the random policy on every env; then rank
    rows.sort(key=lambda r: (not r["above random on both"], r["mean rank"],
                             -r[f"{ENVS[0]} reward/step"]))
    path = args.out / "search.csv"
    write_rows(path, rows)
    print("uniform random policy, reward per step: "
          + ", ".join(f"{env} {floors[env]:.4f}" for env in ENVS))
    for row in rows:
        print(", ".join(f"{k} {v}" for k, v in row.items()))
    verdict = "" if rows[0]["above random on both"] else " (none is above random on both)"
    print(f"best: {rows[0]['label']}{verdict} (written to {path})")


if __name__ == "__main__":
    main()
