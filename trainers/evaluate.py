"""Evaluate and load trained policies, and the pretrained checkpoints shipped with the package."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np
import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, RandomPolicy, set_exploration_type

from rrcc_torch.checks import as_int, as_seed
from rrcc_torch.policy import GibbsBoltzmannPolicy
from rrcc_torch.threads import single_thread
from rrcc_torch.trainers.checkpoint import CheckpointError, load_checkpoint, policy_state
from rrcc_torch.trainers.config import ALGOS, TrainConfig, saved_fields
from rrcc_torch.trainers.online import make_agent
from rrcc_torch.trainers.tasks import Task, get_task

__all__ = ["BASELINE_STREAM", "POLICY_STREAM", "PRETRAINED_DIR", "average_reward", "eval_seed",
           "load_policy", "load_pretrained", "pretrained_manifest", "pretrained_names",
           "shipped_name", "task_of"]

PRETRAINED_DIR = Path(__file__).parent / "pretrained"
BASELINE_STREAM, POLICY_STREAM = 1, 2  # the streams an evaluation seed is spread into


def eval_seed(seed: int, stream: int) -> int:
    """The seed of random stream ``stream`` of an evaluation seeded ``seed``: the first 64-bit
    word of NumPy's ``SeedSequence([seed, stream])`` (a hash of both).

    An evaluation seeds its env with ``seed`` itself; the uniform random baseline
    (``BASELINE_STREAM``) and a trained policy's own generator (``POLICY_STREAM``, as
    ``rrcc eval`` seeds it) draw from these derived seeds instead, so their draws never repeat
    an env's own stream seeded ``seed`` (``TargetEnv(seed=s)`` draws its targets with
    ``torch.rand`` from a generator seeded ``s``: a baseline seeded ``s`` too would point exactly
    at every target).

    Example:
        >>> from rrcc_torch.trainers.evaluate import BASELINE_STREAM, POLICY_STREAM, eval_seed
        >>> eval_seed(0, BASELINE_STREAM) == eval_seed(0, BASELINE_STREAM) != 0
        True
        >>> eval_seed(0, BASELINE_STREAM) != eval_seed(0, POLICY_STREAM)
        True
    """
    seed = as_seed(seed, optional=False)
    stream = as_int(stream, "stream", 0)
    return int(np.random.SeedSequence([seed, stream]).generate_state(1, np.uint64)[0])


def pretrained_names() -> list[str]:
    """Names of the shipped pretrained policies, ``"<task>-<algo>"``.

    Returns:
        The names, sorted: one per ``<task>-<algo>.pt`` file in ``PRETRAINED_DIR`` (the
        package's ``pretrained`` folder), each a name :func:`load_pretrained` takes.

    Example:
        >>> from rrcc_torch.trainers import pretrained_names
        >>> "arm-4-ngac" in pretrained_names()
        True
    """
    return sorted(p.stem for p in PRETRAINED_DIR.glob("*.pt"))


def load_policy(path: str | Path) -> tuple[GibbsBoltzmannPolicy, Task]:
    """A ready policy (and its task) from a checkpoint file written by the trainers.

    The policy is rebuilt as :func:`make_agent` builds it for the checkpoint's task, algorithm
    and seed (so its sampler starts from that seed) and gets the checkpoint's weights.

    Args:
        path: a checkpoint file (``str`` or ``Path``): a run's ``checkpoint.pt`` or a shipped
            pretrained policy.

    Returns:
        ``(policy, task)``: the trained policy (a ``GibbsBoltzmannPolicy``; a
        ``QBoltzmannPolicy`` for ``"qlearning"``) and the :class:`Task` it was trained on.

    Raises:
        CheckpointError: ``path`` is not a usable checkpoint (see :func:`load_checkpoint`), or
            its policy holds NaN or inf or does not fit its task.

    Example:
        >>> from rrcc_torch.trainers import load_policy
        >>> from rrcc_torch.trainers.evaluate import PRETRAINED_DIR
        >>> policy, task = load_policy(PRETRAINED_DIR / "crawler-1-ngac.pt")
        >>> task.name, task.unit
        ('crawler-1', 'cm per decision step')
    """
    payload = load_checkpoint(path)  # checks the config names a known task, algo and seed
    config = payload["config"]
    task = get_task(config["task"])
    state = policy_state(payload)
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise CheckpointError(f"{path} holds NaN or inf in the policy's {bad}: a diverged or "
                              "damaged run, not a usable policy")
    env = task.env(0)
    try:
        settings = TrainConfig(**saved_fields(config))
        policy, _ = make_agent(task, config["algo"], env, config["seed"], settings)
    finally:
        env.close()
    try:
        policy.load_state_dict(state)
    except RuntimeError as err:
        raise CheckpointError(f"{path} does not fit the {task.name} policy: {err}") from err
    return policy, task


def task_of(name: str) -> str:
    """The task a pretrained name is for: ``"crawler-4-ngac"`` and ``"crawler-4"`` give
    ``"crawler-4"``, ``"Pendulum-v1-ngac-lambda"`` and ``"Pendulum-v1"`` give ``"Pendulum-v1"``
    (a name ending in no known algo is a task name)."""
    for algo in sorted(ALGOS, key=len, reverse=True):  # "ngac-lambda" before "ngac"
        if name.endswith(f"-{algo}"):
            return name[:-len(algo) - 1]
    return name


def load_pretrained(name: str) -> GibbsBoltzmannPolicy:
    """A shipped policy by task (``"crawler-2"``: the algorithm that trained best) or by
    ``"<task>-<algo>"`` (``"crawler-2-ngac"``); :func:`pretrained_names` lists what ships
    (NGAC for every paper task, ngac-lambda for crawler-4 and Pendulum-v1; no Q-learning
    policy trained better than NGAC's).

    Args:
        name: a shipped name (``"<task>-<algo>"``) or a task name; for a task, the shipped
            policy with the highest ``train_end_reward`` in :func:`pretrained_manifest`.

    Returns:
        The trained policy, a ``GibbsBoltzmannPolicy`` (see :func:`load_policy`).

    Raises:
        ValueError: nothing ships under ``name`` (the message lists what ships).
        CheckpointError: the shipped file is damaged.

    Example:
        >>> from rrcc_torch.trainers import load_pretrained
        >>> policy = load_pretrained("arm-4")  # the same as load_pretrained("arm-4-ngac")
        >>> type(policy).__name__, policy.action_dim
        ('GibbsBoltzmannPolicy', 4)
    """
    return load_policy(PRETRAINED_DIR / f"{shipped_name(name)}.pt")[0]


def shipped_name(name: str) -> str:
    """The shipped ``"<task>-<algo>"`` that :func:`load_pretrained` loads for ``name``.

    Args:
        name: a shipped name or a task name (for a task: the shipped policy with the highest
            ``train_end_reward``).

    Returns:
        The shipped name.

    Raises:
        ValueError: nothing ships under ``name`` (the message lists what ships).

    Example:
        >>> from rrcc_torch.trainers.evaluate import shipped_name
        >>> shipped_name("arm-4")
        'arm-4-ngac'
    """
    names = pretrained_names()
    if name in names:
        return name
    matches = [n for n in names if task_of(n) == name]
    if not matches:
        raise ValueError(f"no pretrained policy {name!r}; shipped: {names}")
    manifest = pretrained_manifest()
    return max(matches, key=lambda n: manifest.get(n, {}).get("train_end_reward", 0.0))


def pretrained_manifest(folder: str | Path = PRETRAINED_DIR) -> dict:
    """Where each shipped policy came from and how it evaluated (``manifest.json`` in
    ``folder``, the package's by default); ``{}`` when there is none.

    Args:
        folder: the folder that holds ``manifest.json`` (default ``PRETRAINED_DIR``, the
            package's ``pretrained`` folder).

    Returns:
        The manifest, a dict from each shipped name (``"<task>-<algo>"``) to its record:
        ``"source"`` (the run it came from), ``"steps"`` and ``"alpha_p"`` of that run,
        ``"train_end_reward"`` (mean reward per decision step over the run's last 5 windows),
        ``"eval_reward"`` and ``"random_reward"`` (the policy's and a uniform random policy's
        average reward over ``"eval_steps"`` decision steps on seed ``"eval_seed"``); rewards
        in the task's unit (:attr:`Task.unit`). Under ``"not_shipped"``: why each policy that
        does not ship was left out. ``{}`` without ``manifest.json``.

    Raises:
        json.JSONDecodeError: ``manifest.json`` is not valid JSON.

    Example:
        >>> from rrcc_torch.trainers import pretrained_manifest
        >>> entry = pretrained_manifest()["arm-4-ngac"]
        >>> entry["eval_steps"], entry["eval_reward"] > entry["random_reward"]
        (1000, True)
        >>> pretrained_manifest("/no/such/folder")
        {}
    """
    path = Path(folder) / "manifest.json"
    return json.loads(path.read_text()) if path.is_file() else {}


@single_thread()
def average_reward(env: EnvBase, policy=None, steps: int = 1000, greedy: bool = False,
                   seed: int | None = None) -> float:
    """Average reward per decision step over ``steps`` steps (``policy=None``: uniform random).

    One rollout of ``steps`` decision steps from ``env``'s reset; an episode that ends (an arm
    at its goal) is reset and the rollout goes on, so every step counts.

    Args:
        env: the env to evaluate in (a TorchRL ``EnvBase``, e.g. ``task.env(seed)``); it is
            not closed.
        policy (GibbsBoltzmannPolicy | None): the policy (e.g. from :func:`load_pretrained`;
            any TorchRL policy that writes ``"action"``), or None for TorchRL's
            ``RandomPolicy``, uniform over ``env.action_spec``.
        steps: decision steps, an int >= 1.
        greedy: act with ``ExplorationType.DETERMINISTIC`` (the policy's most likely action)
            instead of sampling (``RANDOM``).
        seed: None or an int in ``[0, 2**62]``. It seeds the draws of the uniform random
            policy (TorchRL's ``RandomPolicy`` draws from torch's global generator, which is
            restored afterwards) with ``eval_seed(seed, BASELINE_STREAM)``, not ``seed``
            itself, so that they cannot repeat the stream of an env seeded ``seed`` (the same
            ``seed`` gives the same draws); without it they continue the global generator.
            ``seed`` leaves a policy's own generator alone (``rrcc eval`` seeds it with
            ``eval_seed(seed, POLICY_STREAM)``).

    Returns:
        The summed reward divided by ``steps``, in the task's unit (crawler: cm per decision
        step; arm: goals reached per decision step).

    Raises:
        ValueError: ``steps`` is not an int >= 1, or ``seed`` is out of range.

    Example:
        >>> from rrcc_torch.trainers import average_reward, get_task, load_pretrained
        >>> env = get_task("arm-4").env(seed=0)
        >>> average_reward(env, load_pretrained("arm-4"), steps=30, greedy=True)  # 1 goal / 3
        0.333...
        >>> average_reward(env, steps=300, seed=0) < 0.05  # uniform random
        True
        >>> env.close()
    """
    steps = as_int(steps, "steps")
    seed = as_seed(seed)
    policy = policy if policy is not None else RandomPolicy(env.action_spec)
    mode = ExplorationType.DETERMINISTIC if greedy else ExplorationType.RANDOM
    own_draws = torch.random.fork_rng() if seed is not None else contextlib.nullcontext()
    with own_draws, torch.no_grad(), set_exploration_type(mode):
        if seed is not None:
            torch.manual_seed(eval_seed(seed, BASELINE_STREAM))
        rollout = env.rollout(steps, policy, break_when_any_done=False)
    return rollout["next", "reward"].sum().item() / steps
