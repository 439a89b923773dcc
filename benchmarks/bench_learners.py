"""Side by side on gymnasium tasks: the recommended ``ngac-lambda``, the paper's NGAC, NGAC(λ),
the paper's Q-learning, SB3's PPO and SAC, and the uniform-random and zero-action floors.

Each run trains one learner with one seed for ``--steps`` decision steps (SAC: ``--sac-steps``,
its cost per step is ~10x the others'), and every ``--eval-every`` steps evaluates the greedy
policy: the mean return of ``--episodes`` episodes on an env seeded ``10_000 + i`` (never a
training seed). Training CPU seconds (``time.process_time``, evaluation excluded, one torch
thread) are recorded at each evaluation. The floors are evaluated the same way, untrained.

Learners (no tuning here; the same settings on every env):

* ``ngac-lambda``: ``algo="ngac-lambda"`` with its frozen defaults (``ALGO_DEFAULTS``, chosen
  by ``benchmarks/search_ngac_lambda.py`` on training seed 100 of Pendulum-v1 and arm-8, by
  training reward; never on these evaluation episodes' seeds).
* ``ngac``: ``train()``'s defaults, the paper's settings (200 + 200 rectangles, α 0.2, V₀ 20,
  α_p 0.001, γ 0.9; 20 cells per action axis).
* ``ngac-lambda-h1``: ``ngac-lambda`` with every draw made anew (``noise_hold=1``): its
  defaults before the search that chose the held draws. Every variant below also draws anew,
  as it ran before that search.
* ``ngac-lambda-e0`` / ``ngac-lambda-e2``: ``ngac-lambda-h1`` with no uniformly random actions
  (``uniform_on_repeat=0``), or with 2 % of them instead (``epsilon=0.02``,
  ``uniform_on_repeat=0``): its defaults before the searches that chose the uniform action
  after a step that moved nothing.
* ``ngac-lambda-v20``: ``ngac-lambda-h1`` with V starting at 20 (in scaled reward units,
  ``v_init=20``): optimism, which the search ranked below V starting at 0 on Pendulum-v1 and
  arm-8; not a default.
* ``ngac-lambda-online`` / ``ngac-lambda-differential``: ``ngac-lambda-h1`` with its
  true-online critic (``true_online=True``), or in the average-reward setting (``gamma=1``,
  ``average_reward_step=0.01``); options, not searched, both with no uniform actions
  (``uniform_on_repeat=0``).
* ``ngac-l0.9``: the paper's NGAC with NGAC(λ)'s ``lmbda=0.9`` (replacing traces), not
  searched.
* ``qlearning``: the paper's Q-learning with the same coding.
* ``sb3-ppo`` / ``sb3-sac``: RL Zoo's hyperparameters where the Zoo has the env (Pendulum-v1,
  MountainCarContinuous-v0; ``normalize`` as a ``VecNormalize`` whose running statistics the
  evaluation uses too), SB3's defaults otherwise. PPO collects whole rollouts (RL Zoo's
  Pendulum-v1: 4 envs × 1024 steps), so it ends at the first multiple of its rollout at or past
  ``--steps``.

Each finished run is saved as ``<out>/runs/<env>/<learner>_seed<k>.json`` and skipped by a
rerun, so the benchmark can be stopped and continued; ``<out>/<env>.csv`` (mean and std over
seeds per evaluation) and ``<out>/<env>.png`` (greedy return against decision steps and against
CPU seconds) are rewritten from the finished runs each time, and the page's table (return at
25k/50k/100k steps, steps to the env's threshold, CPU seconds per 1000 transitions) printed.

Usage: ``python benchmarks/bench_learners.py --env Pendulum-v1 --seeds 3 --steps 100000
[--learners ngac sb3-sac ...] [--out results/learners]``. Needs the ``bench`` extra (SB3).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch

LEARNERS = ["random", "zero", "ngac-lambda", "ngac-lambda-h1", "ngac-lambda-e0",
            "ngac-lambda-e2",
            "ngac-lambda-v20", "ngac-lambda-online",
            "ngac-lambda-differential",
            "ngac", "ngac-l0.9", "qlearning", "sb3-ppo", "sb3-sac"]
EVAL_SEED = 10_000  # evaluation episodes are seeded 10_000, 10_001, ...
THRESHOLDS = {"Pendulum-v1": -400.0, "MountainCarContinuous-v0": 50.0, "Swimmer-v5": 40.0}
ZOO = {  # RL Zoo's hyperparameters (hyperparams/ppo.yml, sac.yml) for the envs it tunes
    ("sb3-ppo", "Pendulum-v1"): {"n_envs": 4, "n_steps": 1024, "gae_lambda": 0.95,
                                 "gamma": 0.9, "n_epochs": 10, "ent_coef": 0.0,
                                 "learning_rate": 1e-3, "clip_range": 0.2, "use_sde": True,
                                 "sde_sample_freq": 4},
    ("sb3-sac", "Pendulum-v1"): {"learning_rate": 1e-3},
    ("sb3-ppo", "MountainCarContinuous-v0"): {
        "normalize": True, "n_envs": 1, "batch_size": 256, "n_steps": 8, "gamma": 0.9999,
        "learning_rate": 7.77e-05, "ent_coef": 0.00429, "clip_range": 0.1, "n_epochs": 10,
        "gae_lambda": 0.9, "max_grad_norm": 5, "vf_coef": 0.19, "use_sde": True,
        "policy_kwargs": {"log_std_init": -3.29, "ortho_init": False}},
    # RL Zoo's Swimmer-v3 PPO (its TimeFeatureWrapper left out: sb3-contrib is not a dependency)
    ("sb3-ppo", "Swimmer-v5"): {"normalize": True, "gamma": 0.9999,
                                "normalize_kwargs": {"norm_obs": True, "norm_reward": False}},
    ("sb3-sac", "MountainCarContinuous-v0"): {
        "learning_rate": 3e-4, "buffer_size": 50000, "batch_size": 512, "ent_coef": 0.1,
        "train_freq": 32, "gradient_steps": 32, "gamma": 0.9999, "tau": 0.01,
        "learning_starts": 0, "use_sde": True,
        "policy_kwargs": {"log_std_init": -3.67, "net_arch": [64, 64]}},
}


def evaluate(env_id: str, act, episodes: int) -> float:
    """The mean return of ``episodes`` episodes of ``act(obs) -> action`` (numpy)."""
    import gymnasium

    env = gymnasium.make(env_id)
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return statistics.fmean(returns)


def run_floor(env_id: str, learner: str, seed: int, episodes: int) -> dict:
    import gymnasium

    space = gymnasium.make(env_id).action_space
    space.seed(seed)
    if learner == "random":
        def act(obs):
            return space.sample()
    else:
        def act(obs):
            return np.zeros(space.shape, dtype=space.dtype)
    return {"steps": [0], "returns": [evaluate(env_id, act, episodes)], "cpu": [0.0]}


def run_ours(env_id: str, learner: str, seed: int, steps: int, every: int,
             episodes: int) -> dict:
    from rrcc_torch.trainers import OnlineLoop, TrainConfig, get_task, make_agent

    settings = {"ngac": {"algo": "ngac"}, "ngac-l0.9": {"algo": "ngac", "lmbda": 0.9},
                "qlearning": {"algo": "qlearning"},
                "ngac-lambda": {"algo": "ngac-lambda"},
                # the defaults before the search that chose the held draws: each draw anew
                "ngac-lambda-h1": {"algo": "ngac-lambda", "noise_hold": 1},
                # the defaults of the earlier searches: no uniform actions, and 2 % of them
                "ngac-lambda-e0": {"algo": "ngac-lambda", "uniform_on_repeat": 0,
                                   "noise_hold": 1},
                "ngac-lambda-e2": {"algo": "ngac-lambda", "epsilon": 0.02,
                                   "uniform_on_repeat": 0, "noise_hold": 1},
                # optimism, which lost its searches on Pendulum-v1 and arm-8: V starts at 20
                "ngac-lambda-v20": {"algo": "ngac-lambda", "v_init": 20.0, "noise_hold": 1},
                # the two options measured before the searches of uniform actions, without them
                "ngac-lambda-online": {"algo": "ngac-lambda", "true_online": True,
                                       "uniform_on_repeat": 0, "noise_hold": 1},
                "ngac-lambda-differential": {"algo": "ngac-lambda", "gamma": 1.0,
                                             "average_reward_step": 0.01,
                                             "uniform_on_repeat": 0, "noise_hold": 1}
                }[learner]
    task = get_task(env_id)
    config = TrainConfig(task=env_id, seed=seed, **settings)
    config.check()
    torch.manual_seed(seed)
    env = task.env(seed)
    policy, loss = make_agent(task, config.algo, env, seed, config)
    loop = OnlineLoop(env, policy, loss, config.alpha_p)
    loop.start()

    def act(obs):
        with torch.no_grad():
            obs_t = torch.as_tensor(np.asarray(obs), dtype=torch.float32).reshape(1, -1)
            _, action, _, _ = policy.choose(obs_t, greedy=True)
        return action.reshape(-1).numpy().astype(np.float32)

    out = {"steps": [], "returns": [], "cpu": []}
    cpu = 0.0
    for done in range(every, steps + 1, every):
        start = time.process_time()
        for _ in range(every):
            loop.step()
        cpu += time.process_time() - start
        out["steps"].append(done)
        out["cpu"].append(cpu)
        out["returns"].append(evaluate(env_id, act, episodes))
    env.close()
    return out


def run_sb3(env_id: str, learner: str, seed: int, steps: int, every: int,
            episodes: int) -> dict:
    import gymnasium
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    params = dict(ZOO.get((learner, env_id), {}))
    n_envs, normalize = params.pop("n_envs", 1), params.pop("normalize", False)
    normalize_kwargs = params.pop("normalize_kwargs", {})
    env = make_vec_env(env_id, n_envs=n_envs, seed=seed) if n_envs > 1 or normalize else (
        gymnasium.make(env_id))
    if normalize:  # RL Zoo's normalize: running statistics (observations and rewards unless
        env = VecNormalize(env, **normalize_kwargs)  # its normalize_kwargs say otherwise)
    cls = PPO if learner == "sb3-ppo" else SAC
    model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **params)
    out = {"steps": [], "returns": [], "cpu": []}
    clock = {"cpu": 0.0, "since": time.process_time(), "next": every}

    def act(obs):
        if normalize:  # the policy sees observations as it was trained on them
            obs = env.normalize_obs(obs)
        return model.predict(obs, deterministic=True)[0]

    class Every(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= clock["next"]:
                clock["cpu"] += time.process_time() - clock["since"]
                out["steps"].append(int(self.num_timesteps))
                out["cpu"].append(clock["cpu"])
                out["returns"].append(evaluate(env_id, act, episodes))
                clock["next"] += every
                clock["since"] = time.process_time()
            return True

    model.learn(total_timesteps=steps, callback=Every())
    if not out["steps"] or out["steps"][-1] < model.num_timesteps:  # the end, evaluated too
        clock["cpu"] += time.process_time() - clock["since"]
        out["steps"].append(int(model.num_timesteps))
        out["cpu"].append(clock["cpu"])
        out["returns"].append(evaluate(env_id, act, episodes))
    env.close()
    return out


def table(out: Path, env_id: str) -> str:
    """The page's table for ``env_id`` from the finished runs: greedy return (mean ± std over
    seeds) at 25k, 50k and 100k steps (a floor: its one evaluation; a shorter run: at its end),
    the steps at which each seed's greedy return first reached the env's threshold
    (:data:`THRESHOLDS`), and the training CPU seconds per 1000 transitions."""
    threshold = THRESHOLDS.get(env_id)
    lines = [f"| learner | seeds | 25k steps | 50k | 100k | steps to {threshold} (per seed) | "
             "CPU s per 1000 transitions |", "|---|---|---|---|---|---|---|"]
    for learner in LEARNERS:
        runs = [json.loads(p.read_text()) for p in
                sorted((out / "runs" / env_id).glob(f"{learner}_seed*.json"))]
        if not runs:
            continue
        cells = []
        for point in (25_000, 50_000, 100_000):
            values = []
            for r in runs:  # the last evaluation at or before the point
                at = [v for s, v in zip(r["steps"], r["returns"], strict=True) if s <= point]
                values.append(at[-1] if at else r["returns"][-1])
            spread = statistics.pstdev(values) if len(values) > 1 else 0.0
            cells.append(f"{statistics.fmean(values):.1f} ± {spread:.1f}")
        reached = []
        for r in runs:
            hit = [s for s, v in zip(r["steps"], r["returns"], strict=True)
                   if threshold is not None and v >= threshold and s > 0]
            reached.append(f"{hit[0]:,}" if hit else "never")
        cpu = [r["cpu"][-1] / r["steps"][-1] * 1000 for r in runs if r["steps"][-1]]
        cost = f"{statistics.fmean(cpu):.2f}" if cpu else "—"
        lines.append(f"| {learner} | {len(runs)} | {' | '.join(cells)} | {', '.join(reached)} "
                     f"| {cost} |")
    return "\n".join(lines)


def aggregate(out: Path, env_id: str) -> None:
    """``<env>.csv`` and ``<env>.png`` from the finished runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, curves = [], {}
    for learner in LEARNERS:
        runs = [json.loads(p.read_text()) for p in
                sorted((out / "runs" / env_id).glob(f"{learner}_seed*.json"))]
        if not runs:
            continue
        n = min(len(r["steps"]) for r in runs)
        for i in range(n):
            values = [r["returns"][i] for r in runs]
            rows.append({"learner": learner, "step": runs[0]["steps"][i],
                         "mean": statistics.fmean(values),
                         "std": statistics.pstdev(values) if len(values) > 1 else 0.0,
                         "cpu_s": statistics.fmean(r["cpu"][i] for r in runs),
                         "runs": len(runs)})
        curves[learner] = [r for r in rows if r["learner"] == learner]
    with (out / f"{env_id}.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["learner", "step", "mean", "std", "cpu_s",
                                                "runs"])
        writer.writeheader()
        writer.writerows(rows)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for learner, points in curves.items():
        mean = np.array([p["mean"] for p in points])
        std = np.array([p["std"] for p in points])
        if len(points) == 1:  # a floor: a line across
            for ax in axes:
                ax.axhline(mean[0], ls="--", lw=1, color="grey" if learner == "random" else "k",
                           label=f"{learner} (n={points[0]['runs']})")
            continue
        for ax, key in zip(axes, ("step", "cpu_s"), strict=True):
            x = np.array([p[key] for p in points])
            ax.plot(x, mean, label=f"{learner} (n={points[0]['runs']})")
            ax.fill_between(x, mean - std, mean + std, alpha=0.2)
    axes[0].set_xlabel("decision steps")
    axes[1].set_xlabel("training CPU seconds")
    axes[0].set_ylabel(f"greedy return ({env_id})")
    axes[1].set_xscale("log")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / f"{env_id}.png", dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Pendulum-v1")
    parser.add_argument("--learners", nargs="+", default=LEARNERS, choices=LEARNERS)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--sac-steps", type=int, default=20_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("results/learners"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    folder = args.out / "runs" / args.env
    folder.mkdir(parents=True, exist_ok=True)
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for learner in args.learners:
            path = folder / f"{learner}_seed{seed}.json"
            if path.is_file():
                continue
            start = time.perf_counter()
            if learner in ("random", "zero"):
                result = run_floor(args.env, learner, seed, args.episodes)
            elif learner.startswith("sb3-"):
                n = args.sac_steps if learner == "sb3-sac" else args.steps
                result = run_sb3(args.env, learner, seed, n, args.eval_every, args.episodes)
            else:
                result = run_ours(args.env, learner, seed, args.steps, args.eval_every,
                                  args.episodes)
            result.update(env=args.env, learner=learner, seed=seed,
                          wall_s=time.perf_counter() - start)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(result) + "\n")
            tmp.replace(path)
            last = result["returns"][-1]
            per_k = (result["cpu"][-1] / result["steps"][-1] * 1000 if result["steps"][-1]
                     else 0.0)
            print(f"{args.env} {learner} seed {seed}: return {last:.1f} at "
                  f"{result['steps'][-1]:,} steps, {per_k:.2f} CPU s per 1000 transitions "
                  f"({result['wall_s']:.0f} s)", flush=True)
            aggregate(args.out, args.env)
    aggregate(args.out, args.env)  # also when every run was already done
    print(f"wrote {args.out / (args.env + '.csv')} and .png\n\n{table(args.out, args.env)}")


if __name__ == "__main__":
    main()
