"""The ``rrcc`` command: train, evaluate, render, reproduce, sweep.

    rrcc train [--task crawler-1] [--algo ngac] [--steps N] [--seed S] [--out DIR]
               [--resume | --force]
    rrcc eval CHECKPOINT_OR_NAME [--steps 1000] [--seed S] [--greedy]
    rrcc render CHECKPOINT_OR_NAME --gif out.gif [--steps 40] [--seed S]
    rrcc reproduce FIGURE [--seeds 10] [--steps N] [--workers 2] [--results runs/reproduce]
                   [--backend local|ray] [--address ADDR] [--storage PATH_OR_URI]
    rrcc sweep [--task T | --env ID] [settings] --grid SETTING=V1,V2 [--seeds 3]
               [--backend local|ray] [...]
    rrcc paper report|longer|pretrain [...]

Only the standard library and the project's torch-free modules load at start, so ``--help``
answers at once; each command imports torch and TorchRL when it runs.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path

from rrcc_torch.checks import MAX_SEED
from rrcc_torch.trainers.config import ALGOS, DEFAULTS, HELP, LOGGERS, UPDATES
from rrcc_torch.trainers.paper.figures import (
    CURVE_FIGURES,
    FIGURE_CHOICES,
    FIGURES,
    REACH_FIGURES,
    WINDOW,
    describe_lengths,
)
from rrcc_torch.trainers.tasks import TASKS

__all__ = ["main"]

SCRATCH = Path("runs") / "reproduce"  # rrcc reproduce's default results folder (not results/)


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


def _count(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _int_between(text, 0, None, ">= 0")


def _seed(text: str) -> int:
    """argparse type: a seed, an integer in [0, 2**62]."""
    return _int_between(text, 0, MAX_SEED, "an int in [0, 2**62]")


def _real(text: str, ok: Callable[[float], bool], span: str) -> float:
    """An argparse float that is finite and ``ok`` (``span``: the range as the message states
    it)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid float value: {text!r}") from None
    if not (math.isfinite(value) and ok(value)):
        raise argparse.ArgumentTypeError(f"must be {span}, got {text}")
    return value


def _positive_real(text: str) -> float:
    """argparse type: a finite number > 0."""
    return _real(text, lambda value: value > 0, "a finite number > 0")


def _nonnegative(text: str) -> float:
    """argparse type: a finite number >= 0."""
    return _real(text, lambda value: value >= 0, "a finite number >= 0")


def _at_least_one(text: str) -> float:
    """argparse type: a finite number >= 1."""
    return _real(text, lambda v: v >= 1.0, "a number >= 1")


def _flag(text: str) -> bool:
    """argparse type: 1/0 (or true/false, yes/no, on/off)."""
    value = text.strip().lower()
    if value in ("1", "true", "yes", "on"):
        return True
    if value in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"must be 1 or 0, got {text!r}")


def _finite(text: str) -> float:
    """argparse type: a finite number."""
    return _real(text, lambda value: True, "a finite number")


def _not_a_folder_problem(path: Path) -> str | None:
    """Why no folder can be written at ``path``: it, or a folder above it, is a file."""
    for part in (path, *path.parents):
        if part.exists() and not part.is_dir():
            return f"{part} is a file, not a folder"
    return None


def _unit_interval(text: str) -> float:
    """argparse type: a number in [0, 1]."""
    value = _finite(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {text}")
    return value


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


def _cells(text: str) -> int | tuple[int, ...]:
    """argparse type: grid cells, one int >= 1 or one per axis comma-separated (``10,20``)."""
    if "," not in text:
        return _positive(text)
    return tuple(_positive(part.strip()) for part in text.split(","))


def _whole_windows(text: str) -> int:
    """argparse type: decision steps of a sweep run, a positive multiple of the curve's window."""
    value = _positive(text)
    if value % WINDOW:
        raise argparse.ArgumentTypeError(
            f"must be a multiple of {WINDOW} (the curve's window: a run of {value} steps would "
            f"never finish its last window), got {value}")
    return value


SWEEP_OPTIONS = {"steps": None, "seeds": 10, "workers": 2, "backend": "local",
                 "address": None, "work": None}  # learning-curve figures only
SETTING_TYPES = {"steps": _positive, "seed": _seed, "alpha_p": _positive_real,
                 "window": _positive, "checkpoint_every": _positive, "cells": _cells,
                 "n_state_features": _positive, "n_action_features": _positive,
                 "sweeps": _positive, "warmup_steps": _positive, "num_envs": _positive,
                 "gamma": _unit_interval, "alpha": _positive_real, "v_init": _finite,
                 "temperature": _positive_real, "lmbda": _unit_interval,
                 "state_activation": _positive_real, "target_entropy": _unit_interval,
                 "normalize_reward": _flag, "trace_cutoff": _unit_interval,
                 "true_online": _flag, "average_reward_step": _unit_interval,
                 "entropy_anneal": _nonnegative, "axis_choices": _at_least_one,
                 "epsilon": _unit_interval, "uniform_on_repeat": _count,
                 "noise_hold": _positive}
SETTING_CHOICES = {"algo": list(ALGOS), "update": list(UPDATES),
                   "trace": ["replacing", "accumulating"], "edges": ["inside", "even"],
                   "repeat_of": ["coding", "observation"]}


def _add_settings(parser: argparse.ArgumentParser, otherwise: str,
                  skip: tuple[str, ...] = (), helps: dict[str, str] | None = None) -> None:
    """One option per TrainConfig field (but ``skip``), each defaulting to None (``otherwise``:
    what a left-out one takes, besides its default; ``helps``: a command's own help of a
    field)."""
    for field, default in DEFAULTS.items():
        if field in skip:
            continue
        shown = f"{default:,}" if isinstance(default, int) else default
        flags = [f"--{field.replace('_', '-')}", *(["--env"] if field == "task" else [])]
        said = "" if default is None else f"default: {shown}; "
        parser.add_argument(*flags, dest=field, type=SETTING_TYPES.get(field),
                            choices=SETTING_CHOICES.get(field), default=None,
                            help=f"{(helps or {}).get(field, HELP[field])} ({said}{otherwise})")


def _storage(text: str) -> str | Path:
    """argparse type: a sweep's storage, a ``pyarrow.fs`` URI (``s3://...``) or a folder."""
    return text if "://" in text else _out_dir(text)


def _grid_entry(text: str) -> tuple[str, list]:
    """argparse type: ``KEY=V1,V2,...`` of a TrainConfig field, each value of its type."""
    key, sep, values = text.partition("=")
    field = key.strip().replace("-", "_")
    if not sep or not values:
        raise argparse.ArgumentTypeError(f"must be SETTING=V1,V2,... , got {text!r}")
    if field not in DEFAULTS or field == "seed":
        raise argparse.ArgumentTypeError(
            f"{key!r} is not a setting a grid can vary (the seeds are --seeds); choose from "
            f"{', '.join(f for f in DEFAULTS if f != 'seed')}")
    cast = SETTING_TYPES.get(field, str)
    choices = SETTING_CHOICES.get(field)
    parsed = [cast(value.strip()) for value in values.split(",")]
    bad = [value for value in parsed if choices and value not in choices]
    if bad:
        raise argparse.ArgumentTypeError(f"{field} takes one of {choices}, got {bad}")
    return field, parsed


def _add_backend(parser: argparse.ArgumentParser, storage_default: str, only: str = "") -> None:
    """A sweep's --storage (alias --work), --backend and --address."""
    parser.add_argument("--storage", "--work", dest="work", type=_storage, default=None,
                        metavar="PATH_OR_URI",
                        help="the runs' checkpoints: a folder (on a cluster, one every node "
                        "mounts at the same path) or a pyarrow.fs URI such as s3://bucket/sweep "
                        f"(default: {storage_default})")
    parser.add_argument("--backend", choices=["local", "ray"], default=None,
                        help="local: a process pool here; ray: one Ray task per run, retried "
                        f"from its last checkpoint if its node is lost (default: local{only})")
    parser.add_argument("--address", default=None,
                        help="with --backend ray: the Ray cluster to join (auto, "
                        f"ray://host:10001, host:6379; default: a local Ray instance{only})")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rrcc", description=__doc__.splitlines()[0],
                                     allow_abbrev=False)
    sub = parser.add_subparsers(dest="command", required=True)

    tr = sub.add_parser("train", help="train online and write a curve, a plot and a checkpoint",
                        description="Train online, one update per decision step. Without "
                        "--resume, every setting left out takes its default; with --resume, "
                        "the checkpoint's.")
    _add_settings(tr, "with --resume, the run's own")
    tr.add_argument("--out", type=_out_dir, default=None,
                    help="the run's folder (default: runs/<task>-<algo>-s<seed>)")
    again = tr.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue the run in --out from its checkpoint")
    again.add_argument("--force", action="store_true",
                       help="replace the run in --out (its checkpoint, curve, plot and logs)")
    tr.add_argument("--logger", choices=LOGGERS, default="csv",
                    help="where each window's scalars go, under <out>/logs (default: csv)")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")

    ev = sub.add_parser("eval", help="average reward of a trained policy against random")
    ev.add_argument("policy", help="a checkpoint file, a run's folder (its checkpoint.pt) or a "
                    "pretrained name")
    ev.add_argument("--steps", type=_positive, default=1000,
                    help="decision steps to average over (default: 1,000)")
    ev.add_argument("--seed", type=_seed, default=12345,
                    help="seeds the env, the policy's own draws and the random baseline's, each "
                         "from its own stream (rrcc_torch.trainers.evaluate.eval_seed; "
                         "default: 12345)")
    ev.add_argument("--greedy", action="store_true",
                    help="act by the coordinate-ascent maximiser of Θ instead of sampling")

    rd = sub.add_parser("render", help="render a rollout of a trained policy to a GIF")
    rd.add_argument("policy", help="a checkpoint file, a run's folder (its checkpoint.pt) or a "
                    "pretrained name")
    rd.add_argument("--gif", type=_gif_path, required=True, help="the .gif file to write")
    rd.add_argument("--steps", type=_positive, default=40,
                    help="decision steps to render, one frame each (default: 40)")
    rd.add_argument("--seed", type=_seed, default=0,
                    help="seeds the env and the policy's own draws, as rrcc eval does "
                         "(default: 0)")

    rp = sub.add_parser("reproduce", help="run (or continue) one of the paper's experiments "
                        "('curves': all of Fig. 7-10, 13-14, interleaved seed by seed; fig11/12:"
                        " a reach of the shipped arm-4/arm-8 policy)",
                        description="Run or continue one of the paper's experiments. A run "
                        "counts as done when its curve in the results folder has the requested "
                        "length; finished runs are never retrained or overwritten.")
    rp.add_argument("figure", choices=FIGURE_CHOICES)
    only = "; learning-curve figures only"  # default None: fig2/11/12 refuse an explicit value
    rp.add_argument("--seeds", type=_positive, default=None,
                    help=f"runs seeds 0..N-1 of each learner (default: "
                    f"{SWEEP_OPTIONS['seeds']}{only})")
    rp.add_argument("--steps", type=_whole_windows, default=None,
                    help=f"decision steps per run, a multiple of {WINDOW} (default: the "
                    f"figure's, {describe_lengths(sep=',')}{only})")
    rp.add_argument("--workers", type=_positive, default=None,
                    help=f"processes training runs side by side, or with --backend ray and no "
                    f"--address the CPUs of a local Ray instance (default: "
                    f"{SWEEP_OPTIONS['workers']}{only})")
    rp.add_argument("--results", type=_out_dir, default=SCRATCH,
                    help=f"the folder for the figure's files and runs (default: {SCRATCH}, a "
                    "scratch folder; --results results continues the committed results, whose "
                    "finished runs count as done)")
    _add_backend(rp, f"<results>/work{only}", only)

    sw = sub.add_parser("sweep", help="train a seeds x settings grid of runs on one task or env "
                        "(locally or on Ray)", description="Train every run of a grid "
                        "(--grid SETTING=V1,V2 ..., each seed of --seeds) not finished yet; "
                        "finished runs are never retrained or overwritten, so the same command "
                        "resumes a grid. Writes <results>/runs/<label>_seed<k>.csv and "
                        "<results>/summary.csv.")
    _add_settings(sw, "for every run of the grid", skip=("seed",),
                  helps={"steps": "decision steps of each run; run again with a larger value, "
                                  "the same command extends the grid's finished runs"})
    sw.add_argument("--grid", type=_grid_entry, action="append", default=[],
                    metavar="SETTING=V1,V2", help="a setting and the values the grid gives it "
                    "(repeat for more settings: every combination runs)")
    sw.add_argument("--seeds", type=_positive, default=3,
                    help="runs N seeds of each grid point, from --first-seed (default: 3)")
    sw.add_argument("--first-seed", type=_seed, default=0,
                    help="the first seed, e.g. to keep a search's seeds apart from a "
                    "benchmark's (default: 0)")
    sw.add_argument("--results", type=_out_dir, default=Path("runs") / "sweep",
                    help="the folder of the curves and summary.csv (default: runs/sweep)")
    sw.add_argument("--workers", type=_positive, default=2,
                    help="processes training runs side by side, or with --backend ray and no "
                    "--address the CPUs of a local Ray instance (default: 2)")
    _add_backend(sw, "<results>/work")

    pa = sub.add_parser("paper", help="the paper's pipeline after a sweep: the results page, "
                        "the longer runs, the shipped policies")
    steps = pa.add_subparsers(dest="paper_command", required=True)
    rep = steps.add_parser("report", help="redraw each figure from its runs and write the "
                           "results page")
    rep.add_argument("--results", type=Path, default=Path("results"),
                     help="the results folder to read (default: results)")
    rep.add_argument("--out", type=Path, default=Path("docs/results.md"),
                     help="the page to write (default: docs/results.md)")
    rep.add_argument("--readme", type=Path, default=None,
                     help="also refresh this README's results block (default: none; e.g. "
                          "README.md)")
    lon = steps.add_parser("longer", help="collect runs trained past the sweep's length")
    lon.add_argument("--runs", type=Path, default=Path("runs/long"),
                     help="their run folders (default: runs/long)")
    lon.add_argument("--results", type=Path, default=Path("results"),
                     help="the results folder; they go to <results>/long (default: results)")
    pre = steps.add_parser("pretrain", help="export each task's best finished sweep run as "
                           "the shipped pretrained policy")
    pre.add_argument("--work", type=Path, default=Path("results/work"),
                     help="the sweep's work folder (default: results/work, where `rrcc "
                          "reproduce curves --results results` trains)")
    pre.add_argument("--eval-steps", type=_positive, default=1000,
                     help="decision steps of each exported policy's evaluation (default: 1,000)")
    pre.add_argument("--extra", type=Path, nargs="*", default=[],
                     help="folders of other runs (rrcc train --out DIR/NAME) to consider too "
                          "(default: none)")
    pre.add_argument("--tasks", nargs="+", choices=sorted(set(FIGURES.values())), default=None,
                     help="re-export only these tasks, keeping the other shipped policies "
                          "(default: every task)")
    pre.add_argument("--run", type=Path, default=None,
                     help="export only this finished run folder (rrcc train --out, any task "
                          "and algo) as <task>-<algo>, keeping every other shipped policy "
                          "(default: none: the sweep's best runs)")
    pre.add_argument("--out", type=Path, default=None,
                     help="the folder of the pretrained policies and their manifest.json, "
                          "whose other policies and entries are kept (default: the "
                          "package's own, where load_pretrained reads)")
    for command in (*sub.choices.values(), *steps.choices.values()):
        command.allow_abbrev = False  # a mistyped flag is an error, not another flag
    # main() names a stray flag by its command's usage
    parser.commands = {**sub.choices, **{f"paper {k}": v for k, v in steps.choices.items()}}
    return parser


class UsageError(ValueError):
    """Bad input the command line could not catch (shown as ``rrcc CMD: error: ...``)."""


def _check_renders(task) -> None:
    if not task.renders:
        from rrcc_torch.trainers.tasks import BUILT_IN

        rendered = ", ".join(sorted(n for n in BUILT_IN if TASKS[n].renders))
        raise UsageError(f"task {task.name!r} has no renderer; rrcc render draws the tasks "
                         f"{rendered} and gymnasium envs with an rgb_array renderer")


def _policy_and_task(name: str, render: bool = False):
    """The policy, task and label of a checkpoint file (labelled by its task) or a pretrained
    name (by its task and the shipped name it loaded) (``render``: refuse, before loading it,
    a task whose env cannot render)."""
    from rrcc_torch.trainers.evaluate import (
        load_policy,
        load_pretrained,
        pretrained_names,
        shipped_name,
        task_of,
    )
    from rrcc_torch.trainers.tasks import get_task

    if not name.strip():
        raise UsageError("no policy named: give a checkpoint file, a run's folder or a "
                         "pretrained name")
    if Path(name).is_dir():  # a run's folder: its checkpoint
        if not (Path(name) / "checkpoint.pt").is_file():
            raise UsageError(f"{name} is a folder without a checkpoint.pt (a run's folder "
                             "holds one from its first checkpoint on)")
        name = str(Path(name) / "checkpoint.pt")
    if Path(name).is_file():
        if render:
            from rrcc_torch.trainers.checkpoint import load_checkpoint

            _check_renders(get_task(load_checkpoint(name)["config"]["task"]))
        policy, task = load_policy(name)
        return policy, task, task.name
    names = pretrained_names()
    task = task_of(name)
    if task not in TASKS and task not in map(task_of, names):
        raise UsageError(f"{name!r} is neither a checkpoint file nor a pretrained name "
                         f"(shipped: {names})")
    if render:
        _check_renders(get_task(task))
    try:
        shipped = shipped_name(name)
    except ValueError as err:  # a known task without a shipped policy
        raise UsageError(str(err)) from None
    return load_pretrained(shipped), get_task(task), f"{task} ({shipped})"


def _train(args: argparse.Namespace) -> None:
    from rrcc_torch.trainers.online import has_tensorboard, train  # train: on one torch thread
    from rrcc_torch.trainers.plots import plot_curve

    if args.logger == "tensorboard" and not has_tensorboard():
        raise UsageError("--logger tensorboard needs the tensorboard package: "
                         "pip install tensorboard (or use --logger csv)")
    given = {field: getattr(args, field) for field in DEFAULTS if getattr(args, field) is not None}
    task, algo = given.get("task", DEFAULTS["task"]), given.get("algo", DEFAULTS["algo"])
    from rrcc_torch.trainers.tasks import get_task

    try:
        get_task(task)  # a paper task or a gymnasium id, named in the error otherwise
    except ValueError as err:
        raise UsageError(str(err)) from None
    seed = given.get("seed", DEFAULTS["seed"])
    out = args.out or Path("runs") / f"{task}-{algo}-s{seed}"
    problem = _not_a_folder_problem(out)  # --out was checked by argparse, the default not yet
    if problem:
        raise UsageError(problem)
    from rrcc_torch.trainers.config import TrainConfig, saved_fields

    saved = {}  # a resumed run keeps its settings (as it ran them) unless told otherwise
    if args.resume and (out / "checkpoint.pt").is_file():
        from rrcc_torch.trainers.checkpoint import load_checkpoint

        saved = saved_fields(load_checkpoint(out / "checkpoint.pt")["config"])
    config = {**DEFAULTS, **saved, **given}

    try:  # settings that do not go together, named before anything is written
        TrainConfig(**config).check()
    except ValueError as err:
        raise UsageError(str(err)) from None
    result = train(out=out, resume=args.resume, force=args.force, logger=args.logger,
                   progress=not args.no_progress, **config)
    label = f"{config['task']} {config['algo']}"
    plot_curve(result.curve, out / "curve.png", title=f"{label} seed {config['seed']}",
               ylabel=f"average reward ({get_task(config['task']).unit})")
    if result.curve:
        unit = get_task(config["task"]).unit
        outcome = f"last window average reward {result.curve[-1]['avg_reward']:.4f} {unit}"
    else:  # steps < window: the curve has no point yet
        outcome = f"no window of {config['window']} steps finished (the curve is empty)"
    print(f"{label}: {config['steps']} steps, {outcome}; "
          f"wrote {out}/curve.csv, curve.png, checkpoint.pt ({result.seconds:.0f} s)")


def _eval(args: argparse.Namespace) -> None:
    from rrcc_torch.trainers.evaluate import POLICY_STREAM, average_reward, eval_seed

    policy, task, label = _policy_and_task(args.policy)
    policy.generator.manual_seed(eval_seed(args.seed, POLICY_STREAM))  # not the checkpoint's
    env = task.env(args.seed)
    trained = average_reward(env, policy, args.steps, greedy=args.greedy)
    env.close()
    env = task.env(args.seed)
    random = average_reward(env, None, args.steps, seed=args.seed)
    env.close()
    print(f"{label}: average reward over {args.steps} steps, in {task.unit}: policy "
          f"{trained:.4f}, uniform random {random:.4f}")


def _render(args: argparse.Namespace) -> None:
    import torch
    from PIL import Image

    from rrcc_torch.trainers.evaluate import POLICY_STREAM, eval_seed

    policy, task, _ = _policy_and_task(args.policy, render=True)
    policy.generator.manual_seed(eval_seed(args.seed, POLICY_STREAM))  # as rrcc eval does
    env = task.render_env(args.seed)
    td = env.reset()
    try:
        frames = [env.render()]
    except Exception as err:  # a renderer gymnasium or MuJoCo cannot start here
        env.close()
        raise UsageError(f"task {task.name!r} cannot render on this machine: "
                         f"{type(err).__name__}: {err}") from None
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
    flag = {"work": "storage"}  # the option's name where it differs from its dest
    given = [f"--{flag.get(key, key)}" for key in SWEEP_OPTIONS if getattr(args, key) is not None]
    if given and (args.figure == "fig2" or args.figure in REACH_FIGURES):
        curves = [f for f in FIGURE_CHOICES if f != "fig2" and f not in REACH_FIGURES]
        raise UsageError(f"--steps, --seeds, --workers, --backend, --address and --storage "
                         f"apply to the learning-curve figures only ({', '.join(curves)}); "
                         f"{args.figure} takes none of them (got {', '.join(given)})")
    for key, default in SWEEP_OPTIONS.items():
        if getattr(args, key) is None:
            setattr(args, key, default)
    if args.figure == "fig2":
        from rrcc_torch.trainers.paper.fig2 import run_fig2

        run_fig2(out_dir=str(args.results))
        return
    if args.figure in REACH_FIGURES:
        from rrcc_torch.trainers.paper.reach_picture import reach_picture

        path, steps = reach_picture(REACH_FIGURES[args.figure],
                                    args.results / f"{args.figure}.png")
        outcome = f"goal reached in {steps} decisions" if steps >= 0 else "no reach"
        print(f"wrote {path} ({outcome})")
        return
    from rrcc_torch.trainers.paper.reproduce import run_sweep

    figures = list(FIGURES) if args.figure == CURVE_FIGURES else args.figure
    _check_sweep(args.backend, args.address, args.work)
    run_sweep(figures, seeds=args.seeds, steps=args.steps, workers=args.workers,
              results=args.results, work=args.work, progress=True, backend=args.backend,
              address=args.address)


def _check_sweep(backend: str, address: str | None, storage: str | Path | None) -> None:
    """A sweep's backend, address and storage, checked before anything runs."""
    from rrcc_torch.trainers.sweep import Storage, check_backend

    try:
        check_backend(backend, address)
        if storage is not None:
            Storage(storage)
    except ValueError as err:
        raise UsageError(str(err)) from None


def _sweep(args: argparse.Namespace) -> None:
    from rrcc_torch.trainers.grid import grid_runs, run_grid

    grid = dict(args.grid)
    if len(grid) < len(args.grid):
        raise UsageError("each setting goes in one --grid (give its values comma-separated)")
    settings = {field: getattr(args, field) for field in DEFAULTS
                if field != "seed" and getattr(args, field) is not None}
    twice = sorted(set(grid) & set(settings))
    if twice:
        raise UsageError(f"{', '.join('--' + f.replace('_', '-') for f in twice)} given both "
                         "as a setting and in --grid: give each once")
    _check_sweep(args.backend or "local", args.address, args.work)
    try:
        grid_runs(settings, grid, args.seeds, args.results, args.first_seed)  # all checked
    except ValueError as err:
        raise UsageError(str(err)) from None
    summary = run_grid(grid, seeds=args.seeds, results=args.results,
                       first_seed=args.first_seed, storage=args.work,
                       backend=args.backend or "local", workers=args.workers,
                       address=args.address, progress=True, **settings)
    print(f"wrote {summary}")


def _paper(args: argparse.Namespace) -> None:
    if args.paper_command == "report":
        from rrcc_torch.trainers.paper.report import write_report

        if not Path(args.results).is_dir():  # a page of "not run yet" would hide the typo
            raise UsageError(f"no results folder {args.results} (rrcc reproduce writes one; "
                             "the committed sweep is in results)")
        print(f"wrote {write_report(args.results, args.out, readme=args.readme)}")
    elif args.paper_command == "longer":
        from rrcc_torch.trainers.paper.longer import collect

        try:
            written = collect(args.runs, args.results)
        except FileNotFoundError as err:
            raise UsageError(str(err)) from None
        for path in written:
            print(f"wrote {path}")
    else:  # pretrain
        from rrcc_torch.trainers.paper.pretrain import export_best, export_run

        where = {} if args.out is None else {"out": args.out}  # None: the package's folder
        if args.run is None:
            export_best(args.work, **where, eval_steps=args.eval_steps, extra=args.extra,
                        tasks=args.tasks)
            return
        try:
            export_run(args.run, **where, eval_steps=args.eval_steps)
        except ValueError as err:  # CheckpointError too
            raise UsageError(str(err)) from None


def main(argv: list[str] | None = None) -> None:
    parser = _parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # named by the command's own usage, which lists the flags it takes
        command = (f"paper {args.paper_command}" if args.command == "paper"
                   else args.command)
        parser.commands[command].error(f"unrecognized arguments: {' '.join(extra)}")
    run = {"train": _train, "eval": _eval, "render": _render, "reproduce": _reproduce,
           "sweep": _sweep, "paper": _paper}
    try:
        run[args.command](args)
    except (ValueError, OSError, ImportError) as err:  # bad input, a failed write, no extra
        if not _is_ours(err):
            raise
        parser.exit(2, f"rrcc {args.command}: error: {err}\n")


def _is_ours(err: BaseException) -> bool:
    """Whether ``err`` is one the commands raise for bad input or a failed write (a message for
    the user, not a bug's traceback)."""
    from rrcc_torch.trainers.checkpoint import CheckpointError
    from rrcc_torch.trainers.online import AgentError, ResumeError, RunFolderError
    from rrcc_torch.trainers.sweep import BackendMissing, SweepError

    return isinstance(err, (UsageError, CheckpointError, ResumeError, RunFolderError, SweepError,
                            BackendMissing, AgentError, OSError))


if __name__ == "__main__":
    main(sys.argv[1:])
