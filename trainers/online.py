"""Online training: one update per transition (the paper's setting), on the env itself.

Read top to bottom: build the env and the agent, restore a checkpoint if asked, then step the
env through :class:`~rrcc_torch.trainers.loop.OnlineLoop` (step, update, act), log window
averages, checkpoint.

Resuming is exact: a checkpoint holds the agent, the optimiser, the RNG states and the action
cells taken so far. The env is rebuilt from its seed and the actions are replayed into it
(PyBullet cannot restore contact caches from a file, so replay is the only exact way back to the
same physical state), and the loop goes on from that state.
"""

from __future__ import annotations

import contextlib
import csv
import math
import numbers
import os
import shutil
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.record.loggers import Logger

try:
    import fcntl
except ImportError:  # not on Windows: no lock against two runs in one folder
    fcntl = None

from rrcc_torch import (
    GibbsBoltzmannPolicy,
    NGACLambdaLoss,
    NGACLoss,
    QBoltzmannPolicy,
    QLearningLoss,
)
from rrcc_torch.checks import as_flag, as_int
from rrcc_torch.threads import single_thread
from rrcc_torch.trainers.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from rrcc_torch.trainers.config import (
    ALGOS,
    CHECKPOINT_EVERY,
    LOGGERS,
    RUN_FIELDS,
    UPDATES,
    TrainConfig,
    resolve_settings,
    saved_fields,
)
from rrcc_torch.trainers.loop import OnlineLoop
from rrcc_torch.trainers.tasks import Task, get_task

__all__ = ["ALGOS", "CHECKPOINT_EVERY", "LOGGERS", "UPDATES", "AgentError", "ResumeError",
           "RunFolderError",
           "TrainConfig", "TrainResult", "has_tensorboard", "make_agent", "make_logger",
           "train"]



class ResumeError(ValueError):
    """A checkpoint that cannot continue this run: other settings, already past ``steps``,
    or no checkpoint at all in the folder to resume.

    Example:
        >>> import tempfile
        >>> from rrcc_torch.trainers import ResumeError, train
        >>> out = tempfile.mkdtemp()
        >>> _ = train(task="target-2", steps=100, window=50, out=out)
        >>> try:
        ...     train(task="target-2", steps=100, window=50, alpha_p=0.5, out=out, resume=True)
        ... except ResumeError as err:
        ...     print("alpha_p" in str(err))
        True
    """


class RunFolderError(ValueError):
    """A run folder that this call may not write: it holds another run (and neither
    ``resume`` nor ``force`` was given), or another process is training into it.

    Example:
        >>> import tempfile
        >>> from rrcc_torch.trainers import RunFolderError, train
        >>> out = tempfile.mkdtemp()
        >>> _ = train(task="target-2", steps=100, window=50, out=out)
        >>> try:
        ...     train(task="target-2", steps=100, window=50, out=out)
        ... except RunFolderError as err:
        ...     print("--resume" in str(err))
        True
    """


class AgentError(ValueError):
    """Settings that do not fit the env: a ``cells`` tuple of the wrong length, a discrete or
    unbounded action spec, an observation the coding cannot box. Raised after the env is built
    and before the run writes anything (no lock, no folder of its own is left behind).

    Example:
        >>> from rrcc_torch.trainers import train
        >>> from rrcc_torch.trainers.online import AgentError
        >>> try:
        ...     train(task="target-2", cells=(4, 7, 9), steps=100, window=100)
        ... except AgentError as err:
        ...     print("one per action axis (2)" in str(err))
        True
    """


CURVE_FIELDS = ["step", "avg_reward", "td_error", "seconds"]
RUN_FILES = ("checkpoint.pt", "curve.csv", "curve.png", "logs")  # what a run writes in out
LOCK = ".lock"  # held (flock) by the process training into a folder


@dataclass
class TrainResult:
    """What :func:`train` returns: the config, the curve, the trained policy and loss.

    Attributes:
        config: the run's settings, checked, with :func:`train`'s keyword overrides applied.
        curve: the learning curve, one row per whole window of ``config.window`` decision steps
            (none if ``steps < window``; on resume, the earlier rows too), each a dict of floats:
            ``"step"`` (decision steps at the window's end), ``"avg_reward"`` (mean reward per
            decision step over the window, in the task's :attr:`Task.unit`), ``"td_error"``
            (mean TD error over the window) and ``"seconds"`` (wall-clock seconds since the
            run's start). ``curve.csv`` holds the same rows.
        policy: the trained policy (a ``QBoltzmannPolicy``, a subclass, for ``"qlearning"``).
        loss: the learner holding the trained weights: an ``NGACLoss`` (``"ngac"``) or a
            ``QLearningLoss`` (``"qlearning"``).
        seconds: wall-clock seconds of training, those before a resume included.
        out: the run folder (``checkpoint.pt``, ``curve.csv``), or None without ``out``.

    Example:
        >>> from rrcc_torch.trainers import train
        >>> result = train(task="target-2", steps=100, window=100)
        >>> result.curve[0]["step"], type(result.policy).__name__
        (100.0, 'GibbsBoltzmannPolicy')
    """

    config: TrainConfig
    curve: list[dict[str, float]]  # one row per window
    policy: GibbsBoltzmannPolicy
    loss: NGACLoss | NGACLambdaLoss | QLearningLoss
    seconds: float
    out: Path | None


def make_agent(task: Task, algo: str, env: EnvBase, seed: int | None,
               config: TrainConfig | None = None
               ) -> tuple[GibbsBoltzmannPolicy, NGACLoss | NGACLambdaLoss | QLearningLoss]:
    """The agent for ``task``: the paper's (200 + 200 rectangles, 5 × D sweeps, γ 0.9, α 0.2,
    V or Q starting at 20) unless ``config`` sets other learner settings.

    The policy is built from ``env``'s specs on a grid of ``config.cells`` (default
    ``task.cells``) cells per axis (``from_specs``); observation entries the spec leaves
    unbounded get their box from a warm-up of ``config.warmup_steps`` random steps of ``env``
    (``from_env``). This is the agent :func:`train` trains and :func:`load_policy` fills.

    Args:
        task: the task, for its grid (``task.cells``).
        algo: ``"ngac"`` or ``"qlearning"`` (:data:`ALGOS`).
        env: an env of the task: its ``observation_spec`` and ``action_spec`` size the codings.
        seed: seeds both codings and the policy's sampler (None or an int in ``[0, 2**62]``;
            None draws them from torch's global generator).
        config: the run's settings (the learner's: ``cells``, ``n_state_features``,
            ``n_action_features``, ``sweeps``, ``gamma``, ``alpha``, ``v_init``,
            ``temperature``, ``warmup_steps``). Defaults to ``None``: the paper's.

    Returns:
        ``(policy, loss)``: a ``GibbsBoltzmannPolicy`` and an ``NGACLoss`` for ``"ngac"``, a
        ``QBoltzmannPolicy`` and a ``QLearningLoss`` for ``"qlearning"``.

    Raises:
        ValueError: ``algo`` is not in :data:`ALGOS`, or ``seed`` is out of range.

    Example:
        >>> from rrcc_torch.trainers import get_task, make_agent
        >>> task = get_task("target-2")
        >>> env = task.env(seed=0)
        >>> policy, loss = make_agent(task, "ngac", env, seed=0)
        >>> type(policy).__name__, type(loss).__name__
        ('GibbsBoltzmannPolicy', 'NGACLoss')
        >>> policy.action_coding.cells.tolist()
        [20, 20]
    """
    from rrcc_torch.specs import unboxed_keys

    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose one of {ALGOS}")
    # the algo's defaults where the config leaves them at None, as check() fills them
    c = TrainConfig(**resolve_settings({**asdict(config or TrainConfig()), "algo": algo}))
    policy_cls = QBoltzmannPolicy if algo == "qlearning" else GibbsBoltzmannPolicy
    kwargs = {"cells": c.cells or task.cells, "n_state_features": c.n_state_features,
              "n_action_features": c.n_action_features, "sweeps": c.sweeps, "seed": seed,
              "edges": c.edges, "activation": c.state_activation, "action_activation": 0.1,
              "epsilon": c.epsilon, "uniform_on_repeat": c.uniform_on_repeat,
              "repeat_of": c.repeat_of, "noise_hold": c.noise_hold}
    if algo == "qlearning":
        kwargs.update(temperature=c.temperature, q_init=c.v_init)
    if unboxed_keys(env.observation_spec):
        policy = policy_cls.from_env(env, warmup_steps=c.warmup_steps, **kwargs)
    else:
        policy = policy_cls.from_specs(env.observation_spec, env.action_spec, **kwargs)
    if algo == "ngac":
        return policy, NGACLoss(policy, gamma=c.gamma, alpha=c.alpha, v_init=c.v_init,
                                lmbda=c.lmbda, trace=c.trace)
    if algo == "ngac-lambda":
        return policy, NGACLambdaLoss(policy, gamma=c.gamma, alpha=c.alpha, lmbda=c.lmbda,
                                      v_init=c.v_init, target_entropy=c.target_entropy or None,
                                      normalize_reward=c.normalize_reward,
                                      trace_cutoff=c.trace_cutoff, true_online=c.true_online,
                                      average_reward_step=c.average_reward_step,
                                      entropy_anneal=c.entropy_anneal,
                                      axis_choices=c.axis_choices)
    return policy, QLearningLoss(policy, gamma=c.gamma, alpha=c.alpha)


def _check_logger(logger: Logger | str | None, out: str | Path | None) -> None:
    """``ValueError``/``ImportError`` for a logger that :func:`make_logger` cannot make."""
    if logger is None or isinstance(logger, Logger):
        return
    if not isinstance(logger, str) or logger not in LOGGERS:
        raise ValueError(f"logger must be a torchrl Logger, None or one of {LOGGERS}, "
                         f"got {logger!r}")
    if logger != "none" and out is None:
        raise ValueError(f"logger={logger!r} writes under out/logs; give out= too")
    if logger == "tensorboard" and not has_tensorboard():
        raise ImportError("logger='tensorboard' needs the tensorboard package: "
                          "pip install tensorboard (or use logger='csv')")


def make_logger(logger: Logger | str | None, out: str | Path | None) -> Logger | None:
    """``logger`` as train() uses it: a TorchRL ``Logger`` or None as given, or one of
    ``LOGGERS`` by name (``"csv"`` / ``"tensorboard"`` write under ``out/logs``)."""
    _check_logger(logger, out)
    if not isinstance(logger, str) or logger == "none":
        return logger if not isinstance(logger, str) else None
    from torchrl.record.loggers import get_logger

    return get_logger(logger, logger_name=str(Path(out) / "logs"), experiment_name="train")


def has_tensorboard() -> bool:
    """Whether ``torch.utils.tensorboard`` (which needs the ``tensorboard`` package) imports."""
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError:
        return False
    return True


_RESUME = ("seconds", "rng", "actions")  # what a resume needs beyond what load_checkpoint checks


def _check_resumable(path: Path, state: dict[str, Any], policy: GibbsBoltzmannPolicy) -> None:
    """``CheckpointError`` unless ``state`` holds what a resume replays and restores: the
    elapsed ``seconds``, RNG states that generators take, the ``step`` action cells taken so far
    (integers on the policy's grid) and, if present, the open window's sums.

    Cheap beside ``torch.load``: one pass of min and max over the logged cells (per axis only
    where the largest cell is off the smallest axis).
    """
    missing = [k for k in _RESUME if k not in state]
    if missing:
        raise CheckpointError(f"{path} lacks the entries {missing} that a resume needs (a "
                              "pretrained policy file holds only the policy: train into another "
                              "--out)")
    seconds = state["seconds"]
    if (isinstance(seconds, bool) or not isinstance(seconds, numbers.Real)
            or not math.isfinite(seconds) or seconds < 0):
        raise CheckpointError(f"{path} has seconds {seconds!r}, not a finite number >= 0")
    rng = state["rng"]
    if not isinstance(rng, Mapping) or not {"torch", "policy"} <= set(rng):
        raise CheckpointError(f"{path} has no 'torch' and 'policy' RNG states under 'rng'")
    for name in ("torch", "policy"):
        try:  # a scratch CPU generator takes exactly what torch's and the policy's take
            torch.Generator().set_state(rng[name])
        except (TypeError, RuntimeError, ValueError) as err:
            raise CheckpointError(f"{path} has a bad {name!r} RNG state: {err}") from None
    window = state.get("window", {})
    if not isinstance(window, Mapping) or not all(
            k in ("reward", "td_error") and isinstance(v, numbers.Real)
            and not isinstance(v, bool) for k, v in window.items()):
        raise CheckpointError(f"{path} has a window {window!r} that is not a dict of the "
                              "open window's 'reward' and 'td_error' sums")
    cells, step = state["actions"], state["step"]
    shape = (step, policy.action_dim)
    if (not isinstance(cells, torch.Tensor) or cells.is_floating_point()
            or cells.is_complex() or cells.dtype == torch.bool or tuple(cells.shape) != shape):
        got = (f"{cells.dtype} {tuple(cells.shape)}" if isinstance(cells, torch.Tensor)
               else type(cells).__name__)
        raise CheckpointError(f"{path} has actions {got}, not the integer cells {shape} of its "
                              f"{step} steps (truncated or damaged)")
    n_cells = policy.action_coding.cells
    flat = cells.numpy()  # NumPy's integer min/max: ~50x faster than torch's on int16
    low, high = (int(flat.min()), int(flat.max())) if step else (0, 0)
    if low < 0 or (high >= int(n_cells.min()) and bool((cells >= n_cells).any())):
        raise CheckpointError(f"{path} has actions off the grid of {n_cells.tolist()} cells per "
                              "axis: a replay would not retrace the run")


def read_curve(path: Path) -> list[dict[str, float]]:
    """The rows of a ``curve.csv`` as floats (``CURVE_FIELDS``); ``[]`` if the file is missing."""
    if not path.is_file():
        return []
    with path.open() as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def _read_curve(path: Path, upto: int) -> list[dict[str, float]]:
    return [r for r in read_curve(path) if r["step"] <= upto]


def _write_curve(path: Path, rows: list[dict[str, float]]) -> None:
    """Write a curve atomically: an interruption or a failed write keeps the previous file."""
    tmp = path.with_suffix(".tmp")
    try:
        with tmp.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=CURVE_FIELDS)
            writer.writeheader()
            writer.writerows(rows)
        tmp.replace(path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OSError(err.errno, f"could not write {path} ({err.strerror or err}); the "
                      "previous curve is kept") from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _run_files(out: Path) -> list[str]:
    """The run files (:data:`RUN_FILES`) that ``out`` holds."""
    return [name for name in RUN_FILES if (out / name).exists()]


@contextlib.contextmanager
def _folder_lock(out: Path | None) -> Iterator[None]:
    """Hold ``out/.lock`` for the block (an OS lock, released when the process dies), or raise
    ``RunFolderError`` if another process holds it. No-op without ``out`` or ``fcntl``."""
    if out is None or fcntl is None:
        yield
        return
    created, had_lock = not out.exists(), (out / LOCK).exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with _held(out) as fh:
            yield fh
    except BaseException:
        # refused before the run wrote anything (a setting that does not fit the env): leave
        # no lock behind, and no folder this call made
        if not had_lock and not _run_files(out):
            (out / LOCK).unlink(missing_ok=True)
            if created and not any(out.iterdir()):
                out.rmdir()
        raise


@contextlib.contextmanager
def _held(out: Path) -> Iterator[Any]:
    """``out/.lock`` held (flock) for the block, else ``RunFolderError``."""
    with (out / LOCK).open("a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            raise RunFolderError(f"{out} is in use: {holder} is training into it; wait for it "
                                 "to finish, or train into another --out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}\n")
        fh.flush()
        try:
            yield fh
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def check_not_in_use(out: Path) -> None:
    """``RunFolderError`` if a process holds ``out``'s lock (checked without creating it)."""
    if fcntl is None or not (out / LOCK).is_file():
        return
    with (out / LOCK).open() as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = fh.read().strip() or "another process"
            raise RunFolderError(f"{out} is in use: {holder} is training into it; wait for it "
                                 "to finish, or train into another --out") from None
        fcntl.flock(fh, fcntl.LOCK_UN)


def _check_folder(out: Path, resume: bool, force: bool, locked: bool = False) -> None:
    """``RunFolderError`` for a folder in use (unless this process holds its lock: ``locked``),
    or for a fresh run into a folder that holds a run (unless ``force``); ``ResumeError`` for a
    resume from a folder without a checkpoint."""
    if not locked:
        check_not_in_use(out)
    found = _run_files(out)
    if resume and not (out / "checkpoint.pt").is_file():
        afresh = (f"it holds {', '.join(found)}: start afresh with force=True (--force)"
                  if found else "start afresh without resume (--resume)")
        raise ResumeError(f"no checkpoint.pt in {out} to resume: the run stopped before its "
                          f"first checkpoint, or was never trained there; name the run's "
                          f"folder, or {afresh}")
    if found and not resume and not force:
        go_on = ("continue it with resume=True (--resume), " if "checkpoint.pt" in found
                 else "it stopped before its first checkpoint, so it cannot be resumed; ")
        raise RunFolderError(f"{out} already holds a run ({', '.join(found)}); {go_on}train "
                             "into another out (--out), or replace it with force=True (--force)")


def _trim_logs(logger: Logger | None, step: int) -> None:
    """Drop what a logger wrote past ``step`` (a resumed run logs those windows again): the
    rows of TorchRL's CSV files, or TensorBoard's events from ``step`` on (``purge_step``)."""
    from torchrl.record.loggers import CSVLogger, TensorboardLogger

    if isinstance(logger, CSVLogger):
        for path in (Path(logger.experiment.log_dir) / "scalars").glob("*.csv"):
            rows = path.read_text().splitlines(keepends=True)
            kept = [r for r in rows if int(r.split(",", 1)[0]) <= step]
            if len(kept) < len(rows):
                tmp = path.with_suffix(".tmp")
                tmp.write_text("".join(kept))
                tmp.replace(path)
    elif isinstance(logger, TensorboardLogger):
        from torch.utils.tensorboard import SummaryWriter

        log_dir = logger.experiment.log_dir
        logger.experiment.close()
        logger.experiment = SummaryWriter(log_dir=log_dir, purge_step=step + 1)


@single_thread()  # small tensors; a thread pool only loses, badly so on busy cores
def train(
    config: TrainConfig | None = None,
    out: str | Path | None = None,
    *,
    env: str | EnvBase | Callable[[int | None], EnvBase] | None = None,
    resume: bool = False,
    force: bool = False,
    logger: Logger | str | None = None,
    progress: bool = False,
    on_window: Callable[[dict[str, float]], None] | None = None,
    on_checkpoint: Callable[[int], None] | None = None,
    stop_after: int | None = None,
    **overrides: Any,
) -> TrainResult:
    """Train online for ``config.steps`` decision steps; keyword overrides patch the config.

    One update per transition (the paper's setting), stepping the env directly; every
    ``config.window`` steps the window's averages become a row of the curve. A resumed run
    continues exactly where its checkpoint stopped: the env is rebuilt from its seed and the
    logged actions are replayed into it. The run uses one intra-op thread (its tensors are
    small) and restores the caller's setting. Every argument is checked before any env is
    built.

    Args:
        config: the run's settings (:class:`TrainConfig`; its defaults where None). It is
            not modified: the run uses a checked copy with ``overrides`` applied.
        env: what to train on instead of ``task``: a gymnasium id (e.g. ``"Pendulum-v1"``,
            ``"Swimmer-v5"``; the same as ``task=env``), a TorchRL env, or a callable
            ``seed -> env``. An env or callable is registered as the task ``"env:<its name>"``
            (:func:`~rrcc_torch.trainers.tasks.register_task`; an env's name is its class
            and, where it wraps a gymnasium env, its id: ``"env:GymEnv(Pendulum-v1)"``; the
            env's own arguments are not part of it), which its checkpoints name: resuming or
            evaluating one in a new process needs the same registration.
            Observation entries the env leaves unbounded get their box from a warm-up of
            ``warmup_steps`` random steps. Defaults to ``None``.
        out: a folder (created if missing) that receives ``checkpoint.pt`` (every
            ``checkpoint_every`` steps and at the end) and ``curve.csv`` (one row per whole
            window: none if ``steps < window``); None writes nothing. A folder that already
            holds a run is refused unless ``resume`` or ``force`` is given, and one process at
            a time trains into a folder (``out/.lock``).
        resume: continue the run in ``out`` with its own settings: without ``config``, every
            setting not in ``overrides`` is the checkpoint's (``steps`` too, so a finished run
            is extended only by a larger ``steps``); a setting given must equal the run's
            (``steps`` at least the checkpoint's step).
        force: start afresh in ``out``, deleting the run found there (its checkpoint, curve,
            plot and logs; nothing else in the folder).
        logger: a TorchRL ``Logger``, or ``"csv"`` / ``"tensorboard"`` (written under
            ``out/logs``, so they need ``out``), gets each window's ``avg_reward`` and
            ``td_error``; None or ``"none"`` logs nothing. On resume the named loggers' files
            are cut back to the checkpoint's step, so that each window is logged once.
        progress: show a progress bar (its rate and ETA start after the first step, which
            compiles the kernels).
        on_window: None, or a callable called with each window's curve row (a row of
            :attr:`TrainResult.curve`).
        on_checkpoint: None, or a callable called with the step after each checkpoint (and
            the curve before it) is written to ``out`` (a sweep copies them to its storage).
        stop_after: None, or an int >= 1: end this call after that many steps of this call,
            as an interruption would (with ``out``, a checkpoint is saved there; tests).
        overrides: fields of :class:`TrainConfig` (``task=``, ``steps=``, ...).

    Returns:
        A :class:`TrainResult`: the config, the curve, the trained policy and loss, the
        seconds and the run folder.

    Raises:
        ValueError: a bad setting (see :meth:`TrainConfig.check`); a ``resume``, ``force`` or
            ``progress`` that is not True or False, or both ``resume`` and ``force``;
            ``resume`` without ``out``; an ``on_window`` or ``on_checkpoint`` that is not
            callable (or None); a ``stop_after`` that is not an int >= 1 (or None); a
            ``logger`` that is not a ``Logger``, None, ``"csv"``, ``"tensorboard"`` or
            ``"none"``, or a named one without ``out``. During the run: an update that
            diverged (its TD error is NaN or inf).
        TypeError: an override that is not a field of :class:`TrainConfig`.
        ImportError: ``logger="tensorboard"`` without the ``tensorboard`` package.
        RunFolderError: ``out`` holds another run and neither ``resume`` nor ``force`` was
            given, or another process is training into it.
        ResumeError: ``resume`` with no checkpoint in ``out``, or with one trained with other
            settings or already past ``steps``.
        AgentError: settings that do not fit the env (``cells`` of the wrong length, discrete
            or unbounded actions), found once the env is built; nothing is left in ``out``.
        CheckpointError: a checkpoint in ``out`` that cannot be resumed (damaged, truncated,
            for another task or algorithm, a shipped pretrained file).
        OSError: a checkpoint or curve that could not be written (the previous one is kept).

    Example:
        >>> from rrcc_torch.trainers import train
        >>> result = train(task="target-2", algo="ngac", steps=200, seed=0, window=100)
        >>> [row["step"] for row in result.curve]
        [100.0, 200.0]
    """
    if env is not None:  # registered first: the checkpoint of a resume names its task
        name = _env_task(env, _checkpoint_task(out) if resume is True else None)
        if overrides.get("task", name) != name:
            raise ValueError(f"give task or env, not both (task {overrides['task']!r}, env "
                             f"{name!r})")
        overrides["task"] = name
    saved = _saved_settings(out, resume)  # the run a resume continues, if there is one
    base = asdict(config) if config is not None else {**asdict(TrainConfig()), **saved}
    config = TrainConfig(**{**base, **overrides})
    config.check()
    if isinstance(env, EnvBase) and config.num_envs != max(1, env.batch_size.numel()):
        raise ValueError(f"env has batch size {list(env.batch_size)}, so num_envs must be "
                         f"{max(1, env.batch_size.numel())}, got {config.num_envs}; to train "
                         "on N copies of an env, pass a callable seed -> env (env=make_env)")
    resume, progress = as_flag(resume, "resume"), as_flag(progress, "progress")
    force = as_flag(force, "force")
    if resume and force:
        raise ValueError("resume=True continues the run in out and force=True deletes it: give "
                         "one of them")
    if on_window is not None and not callable(on_window):
        raise ValueError(f"on_window must be a callable taking each window's row, or None, got "
                         f"{on_window!r}")
    if on_checkpoint is not None and not callable(on_checkpoint):
        raise ValueError(f"on_checkpoint must be a callable taking the checkpoint's step, or "
                         f"None, got {on_checkpoint!r}")
    if stop_after is not None:
        stop_after = as_int(stop_after, "stop_after")
    if resume and out is None:
        raise ValueError("resume needs out=<the run's folder> (the checkpoint.pt to continue); "
                         "without out= there is nothing to resume")
    _check_logger(logger, out)
    out_dir = Path(out) if out is not None else None
    if out_dir is not None:
        _check_folder(out_dir, resume, force)
        if resume:
            _resume_state(out_dir / "checkpoint.pt", config)
    with _folder_lock(out_dir):
        state = None
        if out_dir is not None:
            _check_folder(out_dir, resume, force, locked=True)  # again, now no one else writes
            if resume:  # read again: the checkpoint the run continues is the one now there
                state = _resume_state(out_dir / "checkpoint.pt", config)
        return _train(config, out_dir, state, force, logger, progress, on_window,
                      on_checkpoint, stop_after)


def _checkpoint_task(out: Any) -> str | None:
    """The task named by the checkpoint in ``out``, read without any check (None where there
    is none to read: the resume's own load names what is wrong)."""
    path = Path(out) / "checkpoint.pt" if isinstance(out, str | Path) else None
    if path is None or not path.is_file():
        return None
    try:
        task = torch.load(path, map_location="cpu", weights_only=True)["config"]["task"]
    except Exception:  # noqa: BLE001 - anything unreadable is reported by the checked load
        return None
    return task if isinstance(task, str) else None


def _saved_settings(out: Any, resume: Any) -> dict[str, Any]:
    """With ``resume=True`` and a checkpoint in ``out``, the run's settings as it ran them
    (what :func:`train` starts from without a ``config``; ``rrcc train --resume`` keeps them
    too); else none."""
    if resume is True and isinstance(out, str | Path) and (Path(out) / "checkpoint.pt").is_file():
        return saved_fields(load_checkpoint(Path(out) / "checkpoint.pt")["config"])
    return {}


def _env_task(env: Any, resumed: str | None = None) -> str:
    """The task name of :func:`train`'s ``env``: a gymnasium id as it is; an env object or a
    callable ``seed -> env`` registered as the task ``"env:<its name>"`` (a resumed run's
    ``resumed`` task where that is the env's name without its gym id, as older runs named
    it)."""
    from rrcc_torch.trainers.tasks import GYM_CELLS, Task, register_task

    if isinstance(env, str):
        return env
    make_envs = None
    if isinstance(env, EnvBase):  # the caller's: trained on, never closed here
        from rrcc_torch.trainers.borrowed import BorrowedEnv

        name = f"env:{type(env).__name__}{_gym_id(env)}"
        if resumed == f"env:{type(env).__name__}":  # a run named before the gym id was
            name = resumed
        make, make_envs = (lambda _seed: BorrowedEnv(env)), (lambda _seed, _n: BorrowedEnv(env))
    elif callable(env):
        name, make = f"env:{getattr(env, '__name__', type(env).__name__)}", env
    else:
        hint = ("; for a gymnasium env object, pass TorchRL's GymWrapper(env) or its id"
                if hasattr(env, "action_space") and hasattr(env, "step") else "")
        raise ValueError(f"env must be a gymnasium id, a TorchRL env or a callable seed -> env, "
                         f"got {type(env).__name__}{hint}")
    register_task(Task(name, make, GYM_CELLS, renders=False, make_envs=make_envs))
    return name


def _gym_id(env: EnvBase) -> str:
    """``"(<id>)"``, the gymnasium id of the env that ``env`` (or the env it transforms)
    wraps, or ``""`` where it wraps none."""
    from torchrl.envs import GymWrapper

    base = env.base_env if isinstance(env, TransformedEnv) else env
    spec = getattr(base._env, "spec", None) if isinstance(base, GymWrapper) else None
    return f"({spec.id})" if getattr(spec, "id", None) else ""


def _effective(key: str, value: Any, state: dict[str, Any], task: str) -> Any:
    """A run setting as the agent used it: ``cells`` left at None is the task's, per axis;
    ``sweeps`` left at None is 5 D (the axes read from the checkpoint's action grid)."""
    if key not in ("cells", "sweeps"):
        return value
    grid = next((v for k, v in state["loss"].items() if k.endswith("action_coding.cells")), None)
    if grid is None:
        return value
    axes = grid.numel()
    if key == "sweeps":
        return 5 * axes if value is None else value
    if value is None:
        value = get_task(task).cells
    return tuple(int(c) for c in value) if isinstance(value, list | tuple) else (int(value),) * axes


def differing_settings(state: dict[str, Any], wanted: Mapping[str, Any],
                       keys: Sequence[str]) -> dict[str, Any]:
    """The settings among ``keys`` in which the run of the checkpoint ``state`` differs from
    ``wanted`` (all of ``TrainConfig``'s fields, ``None`` where a default applies), each with
    the run's value (older checkpoints: as they ran), compared as the agent used it:
    ``cells`` and ``sweeps`` left at None are the task's grid and ``5 D``, so naming them at
    those values is no difference."""
    known = resolve_settings(saved_fields(state["config"]))
    wanted = resolve_settings(dict(wanted))
    task = wanted["task"]
    out = {}
    for key in keys:
        try:
            differs = (_effective(key, known[key], state, task)
                       != _effective(key, wanted[key], state, task))
        except ValueError:  # an unknown task: its grid cannot be read, compare as given
            differs = known[key] != wanted[key]
        if differs:
            out[key] = known[key]
    return out


def _resume_state(ckpt_path: Path, config: TrainConfig) -> dict[str, Any]:
    """The checkpoint a resume continues, checked against ``config`` before any env is built:
    ``CheckpointError`` for another task or algorithm, ``ResumeError`` for other settings or a
    checkpoint past ``config.steps``."""
    state = load_checkpoint(ckpt_path, task=config.task, algo=config.algo)
    changed = [f"{key} {ran!r} -> {getattr(config, key)!r}"
               for key, ran in differing_settings(state, asdict(config), RUN_FIELDS).items()]
    if changed:
        raise ResumeError(f"{ckpt_path} was trained with other settings ({', '.join(changed)}); "
                          "resume with the same ones or train into another --out")
    if int(state["step"]) > config.steps:
        raise ResumeError(f"{ckpt_path} is already at step {int(state['step'])}, past "
                          f"steps={config.steps}; resume with steps >= {int(state['step'])}")
    return state


def _train(config: TrainConfig, out_dir: Path | None, state: dict[str, Any] | None,
           force: bool, logger: Logger | str | None, progress: bool,
           on_window: Callable[[dict[str, float]], None] | None,
           on_checkpoint: Callable[[int], None] | None,
           stop_after: int | None) -> TrainResult:
    """:func:`train` past its checks, with the run folder locked (``state``: the checkpoint
    to resume from, or None). The env is closed however the run ends."""
    task = get_task(config.task)
    torch.manual_seed(config.seed)
    env = task.envs(config.seed, config.num_envs)
    try:
        try:
            policy, loss = make_agent(task, config.algo, env, config.seed, config)
        except ValueError as err:  # the env's specs and the settings do not fit
            hint = ("; train() takes the box from the env: give it a Bounded action spec "
                    "(e.g. wrap it in a TorchRL transform that declares one), or build the "
                    "policy with GibbsBoltzmannPolicy.from_specs(..., action_bounds=(low, "
                    "high)) for a loop of your own" if "action_bounds=" in str(err) else "")
            raise AgentError(f"cannot build the {config.algo} agent for {config.task}: "
                             f"{err}{hint}") from err
        if force and out_dir is not None:  # the new run can start: only now the old one goes
            for name in _run_files(out_dir):
                path = out_dir / name
                shutil.rmtree(path) if path.is_dir() else path.unlink()
        return _run(config, out_dir, state, env, task, policy, loss,
                    make_logger(logger, out_dir), progress, on_window, on_checkpoint,
                    stop_after)
    finally:
        env.close(raise_if_closed=False)


def _run(config: TrainConfig, out_dir: Path | None, state: dict[str, Any] | None,
         env: EnvBase, task: Task, policy: GibbsBoltzmannPolicy,
         loss: NGACLoss | NGACLambdaLoss | QLearningLoss, logger: Logger | None, progress: bool,
         on_window: Callable[[dict[str, float]], None] | None,
         on_checkpoint: Callable[[int], None] | None,
         stop_after: int | None) -> TrainResult:
    """The online loop of :func:`train` on a built env and agent."""
    ckpt_path = out_dir / "checkpoint.pt" if out_dir else None
    curve_path = out_dir / "curve.csv" if out_dir else None
    optimizer = None
    if config.update == "sgd":
        optimizer = (loss.make_optimizer(config.alpha_p) if config.algo == "ngac"
                     else loss.make_optimizer())
    actions = torch.zeros(config.steps, policy.action_dim, dtype=torch.int16)  # cells taken
    step, curve, elapsed = 0, [], 0.0
    rng_states, replay = None, None
    sums = {"reward": 0.0, "td_error": 0.0}  # of the current, unfinished window

    if state is not None:
        _check_resumable(ckpt_path, state, policy)
        try:
            loss.load_state_dict(state["loss"])
            if optimizer is not None and state.get("optimizer") is not None:
                optimizer.load_state_dict(state["optimizer"])
        except (RuntimeError, ValueError, KeyError, TypeError) as err:
            raise CheckpointError(f"{ckpt_path} does not fit the {config.task} {config.algo} "
                                  f"learner: {err}") from err
        rng_states = state["rng"]
        step, elapsed = int(state["step"]), float(state["seconds"])
        actions[:step] = state["actions"][:step]
        sums.update(state.get("window", {}))  # a window cut by the checkpoint goes on
        curve = _read_curve(curve_path, step)
        replay = state["actions"]
        _trim_logs(logger, step)

    def checkpoint() -> None:
        if ckpt_path is None:
            return
        # the curve first: cut between the two writes, the kept checkpoint is the older one,
        # and a resume reads the curve only up to the checkpoint's step
        _write_curve(curve_path, curve)
        payload = {
            "config": asdict(config), "step": step, "seconds": elapsed,
            "loss": loss.state_dict(),
            "optimizer": optimizer.state_dict() if optimizer is not None else None,
            "rng": {"torch": torch.get_rng_state(), "policy": policy.generator.get_state()},
            "actions": actions[:step].clone(), "window": dict(sums),
        }
        repeats = policy.repeats  # only a policy that compares states remembers one
        if repeats is not None:
            payload["repeats"] = repeats
        held = policy.held  # only a policy that holds its draws keeps them
        if held is not None:
            payload["held"] = held
        save_checkpoint(ckpt_path, payload)
        if on_checkpoint is not None:
            on_checkpoint(step)

    def saved(at: int) -> bool:  # a checkpoint is written after the step that reaches `at`
        return at % config.checkpoint_every == 0 or at == config.steps

    remaining = config.steps - step
    if stop_after is not None:
        remaining = min(remaining, stop_after)
    bar = None
    name = f"{config.task} {config.algo}"
    if progress and remaining > 0:
        from tqdm import tqdm

        bar = tqdm(total=config.steps, initial=step, desc=f"{name} (compiling kernels…)",
                   unit="step")
    start = time.perf_counter() - elapsed
    if remaining > 0:
        loop = OnlineLoop(env, policy, loss, config.alpha_p, optimizer)
        loop.start(replay)  # a resume replays the actions back to the checkpoint's state
        if rng_states is not None:
            torch.set_rng_state(rng_states["torch"])
            policy.generator.set_state(rng_states["policy"])
            try:  # absent from checkpoints older than it
                policy.repeats = state.get("repeats")
                policy.held = state.get("held")
            except ValueError as err:
                raise CheckpointError(f"{ckpt_path} does not fit the {config.task} "
                                      f"{config.algo} learner: {err}") from err
        first, n = True, config.num_envs
        iterations = remaining // n
        try:
            for i in range(iterations):
                # no draw ahead where the generators are saved or a callback may use them
                after = step + n
                called = on_window is not None and after % config.window == 0
                reward, td_error, cells = loop.step(
                    act_next=not (saved(after) or called or i == iterations - 1))
                actions[step:step + n] = cells
                step += n
                sums["reward"] += reward
                sums["td_error"] += td_error
                if step % config.window == 0:
                    row = {"step": float(step), "avg_reward": sums["reward"] / config.window,
                           "td_error": sums["td_error"] / config.window,
                           "seconds": time.perf_counter() - start}
                    curve.append(row)
                    sums.update(reward=0.0, td_error=0.0)
                    if logger is not None:
                        for key in ("avg_reward", "td_error"):
                            logger.log_scalar(key, row[key], step=step)
                    if on_window is not None:
                        on_window(row)
                    if bar is not None:
                        bar.set_postfix(avg_reward=f"{row['avg_reward']:.3f}")
                if bar is not None:
                    if first:  # the kernels are compiled: the rate (and ETA) starts from here
                        bar.reset()
                        bar.n = bar.last_print_n = step
                        bar.set_description_str(name)
                    else:
                        bar.update(n)
                first = False
                if saved(step):
                    elapsed = time.perf_counter() - start
                    checkpoint()
        finally:  # an error or Ctrl-C in the loop still closes the bar
            if bar is not None:
                bar.close()
    if bar is not None:
        bar.close()
    elapsed = time.perf_counter() - start
    if not saved(step):
        checkpoint()  # interrupted on purpose (stop_after): save where we are
    return TrainResult(config, curve, policy, loss, elapsed, out_dir)
