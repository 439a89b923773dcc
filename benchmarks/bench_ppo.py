"""Against TorchRL's PPO: what a user choosing between the two would want to know.

Same task, same number of decision steps, same seeds: the paper's online NGAC
(:func:`rrcc_torch.trainers.train`, one update per step, Gibbs actions on the 10-cell grid), the
recommended ``ngac-lambda`` (its frozen defaults, the same grid; ``ngac-lambda-h1``: with every
draw made anew, ``noise_hold=1``, its defaults before the search that chose the held draws;
``ngac-lambda-e0``: that with no uniformly random actions, ``uniform_on_repeat=0``;
``ngac-lambda-e2``: with 2 % of them instead, ``epsilon=0.02``, ``uniform_on_repeat=0``: its
defaults of the earlier searches) and
a standard TorchRL PPO (``ClipPPOLoss`` + ``GAE``, a 64-64 MLP ``TanhNormal`` actor and a 64-64
critic on the concatenated observation, 1000-frame batches, 10 epochs of 64-transition
minibatches, Adam 3e-4, γ 0.99, λ 0.95, clip 0.2, entropy 1e-3: common defaults, **not tuned**
for this task), and SB3's PPO and SAC with their defaults (RL Zoo has no entry for these
tasks) on the same PyBullet cores through their gymnasium ids (``rrcc/Crawler-v0``,
``rrcc/Arm-v0``, observations flattened); SAC runs ``--sac-steps`` (20,000) steps, its cost per
step being ~10x the others'; ``random`` steps the env alone under uniformly random actions (its
seconds are the env's cost and the draws of the actions). Reported per run: wall seconds per
1000 decision steps (acting + learning on one thread), the average reward per step over the
last 5000 steps and over the whole run, and the time its own env took per call
(``env_clocks``: the env the learner's loop steps, and the PyBullet core's step inside it).
The env's cost depends on the motions a run makes (an arm moved far interpolates over more
substeps, a gait makes more contacts than random flailing), so each learner's cost beyond the
env is its time less its own env's.

Usage: ``python benchmarks/bench_ppo.py [--task crawler-2] [--steps 50000] [--seeds 2]
[--first-seed 0] [--learners ngac ngac-lambda ppo sb3-ppo sb3-sac] [--json results/bench_ppo.json]``
(rerun with the same ``--json`` to continue where it stopped). One torch thread; no
assertion on the numbers.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch
from _timing import machine, random_steps  # benchmarks/_timing.py
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs import CatTensors, TransformedEnv
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from rrcc_torch.trainers import train
from rrcc_torch.trainers.tasks import get_task

BATCH, EPOCHS, MINIBATCH, TAIL = 1000, 10, 64, 5


def ppo_run(task_name: str, steps: int, seed: int) -> tuple[list[float], float]:
    """Window (1000-step) average rewards and wall seconds of one PPO run."""
    torch.manual_seed(seed)
    base = get_task(task_name).env(seed)
    keys = [k for k in base.observation_spec.keys() if k != "info"]
    env = TransformedEnv(base, CatTensors(in_keys=keys, out_key="observation", del_keys=False))
    obs_dim = env.observation_spec["observation"].shape[-1]
    act_dim = env.action_spec.shape[-1]
    net = nn.Sequential(MLP(in_features=obs_dim, out_features=2 * act_dim, num_cells=[64, 64]),
                        NormalParamExtractor())
    space = env.action_spec.space
    actor = ProbabilisticActor(
        TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], spec=env.action_spec, distribution_class=TanhNormal,
        distribution_kwargs={"low": space.low, "high": space.high}, return_log_prob=True)
    critic = ValueOperator(MLP(in_features=obs_dim, out_features=1, num_cells=[64, 64]),
                           in_keys=["observation"])
    loss = ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_coeff=1e-3)
    gae = GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=True)
    optim = torch.optim.Adam(loss.parameters(), lr=3e-4)
    collector = Collector(env, actor, frames_per_batch=BATCH, total_frames=steps,
                          auto_register_policy_transforms=False)
    curve = []
    start = time.perf_counter()
    for batch in collector:
        with torch.no_grad():
            gae(batch)
        flat = batch.reshape(-1)
        for _ in range(EPOCHS):
            for idx in torch.randperm(flat.numel()).split(MINIBATCH):
                out = loss(flat[idx])
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                optim.zero_grad()
                total.backward()
                optim.step()
        curve.append(float(batch["next", "reward"].mean()))
    seconds = time.perf_counter() - start
    collector.shutdown()
    return curve, seconds


def random_run(task_name: str, steps: int, seed: int) -> tuple[list[float], float]:
    """The env alone: uniformly random actions stepped as the trainer steps it
    (``random_steps``); window averages and wall seconds."""
    torch.manual_seed(seed)
    env = get_task(task_name).env(seed)
    step = random_steps(env)
    start = time.perf_counter()
    rewards = [step() for _ in range(steps)]
    seconds = time.perf_counter() - start
    env.close()
    curve = [statistics.fmean(rewards[i:i + BATCH]) for i in range(0, steps, BATCH)]
    return curve, seconds


def sb3_gym(task_name: str):
    """The task as the gymnasium env SB3 trains on: ``rrcc/Crawler-v0`` or ``rrcc/Arm-v0``
    (the same PyBullet cores and defaults as the TorchRL envs), observations flattened."""
    import gymnasium as gym

    import rrcc_torch.envs  # noqa: F401 - registers the ids

    kind, size = task_name.split("-")
    env = (gym.make("rrcc/Crawler-v0", legs=int(size)) if kind == "crawler"
           else gym.make("rrcc/Arm-v0", links=int(size)))
    return gym.wrappers.FlattenObservation(env)


def sb3_run(algo: str, budget: int | None = None):
    """A run of SB3's PPO or SAC with its defaults (RL Zoo has no entry for these tasks):
    window averages of the training rewards and wall seconds of ``learn``. ``budget`` caps
    the decision steps (SAC's cost per step is ~10x PPO's)."""
    def run(task_name: str, steps: int, seed: int) -> tuple[list[float], float]:
        import gymnasium as gym
        from stable_baselines3 import PPO, SAC

        rewards: list[float] = []

        class Record(gym.Wrapper):
            def step(self, action):
                out = self.env.step(action)
                rewards.append(float(out[1]))
                return out

        env = Record(sb3_gym(task_name))
        torch.manual_seed(seed)
        model = {"sb3-ppo": PPO, "sb3-sac": SAC}[algo]("MlpPolicy", env, seed=seed, device="cpu")
        total = min(steps, budget) if budget else steps
        start = time.perf_counter()
        model.learn(total_timesteps=total)
        seconds = time.perf_counter() - start
        env.close()
        kept = rewards[:total]  # PPO ends at the first whole rollout at or past ``total``
        curve = [statistics.fmean(kept[i:i + BATCH]) for i in range(0, len(kept), BATCH)]
        return curve, seconds * total / len(rewards)
    return run


class env_clocks:  # noqa: N801 - used like a function: ``with env_clocks() as clocks:``
    """Clock, while the block runs, each learner's env (TorchRL's
    ``EnvBase.step_and_maybe_reset``, which TorchRL's collector calls; our trainer's direct
    step of one PyBullet env, its sim's step and, where an episode ends, its restart,
    ``_DirectBullet.step`` and ``.reset``; under SB3, the task's gymnasium env's own
    ``step``, inside the wrappers SB3 adds, which count as SB3's) and, inside it, the PyBullet
    core's ``step`` (``CrawlerSim.step``, ``ArmSim.step``): ``clocks[name] = [seconds,
    calls]``, one call a decision step (a restart adds its time, not a call; an SB3 run's
    calls run to the end of its last rollout, past ``steps``: read them per call)."""

    def __enter__(self) -> dict[str, list]:
        from torchrl.envs import EnvBase

        from rrcc_torch.envs.arm import ArmSim
        from rrcc_torch.envs.crawler import CrawlerSim
        from rrcc_torch.envs.gym_api import _BulletGym
        from rrcc_torch.trainers.loop import _DirectBullet

        self.clocks = {"env": [0.0, 0], "physics": [0.0, 0]}
        clocked = ((EnvBase, "step_and_maybe_reset", "env"), (_BulletGym, "step", "env"),
                   (_DirectBullet, "step", "env"), (_DirectBullet, "reset", "env"),
                   (ArmSim, "step", "physics"), (CrawlerSim, "step", "physics"))
        self._saved = [(cls, name, getattr(cls, name)) for cls, name, _ in clocked]
        depth = [0]  # an env call inside another is not clocked twice
        for (cls, name, fn), (_, _, part) in zip(self._saved, clocked, strict=True):
            def timed(obj, *args, _fn=fn, _clock=self.clocks[part], _outer=part == "env",
                      _count=name != "reset"):
                if _outer and depth[0]:
                    return _fn(obj, *args)
                depth[0] += _outer
                start = time.perf_counter()
                try:
                    return _fn(obj, *args)
                finally:
                    _clock[0] += time.perf_counter() - start
                    _clock[1] += _count
                    depth[0] -= _outer
            setattr(cls, name, timed)
        return self.clocks

    def __exit__(self, *exc: object) -> None:
        for cls, name, fn in self._saved:
            setattr(cls, name, fn)


def ours(algo: str, **settings):
    """A run of one of this library's learners (``settings`` over its defaults): window
    averages and wall seconds."""
    def run(task_name: str, steps: int, seed: int) -> tuple[list[float], float]:
        result = train(task=task_name, algo=algo, steps=steps, seed=seed, window=BATCH,
                       progress=False, **settings)
        return [row["avg_reward"] for row in result.curve], result.seconds
    return run


def save(path: Path, task: str, steps: int, row: dict) -> None:
    """Add one finished run to the result file ``path``, under a lock, re-reading it first (so
    runs another process added meanwhile are kept), written whole then renamed into place."""
    import fcntl

    with open(path.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        held = (json.loads(path.read_text()) if path.exists()
                else {"task": task, "steps": steps, "machine": machine(), "runs": []})
        held["runs"].append(row)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(held, indent=1))
        tmp.replace(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="crawler-2")
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first-seed, first-seed+1, ...")
    ap.add_argument("--learners", nargs="+", default=["ngac", "ppo"],
                    choices=["random", "ngac", "ngac-lambda", "ngac-lambda-h1", "ngac-lambda-e0",
                             "ngac-lambda-e2", "ppo", "sb3-ppo", "sb3-sac"])
    ap.add_argument("--sac-steps", type=int, default=20_000,
                    help="decision steps of an SB3 SAC run (at most --steps)")
    ap.add_argument("--json", default=None,
                    help="also write the numbers to this file, after each run; runs it holds "
                         "already (same task and steps) are kept and not run again")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    if args.json and Path(args.json).exists():
        held = json.loads(Path(args.json).read_text())
        if (held.get("task"), held.get("steps")) != (args.task, args.steps):
            raise SystemExit(f"{args.json} holds {held.get('task')} at {held.get('steps')} "
                             f"steps, not {args.task} at {args.steps}: choose another --json")
        rows = held["runs"]
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for key, name, run in (("random", "uniform random (the env alone)", random_run),
                               ("ngac", "NGAC (rrcc-torch)", ours("ngac")),
                               ("ngac-lambda", "ngac-lambda (rrcc-torch)", ours("ngac-lambda")),
                               ("ngac-lambda-h1", "ngac-lambda, draws not held (rrcc-torch)",
                                ours("ngac-lambda", noise_hold=1)),
                               ("ngac-lambda-e0", "ngac-lambda, epsilon 0 (rrcc-torch)",
                                ours("ngac-lambda", uniform_on_repeat=0, noise_hold=1)),
                               ("ngac-lambda-e2", "ngac-lambda, epsilon 0.02 (rrcc-torch)",
                                ours("ngac-lambda", epsilon=0.02, uniform_on_repeat=0,
                                     noise_hold=1)),
                               ("ppo", "PPO (TorchRL)", ppo_run),
                               ("sb3-ppo", "PPO (SB3)", sb3_run("sb3-ppo")),
                               ("sb3-sac", "SAC (SB3)", sb3_run("sb3-sac", args.sac_steps))):
            if key not in args.learners or any(
                    r["learner"] == name and r["seed"] == seed for r in rows):
                continue
            with env_clocks() as clocks:
                curve, seconds = run(args.task, args.steps, seed)
            rows.append({"learner": name, "seed": seed, "machine": machine(),
                         "steps": BATCH * len(curve), "seconds": seconds,
                         "tail": statistics.fmean(curve[-TAIL:]), "mean": statistics.fmean(curve),
                         **{f"{part}_{unit}": value for part, clock in clocks.items()
                            for unit, value in zip(("seconds", "calls"), clock, strict=True)},
                         "curve": curve})
            print(f"done {name} seed {seed}", flush=True)
            if args.json:
                save(Path(args.json), args.task, args.steps, rows[-1])
    print(f"\n{machine()}\n{args.task}, {args.steps:,} decision steps per run\n")
    print("| learner | seed | s per 1000 steps | of it, the env | of that, the physics | "
          "reward/step, last 5000 steps | whole run |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        parts = [f"{1000 * r[f'{k}_seconds'] / r[f'{k}_calls']:.2f}" if r.get(f"{k}_calls")
                 else "" for k in ("env", "physics")]  # per call: one call a decision step
        print(f"| {r['learner']} | {r['seed']} | "
              f"{1000 * r['seconds'] / r.get('steps', args.steps):.2f} | {' | '.join(parts)} | "
              f"{r['tail']:.3f} | {r['mean']:.3f} |")


if __name__ == "__main__":
    main()
