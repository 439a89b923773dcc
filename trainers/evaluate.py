"""Evaluate and load trained policies, and the pretrained checkpoints shipped with the package."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np
import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, RandomPolicy, set_exploration_type

from rrcc_torch._checks import as_int, as_seed
from rrcc_torch._threads import single_thread
from rrcc_torch.policy import GibbsBoltzmannPolicy
from rrcc_torch.trainers.checkpoint import CheckpointError, load_checkpoint, policy_state
from rrcc_torch.trainers.online import make_agent
from rrcc_torch.trainers.tasks import TASKS, Task, get_task

__all__ = ["BASELINE_STREAM", "POLICY_STREAM", "PRETRAINED_DIR", "average_reward", "eval_seed",
           "load_policy", "load_pretrained", "pretrained_manifest", "pretrained_names", "task_of"]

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
    """Names of the shipped checkpoints, ``"<task>-<algo>"``."""
    return sorted(p.stem for p in PRETRAINED_DIR.glob("*.pt"))


def load_policy(path: str | Path) -> tuple[GibbsBoltzmannPolicy, Task]:
    """A ready policy (and its task) from a checkpoint file written by the trainers;
    ``CheckpointError`` for one whose policy does not fit its task or holds NaN or inf."""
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
        policy, _ = make_agent(task, config["algo"], env, config["seed"])
    finally:
        env.close()
    try:
        policy.load_state_dict(state)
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


def pretrained_manifest(folder: str | Path = PRETRAINED_DIR) -> dict:
    """Where each shipped policy came from and how it evaluated (``manifest.json`` in
    ``folder``, the package's by default); ``{}`` when there is none."""
    path = Path(folder) / "manifest.json"
    return json.loads(path.read_text()) if path.is_file() else {}


@single_thread()
def average_reward(env: EnvBase, policy=None, steps: int = 1000, greedy: bool = False,
                   seed: int | None = None) -> float:
    """Average reward per decision step over ``steps`` steps (``policy=None``: uniform random);
    ``steps`` must be an int >= 1. ``seed`` seeds the draws of the uniform random policy
    (TorchRL's ``RandomPolicy`` draws from torch's global generator, which is restored
    afterwards) with ``eval_seed(seed, BASELINE_STREAM)``, not ``seed`` itself, so that they
    cannot repeat the stream of an env seeded ``seed`` (the same ``seed`` gives the same draws);
    without it they continue the global generator. ``seed`` leaves a policy's own generator
    alone (``rrcc eval`` seeds it with ``eval_seed(seed, POLICY_STREAM)``)."""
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
