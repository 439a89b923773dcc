"""Training speed on gymnasium envs: the trainer's loop against the raw env and SB3's PPO.

For each env (default Pendulum-v1 and Swimmer-v5) and each number of envs ``N`` (default 1, 4
and 16), in one process and one torch thread, each timed over the same number of transitions
after a warm-up:

* **raw env**: gymnasium itself under uniformly random actions (``gymnasium.make`` for one env,
  ``gymnasium.make_vec(..., vectorization_mode="sync")`` for more): the env's own speed;
* **TorchRL env, random**: the trainer's env (``Task.envs``) under random actions, stepped
  through TorchRL's ``step_and_maybe_reset``: its cost excluding the env is TorchRL's
  wrapper, which the loop skips (it steps the gymnasium env or vector env inside directly);
* **NGAC / Q-learning**: the trainer's loop (``rrcc_torch.trainers.loop.OnlineLoop`` on
  ``Task.envs``: TorchRL's ``GymEnv`` or ``GymWrapper`` of the same vector env), paper
  settings on the gymnasium grid (20 cells per axis), one update per transition;
* **SB3 PPO**: ``stable_baselines3.PPO("MlpPolicy")`` with its defaults on a ``DummyVecEnv``
  of ``N`` envs, except ``n_steps = 2048 // N`` so that every ``N`` collects the default 2,048
  transitions per rollout (its cost per transition includes its 10 epochs over each rollout).

The cost per transition *excluding the env* is a learner's time per transition minus the raw
env's. Rounds are interleaved (raw, TorchRL env, NGAC, Q-learning, PPO, raw, ...) and the
median round is reported. Needs the ``bench`` extra (``stable-baselines3``) and
``gymnasium[mujoco]``.

Usage: ``python benchmarks/bench_any_env.py [--quick] [--envs Pendulum-v1 Swimmer-v5]
[--nums 1 4 16] [--transitions 4096] [--rounds 3]``. No timing is asserted.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch

from rrcc_torch.trainers.loop import OnlineLoop
from rrcc_torch.trainers.online import make_agent
from rrcc_torch.trainers.tasks import get_task

ALPHA_P = 0.001  # the trainer's default actor step


Runner = tuple[Callable[[int], int], Callable[[], None]]  # run(transitions) -> taken, close


def raw_env(env_id: str, n: int, seed: int) -> Runner:
    """``run(transitions)`` of gymnasium under random actions, and ``close``."""
    env = (gym.make(env_id) if n == 1 else
           gym.make_vec(env_id, num_envs=n, vectorization_mode="sync"))
    env.reset(seed=seed)
    env.action_space.seed(seed)

    def run(transitions: int) -> int:
        for _ in range(transitions // n):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if n == 1 and (terminated or truncated):
                env.reset()  # the vector env resets its sub-envs itself
        return transitions // n * n

    return run, env.close


def torchrl_env(env_id: str, n: int, seed: int) -> Runner:
    """``run(transitions)`` of the trainer's env (``Task.envs``) under random actions, stepped
    through TorchRL (``step_and_maybe_reset``), and ``close``: what TorchRL's wrapper adds
    to the raw env (the loop steps the gymnasium env inside it directly)."""
    env = get_task(env_id).envs(seed, n)
    state = {"td": env.reset()}

    def run(transitions: int) -> int:
        for _ in range(transitions // n):
            td = state["td"]
            td.set("action", env.action_spec.rand())
            _, state["td"] = env.step_and_maybe_reset(td)
        return transitions // n * n

    return run, env.close


def ours(env_id: str, algo: str, n: int, seed: int) -> Runner:
    """``run(transitions)`` of the trainer's loop, and ``close``."""
    task = get_task(env_id)
    torch.manual_seed(seed)
    env = task.envs(seed, n)
    policy, loss = make_agent(task, algo, env, seed)
    loop = OnlineLoop(env, policy, loss, ALPHA_P)
    loop.start()

    def run(transitions: int) -> int:
        for _ in range(transitions // n):
            loop.step()
        return transitions // n * n

    return run, env.close


def sb3_ppo(env_id: str, n: int, seed: int) -> Runner:
    """``run(transitions)`` of SB3 PPO's ``learn`` (continuing; whole rollouts, so it may take
    more), and ``close``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = make_vec_env(env_id, n_envs=n, seed=seed, vec_env_cls=DummyVecEnv)
    model = PPO("MlpPolicy", venv, n_steps=max(64, 2048 // n), seed=seed, device="cpu",
                verbose=0)

    def run(transitions: int) -> int:
        before = model.num_timesteps
        model.learn(total_timesteps=transitions, reset_num_timesteps=False)
        return model.num_timesteps - before

    return run, venv.close


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few transitions (a smoke test)")
    ap.add_argument("--envs", nargs="+", default=["Pendulum-v1", "Swimmer-v5"])
    ap.add_argument("--nums", nargs="+", type=int, default=[1, 4, 16])
    ap.add_argument("--transitions", type=int, default=None,
                    help="transitions per learner per round (a multiple of 2048 for PPO)")
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    transitions = args.transitions or (512 if args.quick else 4096)
    rounds = args.rounds or (1 if args.quick else 3)
    torch.set_num_threads(1)

    print(f"{transitions:,} transitions per learner per round (PPO: whole rollouts of 2,048), "
          f"{rounds} interleaved rounds (median), after a warm-up of 256 transitions (PPO: one "
          "rollout); one thread.\n")
    print("| env | N | learner | transitions/s | × raw env | µs/transition excl. env | "
          "× PPO's (excl. env) |")
    print("| --- | ---: | --- | ---: | ---: | ---: | ---: |")
    for env_id in args.envs:
        for n in args.nums:
            learners = {"raw env": raw_env(env_id, n, args.seed),
                        "TorchRL env, random": torchrl_env(env_id, n, args.seed),
                        "NGAC": ours(env_id, "ngac", n, args.seed),
                        "Q-learning": ours(env_id, "qlearning", n, args.seed),
                        "SB3 PPO": sb3_ppo(env_id, n, args.seed)}
            for name, (run, _) in learners.items():
                run(2048 if name == "SB3 PPO" else 256 - 256 % n or n)  # warm-up
            per_round: dict[str, list[float]] = {name: [] for name in learners}
            for _ in range(rounds):
                for name, (run, _) in learners.items():
                    t0 = time.perf_counter()
                    taken = run(transitions)
                    per_round[name].append((time.perf_counter() - t0) / taken)
            per = {name: statistics.median(v) for name, v in per_round.items()}
            env_us = per["raw env"] * 1e6
            ppo_us = per["SB3 PPO"] * 1e6 - env_us
            for name, (_, close) in learners.items():
                close()
                us = per[name] * 1e6
                rate = 1.0 / per[name]
                excl = "" if name == "raw env" else f"{us - env_us:,.0f}"
                vs_ppo = ("" if name in ("raw env", "TorchRL env, random", "SB3 PPO") else
                          f"{(us - env_us) / ppo_us:.2f}")
                print(f"| {env_id} | {n} | {name} | {rate:,.0f} | {per['raw env'] / per[name]:.2f}"
                      f" | {excl} | {vs_ppo} |")
    print(f"\nnumpy {np.__version__}, torch {torch.__version__}, gymnasium {gym.__version__}")


if __name__ == "__main__":
    main()
