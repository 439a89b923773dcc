"""A training run's settings and their defaults: one place, read by :func:`train`, the
checkpoints and the ``rrcc train`` command (torch-free, so ``rrcc --help`` stays fast)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

__all__ = ["ALGOS", "ALGO_DEFAULTS", "CHECKPOINT_EVERY", "DEFAULTS", "HELP", "LOGGERS",
           "RUN_FIELDS", "UPDATES", "TrainConfig", "resolve_settings", "saved_fields"]

ALGOS = ("ngac", "qlearning", "ngac-lambda")
"""The learners :func:`train` knows, by the name ``TrainConfig.algo`` takes: ``"ngac"``, the
natural-gradient actor-critic of Fig. 3 (``NGACLoss`` with a ``GibbsBoltzmannPolicy``),
``"qlearning"``, the paper's Q-learning baseline (Sec. 5.1, Eq. 10: ``QLearningLoss`` with a
``QBoltzmannPolicy``), and ``"ngac-lambda"``, the recommended learner beyond the paper
(``NGACLambdaLoss`` with a ``GibbsBoltzmannPolicy``: compatible features, traces, reward
scaling and a target entropy)."""
_PAPER = {"n_state_features": 200, "state_activation": 0.1, "gamma": 0.9, "v_init": 20.0,
          "lmbda": 0.0, "target_entropy": None, "normalize_reward": False, "entropy_anneal": 0.0,
          "uniform_on_repeat": 0, "repeat_of": "coding", "noise_hold": 1}
ALGO_DEFAULTS = {
    "ngac": _PAPER,
    "qlearning": _PAPER,
    # target_entropy, lmbda, entropy_anneal, the uniform action after a step that moved
    # nothing and the held draws chosen on Pendulum-v1 and arm-8
    # (benchmarks/search_ngac_lambda.py, docs/learners.md), frozen
    "ngac-lambda": {"n_state_features": 1000, "state_activation": 0.05, "gamma": 0.98,
                    "v_init": 0.0, "lmbda": 0.7, "target_entropy": 0.2,
                    "normalize_reward": True, "entropy_anneal": 25_000.0,
                    "uniform_on_repeat": 1, "repeat_of": "observation",
                    "noise_hold": 16},
}
"""The settings whose default depends on the learner: a ``TrainConfig`` field left at None
takes its algo's value here (the paper's for ``"ngac"`` and ``"qlearning"``)."""
UPDATES = ("step", "sgd")
LOGGERS = ("csv", "tensorboard", "none")
CHECKPOINT_EVERY = 10_000  # steps between a run's checkpoints unless told otherwise
# what a resumed run keeps (steps may only grow)
RUN_FIELDS = ("seed", "alpha_p", "window", "update", "cells", "n_state_features",
              "n_action_features", "sweeps", "gamma", "alpha", "v_init", "temperature",
              "warmup_steps", "num_envs", "lmbda", "trace", "edges", "state_activation",
              "target_entropy", "normalize_reward", "trace_cutoff", "true_online",
              "average_reward_step", "entropy_anneal", "axis_choices", "epsilon",
              "uniform_on_repeat", "repeat_of", "noise_hold")


@dataclass
class TrainConfig:
    """Everything that defines a run (saved in its checkpoints); the defaults are those of a
    bare ``rrcc train`` (NGAC on the one-legged crawler, about a minute).

    Building one checks nothing: :meth:`check` (which :func:`train` calls) does, and fills
    the fields left at None whose default depends on ``algo`` from :data:`ALGO_DEFAULTS`.

    Args:
        task: the environment and its grid, a name in :data:`TASKS` (e.g. ``"crawler-2"``,
            ``"arm-8"``, or the fast toy task ``"target-2"``).
        algo: the learner, a name in :data:`ALGOS`: ``"ngac"``, ``"qlearning"`` or
            ``"ngac-lambda"``.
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
        cells: the action grid's cells per axis (and the state coding's for bounded
            entries), an int >= 1, or one per action axis (a tuple; the state coding then takes
            the largest); ``None``: the task's (the paper's 100 or 10; 20 on a gymnasium env).
        n_state_features: ``T_s``, rectangles of the state coding, an int >= 1; ``None``:
            the algo's (:data:`ALGO_DEFAULTS`: 200, 1000 for ``"ngac-lambda"``).
        n_action_features: ``T_a``, rectangles of the action coding, an int >= 1.
        sweeps: Gibbs scans per action, an int >= 1; ``None``: ``5 D`` (Sec. 5.1).
        gamma: the discount ``γ``, in ``[0, 1]``; ``None``: the algo's (0.9, 0.98 for
            ``"ngac-lambda"``).
        alpha: the critic's (and advantage's) step size ``α``, a number > 0.
        v_init: NGAC's initial state value ``V`` (Q-learning's initial ``Q``), finite;
            ``None``: the algo's (20, 0 for ``"ngac-lambda"``, whose rewards are scaled).
        temperature: Q-learning's Boltzmann temperature ``T`` (Eq. 10), a number > 0; NGAC
            ignores it.
        warmup_steps: random decision steps that size the box of observation entries the
            env leaves unbounded (``GibbsBoltzmannPolicy.from_env``), an int >= 1.
        num_envs: envs stepped together, an int >= 1: each loop step takes one decision
            step in each and updates on their transitions one after another (the paper's
            setting is 1). ``steps``, ``window`` and ``checkpoint_every`` count transitions
            over all envs, so they must be multiples of it.
        lmbda: NGAC(λ)'s ``λ`` in ``[0, 1]`` (:class:`~rrcc_torch.NGACLoss`): eligibility
            traces for the critic and the advantage weights; 0 is the paper's NGAC exactly.
            Q-learning ignores it. ``None``: the algo's (0, 0.7 for ``"ngac-lambda"``).
        trace: how an active feature enters its NGAC(λ) trace: ``"replacing"`` or
            ``"accumulating"``.
        edges: where the codings' rectangles may start at the box's edges: ``"inside"`` (the
            paper's) or ``"even"`` (every cell equally often inside a rectangle; see
            :class:`~rrcc_torch.RectangularCoarseCoding`).
        state_activation: the state coding's expected activation, in ``(0, 1)`` (the action
            coding keeps 0.1); ``None``: the algo's (0.1, 0.05 for ``"ngac-lambda"``).
        target_entropy: ``"ngac-lambda"``'s target collision entropy, a fraction of the
            largest in ``(0, 1]`` (:class:`~rrcc_torch.NGACLambdaLoss`); ``None``: the
            algo's (0.2; the others have none and ignore it). Pass ``0`` to keep its
            temperature fixed.
        normalize_reward: ``"ngac-lambda"``: divide rewards by their running standard
            deviation; ``None``: the algo's (on; the others ignore it).
        trace_cutoff: ``"ngac-lambda"``: a rectangle leaves the traces once ``(γλ)^k`` of its
            last visit ``k`` steps ago falls below this, in ``[0, 1)``; 0 keeps every trace.
            Defaults to ``0.01``.
        true_online: ``"ngac-lambda"``: a true-online TD(λ) critic (dutch traces) instead of
            TD(λ) with replacing traces. Defaults to ``False``.
        average_reward_step: ``"ngac-lambda"``: the step ``η`` of the average reward ``R̄``
            subtracted from every reward (differential TD error; with ``gamma=1`` the
            average-reward formulation), in ``[0, 1]``; 0 keeps ``R̄ = 0``. Defaults to ``0``.
        entropy_anneal: ``"ngac-lambda"``: the time constant ``τ`` (transitions) over which
            its target entropy falls from 1 (uniform) to ``target_entropy``, a number >= 0; 0
            holds the target from the start; ``None``: the algo's (:data:`ALGO_DEFAULTS`).
        axis_choices: ``"ngac-lambda"``: a floor ``k`` under its target entropy: the policy
            keeps at least ``D log k`` nats, about ``k`` likely values on each of the ``D``
            action axes, a number >= 1; 1: no floor. Defaults to ``1``.
        epsilon: the probability that a sampled action is a uniformly random cell instead of
            the policy's draw, in ``[0, 1]`` (greedy actions are never mixed). Defaults to
            ``0``.
        uniform_on_repeat: ``k``, an int >= 0: a sampled action is also a uniformly random
            cell once its state (see ``repeat_of``) has repeated the previous sample's ``k``
            times in a row; 0: never (``True``/``False`` read as 1/0). ``None``: the algo's
            (:data:`ALGO_DEFAULTS`: 0; 1 for ``"ngac-lambda"``).
        repeat_of: what must repeat for ``uniform_on_repeat``: ``"coding"`` (the state's
            active features) or ``"observation"`` (the observation itself, exactly).
            ``None``: the algo's (:data:`ALGO_DEFAULTS`: ``"coding"``; ``"observation"`` for
            ``"ngac-lambda"``).
        noise_hold: ``k``, an int >= 1: the random numbers of a sampled action's Gibbs draw
            are drawn anew every ``k``-th sampled action of each env and held in between
            (temporally correlated exploration; each action still a draw of the policy; with
            ``num_envs`` N a hold spans ``k N`` of the ``steps``); 1: drawn at every step.
            ``None``: the algo's (:data:`ALGO_DEFAULTS`: 1; 16 for ``"ngac-lambda"``).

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
    # the learner's settings (the paper's by default, Sec. 5.1)
    cells: int | tuple[int, ...] | None = None  # action grid cells (per axis); None: the task's
    n_state_features: int | None = None  # None: the algo's (ALGO_DEFAULTS)
    n_action_features: int = 200
    sweeps: int | None = None  # Gibbs scans per action; None: 5 D
    gamma: float | None = None
    alpha: float = 0.2
    v_init: float | None = None  # NGAC's initial V (Q-learning's initial Q)
    temperature: float = 0.4  # Q-learning's Boltzmann temperature (Eq. 10)
    warmup_steps: int = 1000  # random steps that size unbounded observations (from_env)
    num_envs: int = 1  # envs stepped together; their transitions update in turn
    lmbda: float | None = None  # NGAC(λ)'s trace decay; 0: the paper's NGAC
    trace: str = "replacing"  # how an active feature enters its trace
    edges: str = "inside"  # rectangles wholly inside the box (the paper's), or "even"
    state_activation: float | None = None  # the state coding's expected activation
    target_entropy: float | None = None  # ngac-lambda's, a fraction of log(cells); 0: off
    normalize_reward: bool | None = None  # ngac-lambda: rewards over their running std
    trace_cutoff: float = 0.01  # ngac-lambda: (γλ)^k below which a rectangle leaves the traces
    true_online: bool = False  # ngac-lambda: a true-online TD(λ) critic
    average_reward_step: float = 0.0  # ngac-lambda: η of the average reward R̄; 0: off
    entropy_anneal: float | None = None  # ngac-lambda: τ of the target's fall from 1; 0: off
    axis_choices: float = 1.0  # ngac-lambda: the target's floor, k likely values per axis
    epsilon: float = 0.0  # the chance of a uniformly random action instead of a draw
    uniform_on_repeat: int | None = None  # a uniform action after k repeats of the state
    repeat_of: str | None = None  # what must repeat: the coded state or the observation
    noise_hold: int | None = None  # actions per env over which a sample's Gibbs draws are held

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
        from rrcc_torch.checks import as_cells, as_flag, as_int, as_real, as_repeats, as_seed
        from rrcc_torch.trainers.tasks import get_task

        get_task(self.task)
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; choose one of {ALGOS}")
        filled = resolve_settings(asdict(self))
        for name in ALGO_DEFAULTS[self.algo]:
            setattr(self, name, filled[name])
        if self.update not in UPDATES:
            raise ValueError(f"unknown update {self.update!r}; choose one of {UPDATES}")
        for name in ("steps", "window", "checkpoint_every", "n_state_features",
                     "n_action_features", "warmup_steps", "num_envs"):
            setattr(self, name, as_int(getattr(self, name), name))
        off = [name for name in ("steps", "window", "checkpoint_every")
               if getattr(self, name) % self.num_envs]
        if off:  # all of them at once, so that one fix is enough
            names = " and ".join(filter(None, [", ".join(off[:-1]), off[-1]]))
            got = ", ".join(f"{name} {getattr(self, name)}" for name in off)
            raise ValueError(f"{names} must be a multiple of num_envs={self.num_envs} (each "
                             f"counts transitions over all envs), got {got}")
        if self.cells is not None:
            self.cells = as_cells(self.cells)
        if self.sweeps is not None:
            self.sweeps = as_int(self.sweeps, "sweeps")
        self.seed = as_seed(self.seed, optional=False)
        self.alpha_p = as_real(self.alpha_p, "alpha_p", above=0.0)
        self.gamma = as_real(self.gamma, "gamma", at_least=0.0, at_most=1.0)
        self.alpha = as_real(self.alpha, "alpha", above=0.0)
        self.v_init = as_real(self.v_init, "v_init")
        self.temperature = as_real(self.temperature, "temperature", above=0.0)
        self.lmbda = as_real(self.lmbda, "lmbda", at_least=0.0, at_most=1.0)
        self.state_activation = as_real(self.state_activation, "state_activation", above=0.0,
                                        below=1.0)
        if self.target_entropy is not None:
            self.target_entropy = as_real(self.target_entropy, "target_entropy",
                                          at_least=0.0, at_most=1.0)
        if self.normalize_reward is not None:
            self.normalize_reward = as_flag(self.normalize_reward, "normalize_reward")
        self.trace_cutoff = as_real(self.trace_cutoff, "trace_cutoff", at_least=0.0,
                                    below=1.0)
        self.true_online = as_flag(self.true_online, "true_online")
        self.entropy_anneal = as_real(self.entropy_anneal, "entropy_anneal", at_least=0.0)
        self.average_reward_step = as_real(self.average_reward_step, "average_reward_step",
                                           at_least=0.0, at_most=1.0)
        self.axis_choices = as_real(self.axis_choices, "axis_choices", at_least=1.0)
        self.epsilon = as_real(self.epsilon, "epsilon", at_least=0.0, at_most=1.0)
        self.uniform_on_repeat = as_repeats(self.uniform_on_repeat)
        self.noise_hold = as_int(self.noise_hold, "noise_hold")
        if self.algo == "ngac-lambda" and self.true_online and self.num_envs > 1:
            raise ValueError("true_online needs num_envs=1: the envs' transitions share one "
                             "critic trace and its V_old")
        if self.algo == "ngac-lambda" and self.update != "step":
            raise ValueError("algo 'ngac-lambda' learns by its in-place update only: "
                             "update must be 'step'")
        if self.algo == "ngac" and self.update == "sgd" and self.lmbda:
            raise ValueError(f"update 'sgd' trains NGAC by the autograd losses of Fig. 3, "
                             f"which have no traces: lmbda={self.lmbda} needs update 'step'")
        from rrcc_torch.ngac import TRACES

        if self.trace not in TRACES:
            raise ValueError(f"unknown trace {self.trace!r}; choose one of {list(TRACES)}")
        from rrcc_torch.coding import EDGES

        if self.edges not in EDGES:
            raise ValueError(f"unknown edges {self.edges!r}; choose one of {list(EDGES)}")
        from rrcc_torch.policy import REPEAT_OF

        if self.repeat_of not in REPEAT_OF:
            raise ValueError(f"unknown repeat_of {self.repeat_of!r}; choose one of "
                             f"{list(REPEAT_OF)}")


DEFAULTS = {f.name: f.default for f in fields(TrainConfig)}


# what a run had before each of these fields existed: a saved config without one ran so
FIELDS_BEFORE = {"entropy_anneal": 0.0, "epsilon": 0.0, "uniform_on_repeat": 0,
                 "repeat_of": "coding", "noise_hold": 1}


def saved_fields(saved: dict) -> dict:
    """The ``TrainConfig`` fields of a config a checkpoint or a pretrained file saved (other keys
    dropped), with each field it predates at the value its run had then
    (:data:`FIELDS_BEFORE`), not at today's default.

    Example:
        >>> from rrcc_torch.trainers.config import saved_fields
        >>> saved_fields({"algo": "ngac-lambda", "seed": 0, "steps": 1000})["uniform_on_repeat"]
        0
    """
    known = {k: v for k, v in saved.items() if k in DEFAULTS}
    return {**{k: v for k, v in FIELDS_BEFORE.items() if k not in known}, **known}


def resolve_settings(settings: dict) -> dict:
    """``settings`` (some ``TrainConfig`` fields, as a checkpoint or a sweep stores them) with
    every other field at its default, and those left at None whose default depends on the
    algo at its algo's (:data:`ALGO_DEFAULTS`; an unknown algo: the paper's).

    Example:
        >>> from rrcc_torch.trainers.config import resolve_settings
        >>> resolve_settings({"algo": "ngac-lambda"})["gamma"]
        0.98
    """
    full = {**DEFAULTS, **settings}
    for name, value in ALGO_DEFAULTS.get(full["algo"], _PAPER).items():
        if full[name] is None:
            full[name] = value
    return full
# each field's help for the command line, with its unit (the default is appended there)
HELP = {
    "task": "the environment and its grid: a paper task, target-2, or a gymnasium id such as "
            "Pendulum-v1 (also --env)",
    "algo": "the learner",
    "steps": "decision steps to train; a larger value with --resume extends the run",
    "seed": "seeds the env, the codings and the policy's draws; an int in [0, 2**62]",
    "alpha_p": "the actor's step size α_p (NGAC; Q-learning ignores it)",
    "window": "decision steps per point of the learning curve",
    "checkpoint_every": "decision steps between checkpoints",
    "update": "'step': the in-place update of Fig. 3; 'sgd': autograd + torch.optim.SGD "
              "(the same numbers, slower)",
    "cells": "action grid cells per axis, one number or one per action axis (10,20,20); "
             "state cells of bounded entries: the largest; default the task's: 100 or 10 on "
             "the paper's tasks, 20 on a gymnasium env",
    "n_state_features": "rectangles of the state coding (T_s); default the algo's: 200, 1000 "
                        "for ngac-lambda",
    "n_action_features": "rectangles of the action coding (T_a)",
    "sweeps": "Gibbs scans per action; default 5 x the action dimension",
    "gamma": "the discount γ, in [0, 1]; default the algo's: 0.9, 0.98 for ngac-lambda",
    "alpha": "the critic's step size α (value units per step)",
    "v_init": "NGAC's initial state value V (Q-learning's initial Q), in reward units; "
              "default the algo's: 20, 0 for ngac-lambda",
    "temperature": "Q-learning's Boltzmann temperature T (Eq. 10)",
    "warmup_steps": "random decision steps that size observations the env leaves unbounded",
    "num_envs": "envs stepped together, their transitions learned from in turn (steps, "
                "window and checkpoint_every count transitions over all envs)",
    "lmbda": "NGAC(λ)'s trace decay λ in [0, 1]; 0: the paper's NGAC (Q-learning ignores it); "
             "default the algo's: 0, 0.7 for ngac-lambda",
    "trace": "how an active feature enters its NGAC(λ) trace",
    "edges": "where rectangles may start at the box's edges: inside (the paper's: edge cells "
             "lie in half as many) or even (every cell equally often)",
    "state_activation": "the state coding's expected activation in (0, 1); default the algo's: "
                        "0.1, 0.05 for ngac-lambda",
    "target_entropy": "ngac-lambda's target collision entropy, a fraction of log(cells) in "
                      "[0, 1]; 0 keeps its temperature fixed; default 0.2",
    "normalize_reward": "ngac-lambda: divide rewards by their running std (1 or 0); default 1",
    "trace_cutoff": "ngac-lambda: a rectangle leaves the traces once (γλ)^k of its last visit "
                    "k steps ago falls below this, in [0, 1); 0 keeps every trace",
    "true_online": "ngac-lambda: a true-online TD(λ) critic, dutch traces (1 or 0)",
    "average_reward_step": "ngac-lambda: the step η of the average reward subtracted from "
                           "every reward, in [0, 1]; with --gamma 1 the average-reward "
                           "formulation; 0: off",
    "entropy_anneal": "ngac-lambda: the time constant (transitions) over which its target "
                      "entropy falls from 1 (uniform) to --target-entropy; 0: held from the "
                      "start; default 25000",
    "axis_choices": "ngac-lambda: a floor k under its target entropy, about k likely values "
                    "on each action axis (D log k nats), a number >= 1; 1: no floor",
    "epsilon": "the probability that a sampled action is a uniformly random cell instead of "
               "the policy's draw, in [0, 1]; greedy actions are never mixed",
    "uniform_on_repeat": "k: a sampled action is also a uniformly random cell once its "
                         "state (--repeat-of) has repeated the previous sample's k times in a "
                         "row, an int >= 0; 0: never; default the algo's: 0, 1 for "
                         "ngac-lambda",
    "repeat_of": "what must repeat for --uniform-on-repeat: the state's coding, or the "
                 "observation itself, exactly (a step after which nothing moved); "
                 "default the algo's: coding, observation for ngac-lambda",
    "noise_hold": "k: a sampled action's Gibbs draws (its random numbers) are drawn anew "
                  "every k-th action of each env and held in between: temporally correlated "
                  "exploration, each action still a draw of the policy; an int >= 1; 1: "
                  "every step; "
                  "default the algo's: 1, 16 for ngac-lambda",
}
