"""The ``rrcc`` command: train, evaluate, render, reproduce.

    rrcc train [--task crawler-1] [--algo ngac] [--steps N] [--seed S] [--out DIR] [--resume]
    rrcc eval CHECKPOINT_OR_NAME [--steps 1000] [--seed S] [--greedy]
    rrcc render CHECKPOINT_OR_NAME --gif out.gif [--steps 40]
    rrcc reproduce FIGURE [--seeds 10] [--steps N] [--workers 2]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rrcc_torch.trainers.online import ALGOS, LOGGERS, UPDATES
from rrcc_torch.trainers.tasks import TASKS

__all__ = ["main"]

DEFAULT_TASK, DEFAULT_STEPS = "crawler-1", 15_000  # bare `rrcc train`: about a minute


def _positive(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


FIGURE_CHOICES = ["fig2", "fig7", "fig8", "fig9", "fig10", "fig11", "fig12", "fig13", "fig14",
                  "curves"]
REACH_FIGURES = {"fig11": "arm-4", "fig12": "arm-8"}  # a learned reach of the shipped policy


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rrcc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    tr = sub.add_parser("train", help="train online and write a curve, a plot and a checkpoint")
    tr.add_argument("--task", choices=sorted(TASKS), default=DEFAULT_TASK)
    tr.add_argument("--algo", choices=ALGOS, default="ngac")
    tr.add_argument("--steps", type=_positive, default=None,
                    help=f"decision steps (default {DEFAULT_STEPS}; with --resume, the run's own)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--alpha-p", type=float, default=0.001, help="the actor's step (NGAC)")
    tr.add_argument("--window", type=_positive, default=1000)
    tr.add_argument("--checkpoint-every", type=_positive, default=10_000)
    tr.add_argument("--update", choices=UPDATES, default="step")
    tr.add_argument("--out", type=Path, default=None, help="default: runs/<task>-<algo>-s<seed>")
    tr.add_argument("--resume", action="store_true", help="continue the run found in --out")
    tr.add_argument("--logger", choices=LOGGERS, default="csv")
    tr.add_argument("--no-progress", action="store_true")

    ev = sub.add_parser("eval", help="average reward of a trained policy against random")
    ev.add_argument("policy", help="a checkpoint file or a pretrained name")
    ev.add_argument("--steps", type=_positive, default=1000)
    ev.add_argument("--seed", type=int, default=12345)
    ev.add_argument("--greedy", action="store_true", help="coordinate-ascent maximiser of Θ")

    rd = sub.add_parser("render", help="render a rollout of a trained policy to a GIF")
    rd.add_argument("policy", help="a checkpoint file or a pretrained name")
    rd.add_argument("--gif", type=Path, required=True)
    rd.add_argument("--steps", type=_positive, default=40)
    rd.add_argument("--seed", type=int, default=0)

    rp = sub.add_parser("reproduce", help="run (or continue) one of the paper's experiments "
                        "('curves': all of Fig. 7-10, 13-14, interleaved seed by seed; fig11/12:"
                        " a reach of the shipped arm-4/arm-8 policy)")
    rp.add_argument("figure", choices=FIGURE_CHOICES)
    rp.add_argument("--seeds", type=_positive, default=10)
    rp.add_argument("--steps", type=_positive, default=None, help="decision steps per run")
    rp.add_argument("--workers", type=_positive, default=2)
    rp.add_argument("--results", type=Path, default=Path("results"))
    return parser


class UsageError(ValueError):
    """Bad input the command line could not catch (shown as ``rrcc CMD: error: ...``)."""


def _policy_and_task(name: str):
    from rrcc_torch.trainers.evaluate import (
        load_policy,
        load_pretrained,
        pretrained_names,
        task_of,
    )
    from rrcc_torch.trainers.tasks import get_task

    if Path(name).is_file():
        return load_policy(name)
    names = pretrained_names()
    task = task_of(name)
    if task not in TASKS:
        raise UsageError(f"{name!r} is neither a checkpoint file nor a pretrained name "
                         f"(shipped: {names})")
    try:
        return load_pretrained(name), get_task(task)
    except ValueError as err:  # a known task without a shipped policy
        raise UsageError(str(err)) from None


def _train(args: argparse.Namespace) -> None:
    from rrcc_torch.trainers.online import train  # runs on one torch thread itself
    from rrcc_torch.trainers.plots import plot_curve

    out = args.out or Path("runs") / f"{args.task}-{args.algo}-s{args.seed}"
    if args.steps is None:  # a resumed run keeps its length unless --steps says otherwise
        args.steps = DEFAULT_STEPS
        if args.resume and (out / "checkpoint.pt").is_file():
            from rrcc_torch.trainers.checkpoint import load_checkpoint

            args.steps = int(load_checkpoint(out / "checkpoint.pt")["config"]["steps"])
    result = train(task=args.task, algo=args.algo, steps=args.steps, seed=args.seed,
                   alpha_p=args.alpha_p, window=args.window,
                   checkpoint_every=args.checkpoint_every, update=args.update, out=out,
                   resume=args.resume, logger=args.logger, progress=not args.no_progress)
    plot_curve(result.curve, out / "curve.png", title=f"{args.task} {args.algo} seed {args.seed}")
    last = result.curve[-1]["avg_reward"] if result.curve else float("nan")
    print(f"{args.task} {args.algo}: {args.steps} steps, last window average reward {last:.4f}; "
          f"wrote {out}/curve.csv, curve.png, checkpoint.pt ({result.seconds:.0f} s)")


def _eval(args: argparse.Namespace) -> None:
    from rrcc_torch.trainers.evaluate import average_reward

    policy, task = _policy_and_task(args.policy)
    env = task.env(args.seed)
    trained = average_reward(env, policy, args.steps, greedy=args.greedy)
    env.close()
    env = task.env(args.seed)
    random = average_reward(env, None, args.steps)
    env.close()
    print(f"{task.name}: average reward per step over {args.steps} steps: policy {trained:.4f}, "
          f"uniform random {random:.4f}")


def _render(args: argparse.Namespace) -> None:
    import torch
    from PIL import Image

    policy, task = _policy_and_task(args.policy)
    env = task.env(args.seed)
    frames = [env.render()]
    td = env.reset()
    with torch.no_grad():
        for _ in range(args.steps):
            td = policy(td)
            _, td = env.step_and_maybe_reset(td)
            frames.append(env.render())
    env.close()
    images = [Image.fromarray(f) for f in frames]
    args.gif.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(args.gif, save_all=True, append_images=images[1:], duration=120, loop=0)
    print(f"wrote {args.gif} ({len(images)} frames)")


def _reproduce(args: argparse.Namespace) -> None:
    if args.figure == "fig2":
        from rrcc_torch.trainers.fig2 import run_fig2

        run_fig2(out_dir=str(args.results))
        return
    if args.figure in REACH_FIGURES:
        from rrcc_torch.trainers.reach_picture import reach_picture

        path, steps = reach_picture(REACH_FIGURES[args.figure],
                                    args.results / f"{args.figure}.png")
        outcome = f"goal reached in {steps} decisions" if steps >= 0 else "no reach"
        print(f"wrote {path} ({outcome})")
        return
    from rrcc_torch.trainers.reproduce import FIGURES, run_sweep

    figures = list(FIGURES) if args.figure == "curves" else args.figure  # curves: Fig. 7-14
    run_sweep(figures, seeds=args.seeds, steps=args.steps, workers=args.workers,
              results=args.results)


def main(argv: list[str] | None = None) -> None:
    parser = _parser()
    args = parser.parse_args(argv)
    run = {"train": _train, "eval": _eval, "render": _render, "reproduce": _reproduce}
    from rrcc_torch.trainers.checkpoint import CheckpointError
    from rrcc_torch.trainers.online import ResumeError

    try:
        run[args.command](args)
    except (UsageError, CheckpointError, ResumeError) as err:  # bad input past argparse
        parser.exit(2, f"rrcc {args.command}: error: {err}\n")


if __name__ == "__main__":
    main(sys.argv[1:])
