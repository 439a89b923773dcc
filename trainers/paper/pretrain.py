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
    rrcc paper pretrain --run runs/pendulum    # one finished run of any task or algo

``--run`` exports that one ``rrcc train --out`` folder as ``<task>-<algo>.pt`` (a gymnasium
env's policy, or ``ngac-lambda``'s on a paper task) if it beats random as above (off the
paper's tasks: by a tenth of random's reward per step), and keeps every other entry.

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
from rrcc_torch.trainers.online import read_curve
from rrcc_torch.trainers.paper.reproduce import FIGURES, LABELS, tail_mean

__all__ = ["EVAL_SEED", "PAPER_ALGOS", "RANDOM_REWARD", "TASKS", "beats_random", "export_best",
           "export_run"]

EVAL_SEED = 2024  # a seed no training run used
TASKS = sorted(FIGURES.values())  # the tasks a policy is exported for, one per figure
PAPER_ALGOS = ("ngac", "qlearning")  # the sweep's learners (NGAC first)


# a uniform random policy's expected reward per decision step (docs/envs.md: the crawler's
# drift is exactly 0 by mirror symmetry; the arm reaches the goal on 0.9 % / 0.5 % of random
# steps). A 1000-step sample of it is noisy (about +-0.04 cm on the crawlers), so a policy must
# beat both the sample and this expectation to ship.
RANDOM_REWARD = {"arm-4": 0.009, "arm-8": 0.005}


def beats_random(task: str, trained: float, random: float) -> bool:
    """The shipping margin: crawler +0.1 cm per step over random (a random policy's 1000-step
    average stays within about 0.03 cm of 0); arm: twice random's reward and at least 0.01;
    any other task: a tenth of random's reward per step (its size) above it."""
    if task.startswith("crawler"):
        return trained > random + 0.1
    if task.startswith("arm"):
        return trained > 2 * random and trained > 0.01
    return trained > random + 0.1 * abs(random)  # any other task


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
        for algo in PAPER_ALGOS:  # NGAC first: Q-learning ships only if it trained better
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
            trained, random = _save_and_evaluate(target, payload, eval_steps)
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
    others = {name: entry for name, entry in pretrained_manifest(out).items()
              if name != "not_shipped" and task_of(name) not in TASKS}  # export_run's
    return _write_manifest(out, manifest | others)


def _save_and_evaluate(target: Path, payload: dict, eval_steps: int) -> tuple[float, float]:
    """Write the policy of a checkpoint ``payload`` to ``target`` (weights and config only)
    and evaluate it and a uniform random policy on ``EVAL_SEED``: their average rewards."""
    save_checkpoint(target, {
        "config": payload["config"], "step": payload["step"],
        "loss": {k: v for k, v in payload["loss"].items() if k.startswith("actor_network.")},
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
    return trained, random


def _write_manifest(out: Path, manifest: dict) -> dict:
    """Write ``manifest.json`` in one order whatever was re-exported (the paper's tasks and
    learners first, then the other entries by name), so that a re-export diffs only its
    entries; returns it."""
    names = [f"{task}-{algo}" for task in FIGURES.values() for algo in PAPER_ALGOS]
    rest = sorted(name for name in manifest if name not in names and name != "not_shipped")
    shipped = manifest.get("not_shipped", {})
    manifest = {"not_shipped": {name: shipped[name] for name in [*names, *sorted(shipped)]
                                if name in shipped},
                **{name: manifest[name] for name in [*names, *rest] if name in manifest}}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def export_run(run: str | Path, out: str | Path = PRETRAINED_DIR, eval_steps: int = 1000
               ) -> dict:
    """Export one finished ``rrcc train --out`` run as ``<out>/<task>-<algo>.pt`` if it beats
    random (:func:`beats_random`) and, where ``out`` already ships a policy of that name, its
    recorded evaluation; every other shipped policy and manifest entry is kept.

    Args:
        run: the run's folder (it holds ``checkpoint.pt`` and ``curve.csv``).
        out: the pretrained folder. Defaults to ``PRETRAINED_DIR``, the package's.
        eval_steps: decision steps of the evaluation against random. Defaults to ``1000``.

    Returns:
        The manifest written.

    Raises:
        ValueError: the run does not beat random, or the policy shipped under its name
            evaluated at least as well (nothing is written either way), or its folder holds
            no curve.
        CheckpointError: its checkpoint is missing or damaged.
    """
    run, out = Path(run), Path(out)
    payload = load_checkpoint(run / "checkpoint.pt")
    score = _score(run / "curve.csv")
    if score is None:
        raise ValueError(f"{run} holds no curve.csv: not a finished rrcc train folder")
    config = payload["config"]
    name = f"{config['task']}-{config['algo']}"
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{name}.pt"
    scratch = out / f".{name}.pt.new"
    trained, random = _save_and_evaluate(scratch, payload, eval_steps)
    manifest = pretrained_manifest(out)
    shipped = manifest.get(name, {}).get("eval_reward") if target.is_file() else None
    refusal = None
    if not beats_random(config["task"], trained, random):
        refusal = (f"{run} (step {payload['step']}) evaluated {trained:.4f} against random "
                   f"{random:.4f}: below the shipping margin, nothing exported")
    elif shipped is not None and shipped >= trained:
        refusal = (f"{run} (step {payload['step']}) evaluated {trained:.4f}, the shipped {target} "
                   f"{shipped:.4f}: the shipped policy is kept, nothing exported (delete it "
                   "first to replace it)")
    if refusal is not None:
        scratch.unlink()
        if created:  # nothing written: not even the folder
            out.rmdir()
        raise ValueError(refusal)
    scratch.replace(target)
    manifest.get("not_shipped", {}).pop(name, None)
    manifest[name] = {
        "source": str(run), "train_end_reward": score, "steps": payload["step"],
        "algo": config["algo"], "eval_steps": eval_steps, "eval_seed": EVAL_SEED,
        "eval_reward": trained, "random_reward": random,
    }
    print(f"{name}: from {run} (end of training {score:.4f}); eval {trained:.4f} vs random "
          f"{random:.4f}")
    return _write_manifest(out, manifest)
