"""Evaluate and load trained policies, and the pretrained checkpoints shipped with the package."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, RandomPolicy, set_exploration_type

from rrcc_torch._checks import as_int, as_seed
from rrcc_torch._threads import single_thread
from rrcc_torch.policy import GibbsBoltzmannPolicy
from rrcc_torch.trainers.checkpoint import CheckpointError, load_checkpoint, policy_state
from rrcc_torch.trainers.online import make_agent
from rrcc_torch.trainers.tasks import TASKS, Task, get_task

__all__ = ["PRETRAINED_DIR", "average_reward", "load_policy", "load_pretrained",
           "pretrained_manifest", "pretrained_names", "task_of"]

PRETRAINED_DIR = Path(__file__).parent / "pretrained"


def pretrained_names() -> list[str]:
    """Names of the shipped checkpoints, ``"<task>-<algo>"``."""
    return sorted(p.stem for p in PRETRAINED_DIR.glob("*.pt"))


def load_policy(path: str | Path) -> tuple[GibbsBoltzmannPolicy, Task]:
    """A ready policy (and its task) from a checkpoint file written by the trainers."""
    payload = load_checkpoint(path)
    config = payload["config"]
    task = get_task(config["task"])
    env = task.env(0)
    try:
        policy, _ = make_agent(task, config["algo"], env, config["seed"])
    finally:
        env.close()
    try:
        policy.load_state_dict(policy_state(payload))
    except RuntimeError as err:
        raise CheckpointError(f"{path} does not fit the {task.name} policy: {err}") from err
    return policy, task


def task_of(name: str) -> str:
    """The task a pretrained name is for: ``"crawler-4-ngac"`` and ``"crawler-4"`` give
    ``"crawler-4"`` (any other name: the part before its last ``-``)."""
    return name if name in TASKS else name.rsplit("-", 1)[0]


def load_pretrained(name: str) -> GibbsBoltzmannPolicy:
    """A shipped policy by task (``"crawler-2"``: the algorithm that trained best) or by
    ``"<task>-<algo>"`` (``"crawler-2-ngac"``); :func:`pretrained_names` lists what ships
    (NGAC for every paper task; no Q-learning policy trained better than NGAC's).

    Example:
        >>> from rrcc_torch.trainers import load_pretrained, pretrained_names
        >>> names = pretrained_names()
        >>> policy = load_pretrained(names[0]) if names else None
    """
    names = pretrained_names()
    if name not in names:
        matches = [n for n in names if task_of(n) == name]
        if not matches:
            raise ValueError(f"no pretrained policy {name!r}; shipped: {names}")
        manifest = pretrained_manifest()
        name = max(matches, key=lambda n: manifest.get(n, {}).get("train_end_reward", 0.0))
    return load_policy(PRETRAINED_DIR / f"{name}.pt")[0]


def pretrained_manifest() -> dict:
    """Where each shipped policy came from and how it evaluated (``manifest.json``)."""
    path = PRETRAINED_DIR / "manifest.json"
    return json.loads(path.read_text()) if path.is_file() else {}


@single_thread()
def average_reward(env: EnvBase, policy=None, steps: int = 1000, greedy: bool = False,
                   seed: int | None = None) -> float:
    """Average reward per decision step over ``steps`` steps (``policy=None``: uniform random);
    ``steps`` must be an int >= 1. ``seed`` seeds the draws of the uniform random policy
    (TorchRL's ``RandomPolicy`` draws from torch's global generator, which is restored
    afterwards); without it they continue the global generator."""
    steps = as_int(steps, "steps")
    seed = as_seed(seed)
    policy = policy if policy is not None else RandomPolicy(env.action_spec)
    mode = ExplorationType.DETERMINISTIC if greedy else ExplorationType.RANDOM
    own_draws = torch.random.fork_rng() if seed is not None else contextlib.nullcontext()
    with own_draws, torch.no_grad(), set_exploration_type(mode):
        if seed is not None:
            torch.manual_seed(seed)
        rollout = env.rollout(steps, policy, break_when_any_done=False)
    return rollout["next", "reward"].sum().item() / steps
