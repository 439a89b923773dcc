"""Export pretrained policies from finished sweep runs into the package.

For each task and algorithm, the finished run with the best end-of-training reward (the average
of its last 5 windows) is exported: the policy's weights and config only (no action log, no
critic), to ``trainers/pretrained/<task>-<algo>.pt``; ``manifest.json`` records where each came
from and how it evaluates against a uniform random policy on a fresh seed.

    python -m rrcc_torch.trainers.pretrain [--work runs/reproduce] [--eval-steps 1000]
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

import torch

from rrcc_torch.trainers.checkpoint import load_checkpoint, save_checkpoint
from rrcc_torch.trainers.evaluate import PRETRAINED_DIR, average_reward, load_policy
from rrcc_torch.trainers.reproduce import FIGURES, LABELS, TAIL

__all__ = ["EVAL_SEED", "export_best"]

EVAL_SEED = 2024  # a seed no training run used


def _score(curve: Path) -> float | None:
    rows = list(csv.DictReader(curve.open()))
    if not rows:
        return None
    return statistics.fmean(float(r["avg_reward"]) for r in rows[-TAIL:])


def export_best(work: str | Path = "runs/reproduce", out: str | Path = PRETRAINED_DIR,
                eval_steps: int = 1000, min_steps: int = 1) -> dict:
    """Export the best finished run per (task, algorithm); returns the manifest."""
    work, out = Path(work), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = {}
    for figure, task in FIGURES.items():
        for algo in ("ngac", "qlearning"):
            best = None
            for label, (label_algo, _) in LABELS.items():
                if label_algo != algo:
                    continue
                for run in sorted((work / figure).glob(f"{label}_seed*")):
                    ckpt = run / "checkpoint.pt"
                    if not ckpt.is_file():
                        continue
                    payload = load_checkpoint(ckpt, task=task, algo=algo)
                    if payload["step"] < max(min_steps, payload["config"]["steps"]):
                        continue  # unfinished
                    score = _score(run / "curve.csv")
                    if score is not None and (best is None or score > best[0]):
                        best = (score, run, payload)
            if best is None:
                continue
            score, run, payload = best
            ngac = manifest.get(f"{task}-ngac")
            if algo == "qlearning" and ngac is not None and score <= ngac["train_end_reward"]:
                print(f"{task}: Q-learning ({score:.4f}) does not beat NGAC; not shipped")
                (out / f"{task}-{algo}.pt").unlink(missing_ok=True)
                continue
            name = f"{task}-{algo}"
            target = out / f"{name}.pt"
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
            manifest[name] = {
                "source": str(run), "train_end_reward": score, "steps": payload["step"],
                "alpha_p": payload["config"]["alpha_p"], "eval_steps": eval_steps,
                "eval_seed": EVAL_SEED, "eval_reward": trained, "random_reward": random,
            }
            print(f"{name}: from {run} (end of training {score:.4f}); eval {trained:.4f} vs "
                  f"random {random:.4f}")
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("runs/reproduce"))
    parser.add_argument("--eval-steps", type=int, default=1000)
    args = parser.parse_args(argv)
    export_best(args.work, eval_steps=args.eval_steps)


if __name__ == "__main__":
    main()
