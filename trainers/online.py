"""Online training: one update per decision step (the paper's setting), on a TorchRL collector.

Read top to bottom: build the env and the agent, restore a checkpoint if asked, then loop over
the collector's one-frame batches, update, log window averages, checkpoint.

Resuming is exact: a checkpoint holds the agent, the optimiser, the RNG states and the action
cells taken so far. The env is rebuilt from its seed and the actions are replayed into it
(PyBullet cannot restore contact caches from a file, so replay is the only exact way back to the
same physical state), then the collector starts from that state.
"""

from __future__ import annotations

import csv
import math
import numbers
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from torchrl.record.loggers import Logger

from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss, QBoltzmannPolicy, QLearningLoss
from rrcc_torch._checks import as_flag, as_int, as_real, as_seed
from rrcc_torch._threads import single_thread
from rrcc_torch.trainers.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from rrcc_torch.trainers.tasks import Task, get_task

__all__ = ["ALGOS", "LOGGERS", "ResumeError", "TrainConfig", "TrainResult", "has_tensorboard",
           "make_agent", "make_logger", "online_collector", "train"]

ALGOS = ("ngac", "qlearning")
UPDATES = ("step", "sgd")
LOGGERS = ("csv", "tensorboard", "none")
CURVE_FIELDS = ["step", "avg_reward", "td_error", "seconds"]
RUN_FIELDS = ("seed", "alpha_p", "window", "update")  # a resumed run must keep these (and steps
# may only grow: a longer run continues where the checkpoint stopped)


class ResumeError(ValueError):
    """A checkpoint that cannot continue this run: other settings, or already past ``steps``.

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


CHECKPOINT_EVERY = 10_000  # steps between a run's checkpoints unless told otherwise


@dataclass
class TrainConfig:
    """Everything that defines a run (saved in its checkpoints).

    Example:
        >>> from rrcc_torch.trainers import TrainConfig, train
        >>> config = TrainConfig(task="target-2", algo="qlearning", steps=100, window=50)
        >>> len(train(config).curve)
        2
    """

    task: str = "crawler-2"
    algo: str = "ngac"
    steps: int = 20_000
    seed: int = 0
    alpha_p: float = 0.001  # the actor's step (Sec. 5.1: 0.001, 0.0005 or 0.00025)
    window: int = 1000  # decision steps per point of the learning curve (Fig. 7-14)
    checkpoint_every: int = CHECKPOINT_EVERY
    update: str = "step"  # "step": in-place Fig. 3; "sgd": autograd + torch.optim.SGD (identical)

    def check(self) -> None:
        """Raise ``ValueError`` naming the first bad field.

        ``steps``, ``window`` and ``checkpoint_every``: ints >= 1; ``seed``: an int in
        ``[0, 2**62]``; ``alpha_p``: a finite number > 0. NumPy numbers are accepted and stored
        as Python ones (so that checkpoints stay loadable with ``weights_only=True``).

        Example:
            >>> from rrcc_torch.trainers import TrainConfig
            >>> TrainConfig(window=2.5).check()
            Traceback (most recent call last):
            ...
            ValueError: window must be an int >= 1, got 2.5
        """
        get_task(self.task)
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; choose one of {ALGOS}")
        if self.update not in UPDATES:
            raise ValueError(f"unknown update {self.update!r}; choose one of {UPDATES}")
        for name in ("steps", "window", "checkpoint_every"):
            setattr(self, name, as_int(getattr(self, name), name))
        self.seed = as_seed(self.seed, optional=False)
        self.alpha_p = as_real(self.alpha_p, "alpha_p", above=0.0)


@dataclass
class TrainResult:
    """What :func:`train` returns: the config, the curve, the trained policy and loss.

    Example:
        >>> from rrcc_torch.trainers import train
        >>> result = train(task="target-2", steps=100, window=100)
        >>> result.curve[0]["step"], type(result.policy).__name__
        (100.0, 'GibbsBoltzmannPolicy')
    """

    config: TrainConfig
    curve: list[dict[str, float]]  # one row per window
    policy: GibbsBoltzmannPolicy
    loss: NGACLoss | QLearningLoss
    seconds: float
    out: Path | None


def make_agent(task: Task, algo: str, env: EnvBase, seed: int | None
               ) -> tuple[GibbsBoltzmannPolicy, NGACLoss | QLearningLoss]:
    """The paper's agent for ``task``: 200 + 200 rectangles, 5 × D sweeps, γ 0.9, α 0.2."""
    if algo == "ngac":
        policy = GibbsBoltzmannPolicy.from_specs(env.observation_spec, env.action_spec,
                                                 cells=task.cells, seed=seed)
        return policy, NGACLoss(policy)
    if algo == "qlearning":
        policy = QBoltzmannPolicy.from_specs(env.observation_spec, env.action_spec,
                                             cells=task.cells, seed=seed)
        return policy, QLearningLoss(policy)
    raise ValueError(f"unknown algo {algo!r}; choose one of {ALGOS}")


def make_logger(logger: Logger | str | None, out: str | Path | None) -> Logger | None:
    """``logger`` as train() uses it: a TorchRL ``Logger`` or None as given, or one of
    ``LOGGERS`` by name (``"csv"`` / ``"tensorboard"`` write under ``out/logs``)."""
    if logger is None or isinstance(logger, Logger):
        return logger
    if not isinstance(logger, str) or logger not in LOGGERS:
        raise ValueError(f"logger must be a torchrl Logger, None or one of {LOGGERS}, "
                         f"got {logger!r}")
    if logger == "none":
        return None
    if out is None:
        raise ValueError(f"logger={logger!r} writes under out/logs; give out= too")
    if logger == "tensorboard" and not has_tensorboard():
        raise ImportError("logger='tensorboard' needs the tensorboard package: "
                          "pip install tensorboard (or use logger='csv')")
    from torchrl.record.loggers import get_logger

    return get_logger(logger, logger_name=str(Path(out) / "logs"), experiment_name="train")


def has_tensorboard() -> bool:
    """Whether ``torch.utils.tensorboard`` (which needs the ``tensorboard`` package) imports."""
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError:
        return False
    return True


def online_collector(env: EnvBase, policy: Any, total_frames: int = -1) -> Collector:
    """TorchRL's ``Collector`` yielding one transition per iteration, as online training needs.

    It skips what one-frame batches do not use: trajectory ids (``track_traj_ids=False``) and a
    fresh copy of every batch (``return_same_td=True``: read a batch before the next one comes).
    Together about 15 % of a random crawler-4 step through the collector (docs/benchmarks.md).
    """
    return Collector(env, policy, frames_per_batch=1, total_frames=total_frames,
                     auto_register_policy_transforms=False, track_traj_ids=False,
                     return_same_td=True)


def _replay(env: EnvBase, policy: GibbsBoltzmannPolicy, cells: torch.Tensor) -> None:
    """Drive a fresh env through the logged actions, as the collector did, and hold it there."""
    if not hasattr(env, "hold_next_reset"):
        raise ValueError(f"{type(env).__name__} cannot be resumed: it has no hold_next_reset()")
    td = env.reset()
    for row in cells.long():
        td.set("action", policy.action_coding.cell_centres(row, check=False))
        _, td = env.step_and_maybe_reset(td)
    env.hold_next_reset()  # the collector's first reset returns this state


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
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CURVE_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)


@single_thread()  # small tensors; a thread pool only loses, badly so on busy cores
def train(
    config: TrainConfig | None = None,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    logger: Logger | str | None = None,
    progress: bool = False,
    on_window: Callable[[dict[str, float]], None] | None = None,
    stop_after: int | None = None,
    **overrides: Any,
) -> TrainResult:
    """Train online for ``config.steps`` decision steps; keyword overrides patch the config.

    ``logger``: a TorchRL ``Logger``, or ``"csv"`` / ``"tensorboard"`` (written under
    ``out/logs``), gets each window's ``avg_reward`` and ``td_error``.
    ``out`` (optional) receives ``checkpoint.pt`` (every ``checkpoint_every`` steps and at the
    end) and ``curve.csv`` (one row per whole window: none if ``steps < window``);
    ``resume=True`` (which needs ``out``) continues the run found there (same
    seed, ``alpha_p``, ``window`` and ``update``; ``steps`` at least the checkpoint's step, so a
    finished run can be extended). ``stop_after``
    ends this call after that many steps of this call, as an interruption would (tests). The
    run uses one intra-op thread (its tensors are small) and restores the caller's setting.
    Bad settings (see :meth:`TrainConfig.check`) raise before any env is built, as do a
    ``resume`` or ``progress`` that is not True or False, an ``on_window`` that is not callable
    (or None) and a ``stop_after`` that is not an int >= 1 (or None). A checkpoint that cannot
    be resumed (damaged, truncated, a shipped pretrained file) raises ``CheckpointError``.

    Example:
        >>> from rrcc_torch.trainers import train
        >>> result = train(task="target-2", algo="ngac", steps=200, seed=0, window=100)
        >>> [row["step"] for row in result.curve]
        [100.0, 200.0]
    """
    config = TrainConfig(**{**asdict(config or TrainConfig()), **overrides})
    config.check()
    resume, progress = as_flag(resume, "resume"), as_flag(progress, "progress")
    if on_window is not None and not callable(on_window):
        raise ValueError(f"on_window must be a callable taking each window's row, or None, got "
                         f"{on_window!r}")
    if stop_after is not None:
        stop_after = as_int(stop_after, "stop_after")
    if resume and out is None:
        raise ValueError("resume needs out=<the run's folder> (the checkpoint.pt to continue); "
                         "without out= there is nothing to resume")
    logger = make_logger(logger, out)
    task = get_task(config.task)
    out_dir = Path(out) if out is not None else None
    ckpt_path = out_dir / "checkpoint.pt" if out_dir else None
    curve_path = out_dir / "curve.csv" if out_dir else None

    torch.manual_seed(config.seed)
    env = task.env(config.seed)
    policy, loss = make_agent(task, config.algo, env, config.seed)
    optimizer = None
    if config.update == "sgd":
        optimizer = (loss.make_optimizer(config.alpha_p) if config.algo == "ngac"
                     else loss.make_optimizer())
    actions = torch.zeros(config.steps, policy.action_dim, dtype=torch.int16)  # cells taken
    step, curve, elapsed = 0, [], 0.0
    rng_states, replay = None, None
    sums = {"reward": 0.0, "td_error": 0.0}  # of the current, unfinished window

    if resume and ckpt_path is not None and ckpt_path.is_file():
        state = load_checkpoint(ckpt_path, task=config.task, algo=config.algo)
        _check_resumable(ckpt_path, state, policy)
        saved = state["config"]
        changed = [f"{key} {saved.get(key)!r} -> {getattr(config, key)!r}" for key in RUN_FIELDS
                   if saved.get(key) != getattr(config, key)]
        if changed:
            raise ResumeError(f"{ckpt_path} was trained with other settings ({', '.join(changed)});"
                             " resume with the same ones or train into another --out")
        if int(state["step"]) > config.steps:
            raise ResumeError(f"{ckpt_path} is already at step {int(state['step'])}, past "
                             f"steps={config.steps}; resume with steps >= {int(state['step'])}")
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

    def checkpoint() -> None:
        if ckpt_path is None:
            return
        save_checkpoint(ckpt_path, {
            "config": asdict(config), "step": step, "seconds": elapsed,
            "loss": loss.state_dict(),
            "optimizer": optimizer.state_dict() if optimizer is not None else None,
            "rng": {"torch": torch.get_rng_state(), "policy": policy.generator.get_state()},
            "actions": actions[:step].clone(), "window": dict(sums),
        })
        _write_curve(curve_path, curve)

    remaining = config.steps - step
    if stop_after is not None:
        remaining = min(remaining, stop_after)
    if replay is not None and remaining > 0:  # back to the checkpoint's physical state
        _replay(env, policy, replay)
    bar = None
    if progress and remaining > 0:
        from tqdm import tqdm

        bar = tqdm(total=config.steps, initial=step, desc=f"{config.task} {config.algo}",
                   unit="step")
    start = time.perf_counter() - elapsed
    if remaining > 0:
        collector = online_collector(env, policy, remaining)
        if rng_states is not None:  # after the collector's set-up, which runs the policy once
            torch.set_rng_state(rng_states["torch"])
            policy.generator.set_state(rng_states["policy"])
        for batch in collector:
            stats = _update(loss, optimizer, batch, config)
            actions[step] = batch["action_cells"].reshape(-1)
            step += 1
            sums["reward"] += float(batch["next", "reward"].sum())
            sums["td_error"] += float(stats["td_error"])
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
                bar.update(1)
            if step % config.checkpoint_every == 0 or step == config.steps:
                elapsed = time.perf_counter() - start
                checkpoint()
        collector.shutdown()
    if bar is not None:
        bar.close()
    elapsed = time.perf_counter() - start
    if step % config.checkpoint_every != 0 and step != config.steps:
        checkpoint()  # interrupted on purpose (stop_after): save where we are
    env.close()
    return TrainResult(config, curve, policy, loss, elapsed, out_dir)


def _update(loss: NGACLoss | QLearningLoss, optimizer: torch.optim.Optimizer | None,
            batch: TensorDictBase, config: TrainConfig) -> TensorDictBase:
    """One update of Fig. 3 (NGAC) or of Q-learning on one transition."""
    if optimizer is None:
        return loss.step(batch, config.alpha_p) if config.algo == "ngac" else loss.step(batch)
    out = loss(batch)
    optimizer.zero_grad()
    sum(value for key, value in out.items() if key.startswith("loss_")).backward()
    optimizer.step()
    return out
