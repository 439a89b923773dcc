"""The ``rrcc`` command: train, evaluate, render, reproduce.

    rrcc train [--task crawler-1] [--algo ngac] [--steps N] [--seed S] [--out DIR] [--resume]
    rrcc eval CHECKPOINT_OR_NAME [--steps 1000] [--seed S] [--greedy]
    rrcc render CHECKPOINT_OR_NAME --gif out.gif [--steps 40] [--seed S]
    rrcc reproduce FIGURE [--seeds 10] [--steps N] [--workers 2] [--results results]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from rrcc_torch._checks import MAX_SEED
from rrcc_torch.trainers.online import ALGOS, CHECKPOINT_EVERY, LOGGERS, UPDATES
from rrcc_torch.trainers.reproduce import WINDOW, describe_lengths
from rrcc_torch.trainers.tasks import TASKS

__all__ = ["main"]

DEFAULT_TASK, DEFAULT_STEPS = "crawler-1", 15_000  # bare `rrcc train`: about a minute


def _int_between(text: str, low: int, high: int | None, span: str) -> int:
    """An argparse int in ``[low, high]`` (``span``: the range as the message states it)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    if value < low or (high is not None and value > high):
        raise argparse.ArgumentTypeError(f"must be {span}, got {value}")
    return value


def _positive(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _int_between(text, 1, None, ">= 1")


def _seed(text: str) -> int:
    """argparse type: a seed, an integer in [0, 2**62]."""
    return _int_between(text, 0, MAX_SEED, "an int in [0, 2**62]")


def _positive_real(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid float value: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _not_a_folder_problem(path: Path) -> str | None:
    """Why no folder can be written at ``path``: it, or a folder above it, is a file."""
    for part in (path, *path.parents):
        if part.exists() and not part.is_dir():
            return f"{part} is a file, not a folder"
    return None


def _out_dir(text: str) -> Path:
    """argparse type: a folder to write a run into (new, or an existing folder; not a file)."""
    path = Path(text)
    problem = _not_a_folder_problem(path)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return path


def _gif_path(text: str) -> Path:
    """argparse type: a ``.gif`` file to write (checked before any frame is rendered)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a .gif file to write")
    if path.suffix.lower() != ".gif":
        raise argparse.ArgumentTypeError(f"must be a file name ending in .gif, got {text!r}")
    problem = _not_a_folder_problem(path.parent)
    if problem:
        raise argparse.ArgumentTypeError(f"cannot write {text!r}: {problem}")
    return path


def _whole_windows(text: str) -> int:
    """argparse type: decision steps of a sweep run, a positive multiple of the curve's window."""
    value = _positive(text)
    if value % WINDOW:
        raise argparse.ArgumentTypeError(
            f"must be a multiple of {WINDOW} (the curve's window: a run of {value} steps would "
            f"never finish its last window), got {value}")
    return value


FIGURE_CHOICES = ["fig2", "fig7", "fig8", "fig9", "fig10", "fig11", "fig12", "fig13", "fig14",
                  "curves"]
REACH_FIGURES = {"fig11": "arm-4", "fig12": "arm-8"}  # a learned reach of the shipped policy
SWEEP_OPTIONS = {"steps": None, "seeds": 10, "workers": 2}  # learning-curve figures only


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rrcc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    tr = sub.add_parser("train", help="train online and write a curve, a plot and a checkpoint")
    tr.add_argument("--task", choices=sorted(TASKS), default=DEFAULT_TASK)
    tr.add_argument("--algo", choices=ALGOS, default="ngac")
    tr.add_argument("--steps", type=_positive, default=None,
                    help=f"decision steps (default {DEFAULT_STEPS}; with --resume, the run's own)")
    tr.add_argument("--seed", type=_seed, default=0)
    tr.add_argument("--alpha-p", type=_positive_real, default=0.001,
                    help="the actor's step (NGAC)")
    tr.add_argument("--window", type=_positive, default=1000)
    tr.add_argument("--checkpoint-every", type=_positive, default=None,
                    help=f"steps between checkpoints (default {CHECKPOINT_EVERY}; with --resume, "
                         "the run's own)")
    tr.add_argument("--update", choices=UPDATES, default="step")
    tr.add_argument("--out", type=_out_dir, default=None,
                    help="a folder (default: runs/<task>-<algo>-s<seed>)")
    tr.add_argument("--resume", action="store_true", help="continue the run found in --out")
    tr.add_argument("--logger", choices=LOGGERS, default="csv")
    tr.add_argument("--no-progress", action="store_true")

    ev = sub.add_parser("eval", help="average reward of a trained policy against random")
    ev.add_argument("policy", help="a checkpoint file or a pretrained name")
    ev.add_argument("--steps", type=_positive, default=1000)
    ev.add_argument("--seed", type=_seed, default=12345,
                    help="seeds the env, the policy's own draws and the random baseline's, each "
                         "from its own stream (rrcc_torch.trainers.evaluate.eval_seed)")
    ev.add_argument("--greedy", action="store_true", help="coordinate-ascent maximiser of Θ")

    rd = sub.add_parser("render", help="render a rollout of a trained policy to a GIF")
    rd.add_argument("policy", help="a checkpoint file or a pretrained name")
    rd.add_argument("--gif", type=_gif_path, required=True, help="the .gif file to write")
    rd.add_argument("--steps", type=_positive, default=40)
    rd.add_argument("--seed", type=_seed, default=0,
                    help="seeds the env and the policy's own draws (as rrcc eval does)")

    rp = sub.add_parser("reproduce", help="run (or continue) one of the paper's experiments "
                        "('curves': all of Fig. 7-10, 13-14, interleaved seed by seed; fig11/12:"
                        " a reach of the shipped arm-4/arm-8 policy)")
    rp.add_argument("figure", choices=FIGURE_CHOICES)
    only = "; learning-curve figures only"  # default None: fig2/11/12 refuse an explicit value
    rp.add_argument("--seeds", type=_positive, default=None,
                    help=f"seeds 0..N-1 (default {SWEEP_OPTIONS['seeds']}{only})")
    rp.add_argument("--steps", type=_whole_windows, default=None,
                    help=f"decision steps per run, a multiple of {WINDOW} (default: the "
                    f"figure's, {describe_lengths(sep='')}{only})")
    rp.add_argument("--workers", type=_positive, default=None,
                    help=f"processes (default {SWEEP_OPTIONS['workers']}{only})")
    rp.add_argument("--results", type=Path, default=Path("results"))
    return parser


class UsageError(ValueError):
    """Bad input the command line could not catch (shown as ``rrcc CMD: error: ...``)."""


def _check_renders(task) -> None:
    if not task.renders:
        rendered = ", ".join(sorted(n for n, t in TASKS.items() if t.renders))
        raise UsageError(f"task {task.name!r} has no renderer; rrcc render draws the tasks "
                         f"{rendered}")


def _policy_and_task(name: str, render: bool = False):
    """The policy and task of a checkpoint file or a pretrained name (``render``: refuse, before
    loading it, a task whose env cannot render)."""
    from rrcc_torch.trainers.evaluate import (
        load_policy,
        load_pretrained,
        pretrained_names,
        task_of,
    )
    from rrcc_torch.trainers.tasks import get_task

    if Path(name).is_file():
        if render:
            from rrcc_torch.trainers.checkpoint import load_checkpoint

            _check_renders(get_task(load_checkpoint(name)["config"]["task"]))
        return load_policy(name)
    names = pretrained_names()
    task = task_of(name)
    if task not in TASKS:
        raise UsageError(f"{name!r} is neither a checkpoint file nor a pretrained name "
                         f"(shipped: {names})")
    if render:
        _check_renders(get_task(task))
    try:
        return load_pretrained(name), get_task(task)
    except ValueError as err:  # a known task without a shipped policy
        raise UsageError(str(err)) from None


def _train(args: argparse.Namespace) -> None:
    from rrcc_torch.trainers.online import has_tensorboard, train  # train: on one torch thread
    from rrcc_torch.trainers.plots import plot_curve

    if args.logger == "tensorboard" and not has_tensorboard():
        raise UsageError("--logger tensorboard needs the tensorboard package: "
                         "pip install tensorboard (or use --logger csv)")
    out = args.out or Path("runs") / f"{args.task}-{args.algo}-s{args.seed}"
    problem = _not_a_folder_problem(out)  # --out was checked by argparse, the default not yet
    if problem:
        raise UsageError(problem)
    saved = {}  # a resumed run keeps its length and checkpoint interval unless told otherwise
    if args.resume and (out / "checkpoint.pt").is_file():
        from rrcc_torch.trainers.checkpoint import load_checkpoint

        saved = load_checkpoint(out / "checkpoint.pt")["config"]
    if args.steps is None:
        args.steps = int(saved.get("steps", DEFAULT_STEPS))
    if args.checkpoint_every is None:
        args.checkpoint_every = int(saved.get("checkpoint_every", CHECKPOINT_EVERY))
    result = train(task=args.task, algo=args.algo, steps=args.steps, seed=args.seed,
                   alpha_p=args.alpha_p, window=args.window,
                   checkpoint_every=args.checkpoint_every, update=args.update, out=out,
                   resume=args.resume, logger=args.logger, progress=not args.no_progress)
    plot_curve(result.curve, out / "curve.png", title=f"{args.task} {args.algo} seed {args.seed}")
    if result.curve:
        outcome = f"last window average reward {result.curve[-1]['avg_reward']:.4f}"
    else:  # steps < window: the curve has no point yet
        outcome = f"no window of {args.window} steps finished (the curve is empty)"
    print(f"{args.task} {args.algo}: {args.steps} steps, {outcome}; "
          f"wrote {out}/curve.csv, curve.png, checkpoint.pt ({result.seconds:.0f} s)")


def _eval(args: argparse.Namespace) -> None:
    from rrcc_torch.trainers.evaluate import POLICY_STREAM, average_reward, eval_seed

    policy, task = _policy_and_task(args.policy)
    policy.generator.manual_seed(eval_seed(args.seed, POLICY_STREAM))  # not the checkpoint's
    env = task.env(args.seed)
    trained = average_reward(env, policy, args.steps, greedy=args.greedy)
    env.close()
    env = task.env(args.seed)
    random = average_reward(env, None, args.steps, seed=args.seed)
    env.close()
    print(f"{task.name}: average reward per step over {args.steps} steps: policy {trained:.4f}, "
          f"uniform random {random:.4f}")


def _render(args: argparse.Namespace) -> None:
    import torch
    from PIL import Image

    from rrcc_torch.trainers.evaluate import POLICY_STREAM, eval_seed

    policy, task = _policy_and_task(args.policy, render=True)
    policy.generator.manual_seed(eval_seed(args.seed, POLICY_STREAM))  # as rrcc eval does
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
    given = [f"--{key}" for key in SWEEP_OPTIONS if getattr(args, key) is not None]
    if given and (args.figure == "fig2" or args.figure in REACH_FIGURES):
        curves = [f for f in FIGURE_CHOICES if f != "fig2" and f not in REACH_FIGURES]
        raise UsageError(f"--steps, --seeds and --workers apply to the learning-curve figures "
                         f"only ({', '.join(curves)}); {args.figure} takes none of them (got "
                         f"{', '.join(given)})")
    for key, default in SWEEP_OPTIONS.items():
        if getattr(args, key) is None:
            setattr(args, key, default)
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
