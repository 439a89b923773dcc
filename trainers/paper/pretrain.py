"""Export pretrained policies from finished sweep runs into the package.

For each task and algorithm, the sweep run (finished or not: its latest checkpoint) with the best
end-of-training reward (the average of its last 5 windows so far) is evaluated against a uniform
random policy on a fresh seed; if it beats both that random run and random's expected reward
(``RANDOM_REWARD``) by the margin of :func:`beats_random`, its policy (weights and config only:
no action log, no critic) is exported to ``trainers/pretrained/<task>-<algo>.pt``.
``manifest.json`` records where each shipped policy came from and how it evaluated, and why each
task without one has none.

    rrcc paper pretrain [--work results/work] [--eval-steps 1000]
        [--extra runs/long] [--tasks arm-8 ...]

``--extra`` adds the runs found in other folders (each a ``rrcc train --out`` folder), such as
runs extended past the sweep's length with ``rrcc train ... --steps N --resume``. ``--tasks``
re-exports only those tasks and keeps the other shipped policies and their manifest entries as
they are (``runs/`` is a scratch folder: the checkpoints behind them may be gone).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import torch

from rrcc_torch.trainers.checkpoint import load_checkpoint, save_checkpoint
from rrcc_torch.trainers.evaluate import (
    PRETRAINED_DIR,
    average_reward,
    load_policy,
    pretrained_manifest,
    task_of,
)
from rrcc_torch.trainers.online import ALGOS, read_curve
from rrcc_torch.trainers.paper.reproduce import FIGURES, LABELS, tail_mean

__all__ = ["EVAL_SEED", "RANDOM_REWARD", "TASKS", "beats_random", "export_best"]

EVAL_SEED = 2024  # a seed no training run used
TASKS = sorted(FIGURES.values())  # the tasks a policy is exported for, one per figure


# a uniform random policy's expected reward per decision step (docs/envs.md: the crawler's
# drift is exactly 0 by mirror symmetry; the arm reaches the goal on 0.9 % / 0.5 % of random
# steps). A 1000-step sample of it is noisy (about +-0.04 cm on the crawlers), so a policy must
# beat both the sample and this expectation to ship.
RANDOM_REWARD = {"arm-4": 0.009, "arm-8": 0.005}


def beats_random(task: str, trained: float, random: float) -> bool:
    """The shipping margin: crawler +0.1 cm per step over random (a random policy's 1000-step
    average stays within about 0.03 cm of 0); arm: twice random's reward and at least 0.01."""
    if task.startswith("crawler"):
        return trained > random + 0.1
    return trained > 2 * random and trained > 0.01


def _score(curve: Path) -> float | None:
    rows = read_curve(curve)
    return tail_mean(rows) if rows else None


def _extra_runs(extra: Sequence[Path]) -> list[tuple[Path, dict]]:
    """``(folder, checkpoint)`` of every run in the ``extra`` folders (any ``rrcc train --out``
    folders), each checkpoint read once."""
    return [(run, load_checkpoint(run / "checkpoint.pt")) for folder in extra
            for run in sorted(Path(folder).iterdir()) if (run / "checkpoint.pt").is_file()]


def _candidates(sweep: Path, task: str, algo: str, extra: list[tuple[Path, dict]]
                ) -> list[tuple[Path, dict]]:
    """``(folder, checkpoint)`` of the sweep's runs of ``algo`` for one figure, and of the extra
    runs trained on ``task`` with ``algo``."""
    runs = [(run, load_checkpoint(run / "checkpoint.pt", task=task, algo=algo))
            for label, (label_algo, _) in LABELS.items() if label_algo == algo
            for run in sorted(sweep.glob(f"{label}_seed*")) if (run / "checkpoint.pt").is_file()]
    return runs + [(run, payload) for run, payload in extra
                   if payload["config"]["task"] == task and payload["config"]["algo"] == algo]


def export_best(work: str | Path = "results/work", out: str | Path = PRETRAINED_DIR,
                eval_steps: int = 1000, min_steps: int = 1,
                extra: Sequence[str | Path] = (), tasks: Sequence[str] | None = None) -> dict:
    """Export the best run per (task, algorithm) among the sweep's and those in the ``extra``
    folders (longer runs, say); returns the manifest. With ``tasks``, only those tasks are
    exported; the policies and manifest entries of the others in ``out`` are kept."""
    work, out = Path(work), Path(out)
    unknown = sorted(set(tasks or ()) - set(TASKS))
    if unknown:
        raise ValueError(f"unknown task(s) {unknown}; pretrained tasks are {TASKS}")
    extra_runs = _extra_runs([Path(folder) for folder in extra])
    out.mkdir(parents=True, exist_ok=True)
    manifest: dict = {"not_shipped": {}}
    if tasks is not None:
        kept = pretrained_manifest(out)
        manifest["not_shipped"] = {name: why for name, why in kept.get("not_shipped", {}).items()
                                   if task_of(name) not in tasks}
        manifest |= {name: entry for name, entry in kept.items()
                     if name != "not_shipped" and task_of(name) not in tasks}
    for figure, task in FIGURES.items():
        if tasks is not None and task not in tasks:
            continue
        for algo in ALGOS:  # NGAC first: Q-learning ships only if it trained better
            best = None
            for run, payload in _candidates(work / figure, task, algo, extra_runs):
                if payload["step"] < min_steps:
                    continue
                score = _score(run / "curve.csv")
                if score is not None and (best is None or score > best[0]):
                    best = (score, run, payload)
            name = f"{task}-{algo}"
            target = out / f"{name}.pt"
            target.unlink(missing_ok=True)
            if best is None:
                manifest["not_shipped"][name] = "no run yet"
                continue
            score, run, payload = best
            ngac = manifest.get(f"{task}-ngac")
            if algo == "qlearning" and ngac is not None and score <= ngac["train_end_reward"]:
                manifest["not_shipped"][name] = (f"Q-learning trained worse than NGAC "
                                                 f"({score:.4f} vs {ngac['train_end_reward']:.4f})")
                continue
            save_checkpoint(target, {
                "config": payload["config"], "step": payload["step"],
                "loss": {k: v for k, v in payload["loss"].items()
                         if k.startswith("actor_network.")},
            })
            policy, task_obj = load_policy(target)
            policy.generator.manual_seed(EVAL_SEED)
            torch.manual_seed(EVAL_SEED)
            env = task_obj.env(EVAL_SEED)
            trained = average_reward(env, policy, eval_steps)
            env.close()
            env = task_obj.env(EVAL_SEED)
            random = average_reward(env, None, eval_steps)
            env.close()
            expected = RANDOM_REWARD.get(task, 0.0)
            if not (beats_random(task, trained, random) and beats_random(task, trained, expected)):
                target.unlink()
                manifest["not_shipped"][name] = (
                    f"best run ({run}, step {payload['step']}) evaluated {trained:.4f} against "
                    f"random {random:.4f} (expected {expected:.4f}): below the margin")
                print(f"{name}: not shipped ({manifest['not_shipped'][name]})")
                continue
            manifest[name] = {
                "source": str(run), "train_end_reward": score, "steps": payload["step"],
                "alpha_p": payload["config"]["alpha_p"], "eval_steps": eval_steps,
                "eval_seed": EVAL_SEED, "eval_reward": trained, "random_reward": random,
            }
            print(f"{name}: from {run} (end of training {score:.4f}); eval {trained:.4f} vs "
                  f"random {random:.4f}")
    # One order whatever was re-exported, so that a partial re-export diffs only its entries.
    names = [f"{task}-{algo}" for task in FIGURES.values() for algo in ALGOS]
    manifest = {"not_shipped": {name: manifest["not_shipped"][name] for name in names
                                if name in manifest["not_shipped"]},
                **{name: manifest[name] for name in names if name in manifest}}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest
