"""A training run's settings and their defaults: one place, read by :func:`train`, the
checkpoints and the ``rrcc train`` command (torch-free, so ``rrcc --help`` stays fast)."""

from __future__ import annotations

from dataclasses import dataclass, fields

__all__ = ["ALGOS", "CHECKPOINT_EVERY", "DEFAULTS", "HELP", "LOGGERS", "RUN_FIELDS", "UPDATES",
           "TrainConfig"]

ALGOS = ("ngac", "qlearning")
"""The learners :func:`train` knows, by the name ``TrainConfig.algo`` takes: ``"ngac"``, the
natural-gradient actor-critic of Fig. 3 (``NGACLoss`` with a ``GibbsBoltzmannPolicy``), and
``"qlearning"``, the paper's Q-learning baseline (Sec. 5.1, Eq. 10: ``QLearningLoss`` with a
``QBoltzmannPolicy``)."""
UPDATES = ("step", "sgd")
LOGGERS = ("csv", "tensorboard", "none")
CHECKPOINT_EVERY = 10_000  # steps between a run's checkpoints unless told otherwise
RUN_FIELDS = ("seed", "alpha_p", "window", "update")  # a resumed run must keep these (and steps
# may only grow: a longer run continues where the checkpoint stopped)


@dataclass
class TrainConfig:
    """Everything that defines a run (saved in its checkpoints); the defaults are those of a
    bare ``rrcc train`` (NGAC on the one-legged crawler, about a minute).

    Building one checks nothing: :meth:`check` (which :func:`train` calls) does.

    Args:
        task: the environment and its grid, a name in :data:`TASKS` (e.g. ``"crawler-2"``,
            ``"arm-8"``, or the fast toy task ``"target-2"``).
        algo: the learner, a name in :data:`ALGOS`: ``"ngac"`` or ``"qlearning"``.
        steps: decision steps to train, an int >= 1 (one update per step); a larger value
            with ``resume`` extends a run.
        seed: seeds the env, the codings and the policy's draws (and torch's global
            generator); an int in ``[0, 2**62]``.
        alpha_p: the actor's step size ``α_p``, a finite number > 0 (Sec. 5.1: 0.001, 0.0005
            or 0.00025); Q-learning ignores it.
        window: decision steps per point of the learning curve (Fig. 7-14), an int >= 1: each
            point is the mean reward per decision step over one window.
        checkpoint_every: decision steps between checkpoints, an int >= 1 (default
            ``CHECKPOINT_EVERY``, 10 000; a run also saves one at its last step).
        update: ``"step"``, the in-place update of Fig. 3, or ``"sgd"``, the same update by
            autograd and ``torch.optim.SGD`` (the same numbers, slower).

    Example:
        >>> from rrcc_torch.trainers import TrainConfig, train
        >>> config = TrainConfig(task="target-2", algo="qlearning", steps=100, window=50)
        >>> len(train(config).curve)
        2
    """

    task: str = "crawler-1"
    algo: str = "ngac"
    steps: int = 15_000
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
        from rrcc_torch.checks import as_int, as_real, as_seed
        from rrcc_torch.trainers.tasks import get_task

        get_task(self.task)
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; choose one of {ALGOS}")
        if self.update not in UPDATES:
            raise ValueError(f"unknown update {self.update!r}; choose one of {UPDATES}")
        for name in ("steps", "window", "checkpoint_every"):
            setattr(self, name, as_int(getattr(self, name), name))
        self.seed = as_seed(self.seed, optional=False)
        self.alpha_p = as_real(self.alpha_p, "alpha_p", above=0.0)


DEFAULTS = {f.name: f.default for f in fields(TrainConfig)}
# each field's help for the command line, with its unit (the default is appended there)
HELP = {
    "task": "the environment and its grid",
    "algo": "the learner",
    "steps": "decision steps to train; a larger value with --resume extends the run",
    "seed": "seeds the env, the codings and the policy's draws; an int in [0, 2**62]",
    "alpha_p": "the actor's step size α_p (NGAC; Q-learning ignores it)",
    "window": "decision steps per point of the learning curve",
    "checkpoint_every": "decision steps between checkpoints",
    "update": "'step': the in-place update of Fig. 3; 'sgd': autograd + torch.optim.SGD "
              "(the same numbers, slower)",
}
