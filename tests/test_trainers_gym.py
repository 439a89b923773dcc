"""train() and the CLI on gymnasium envs (classic control and MuJoCo): curves, checkpoints,
exact resume, the learner's settings, and bad input named."""

import gymnasium
import pytest
import torch

from rrcc_torch.trainers import ResumeError, load_checkpoint, load_policy, train
from rrcc_torch.trainers.cli import main as cli_main


def _same_run(a, b):
    assert [r["avg_reward"] for r in a.curve] == [r["avg_reward"] for r in b.curve]
    assert torch.equal(a.policy.theta, b.policy.theta)
    assert torch.equal(a.loss.critic_weights, b.loss.critic_weights)


@pytest.mark.parametrize("env_id, extra", [
    ("Pendulum-v1", {}),
    ("Swimmer-v5", {"warmup_steps": 100, "cells": 5}),  # MuJoCo: unbounded float64 obs
])
def test_a_gymnasium_run_writes_its_files_and_resumes_exactly(env_id, extra, tmp_path):
    run = {"env": env_id, "steps": 300, "window": 100, "checkpoint_every": 100, "seed": 1,
           **extra}
    straight = train(**run)
    out = tmp_path / "run"
    train(**run, out=out, stop_after=150)  # as a kill between checkpoints would leave it
    resumed = train(**run, out=out, resume=True)
    _same_run(straight, resumed)
    assert {"checkpoint.pt", "curve.csv"} <= {p.name for p in out.iterdir()}
    config = load_checkpoint(out / "checkpoint.pt")["config"]
    assert config["task"] == env_id and config.get("cells") == extra.get("cells")
    policy, task = load_policy(out / "checkpoint.pt")  # what rrcc eval loads
    assert task.name == env_id and torch.equal(policy.theta, resumed.policy.theta)


def test_mountain_car_and_the_learners_settings_are_saved_and_kept_on_resume(tmp_path):
    out = tmp_path / "car"
    settings = {"gamma": 0.99, "alpha": 0.1, "v_init": 0.0, "n_state_features": 50,
                "n_action_features": 20, "sweeps": 3}
    train(env="MountainCarContinuous-v0", steps=200, window=100, out=out, **settings)
    saved = load_checkpoint(out / "checkpoint.pt")["config"]
    assert {k: saved[k] for k in settings} == settings
    with pytest.raises(ResumeError, match=r"gamma 0.99 -> 0.9"):
        train(env="MountainCarContinuous-v0", steps=300, window=100, out=out, resume=True,
              **{**settings, "gamma": 0.9})


def test_cli_trains_and_evaluates_a_gymnasium_env(tmp_path, capsys):
    out = tmp_path / "pendulum"
    cli_main(["train", "--env", "Pendulum-v1", "--steps", "200", "--window", "100", "--out",
              str(out), "--no-progress"])
    cli_main(["eval", str(out / "checkpoint.pt"), "--steps", "50"])
    said = capsys.readouterr().out
    assert "Pendulum-v1 ngac: 200 steps" in said
    assert "Pendulum-v1: average reward over 50 steps, in reward per decision step" in said


def _unbounded_actions(seed):
    """Pendulum-v1 declaring an action box without bounds."""
    import gymnasium
    import numpy as np
    from torchrl.envs import GymWrapper

    env = gymnasium.wrappers.TransformAction(
        gymnasium.make("Pendulum-v1"), lambda a: np.clip(a, -2.0, 2.0),
        gymnasium.spaces.Box(-np.inf, np.inf, (1,), np.float32))
    return GymWrapper(env)


@pytest.mark.parametrize("kwargs, message", [
    ({"env": "NoSuchEnv-v0"}, "unknown task or gymnasium id 'NoSuchEnv-v0'"),
    ({"env": _unbounded_actions}, "got UnboundedContinuous; pass action_bounds=(low, high) to "
     "give the box; train() takes the box from the env: give it a Bounded action spec"),
    ({"env": "CartPole-v1"}, "discrete actions are not supported"),
    ({"env": "Pendulum-v1", "task": "crawler-1"}, "give task or env, not both"),
    ({"env": object()}, "env must be a gymnasium id"),
    ({"env": gymnasium.make("Pendulum-v1")},
     "got TimeLimit; for a gymnasium env object, pass TorchRL's GymWrapper(env) or its id"),
    ({"env": "Pendulum-v1", "gamma": 1.5}, "gamma must be a finite number >= 0 and <= 1"),
    ({"env": "Pendulum-v1", "cells": 0}, "cells must be an int >= 1, got 0"),
])
def test_bad_gymnasium_runs_are_refused_naming_the_problem(kwargs, message, tmp_path):
    out = tmp_path / "bad"
    with pytest.raises(ValueError) as info:
        train(steps=100, window=50, out=out, **kwargs)
    assert message in str(info.value)
    assert not out.exists() or not any(p.name != ".lock" for p in out.rglob("*"))


def test_an_env_object_or_a_factory_trains_resumes_exactly_and_stays_open(tmp_path):
    from torchrl.envs import GymEnv

    def pendulum(seed):
        return GymEnv("Pendulum-v1")

    run = {"steps": 200, "window": 100, "checkpoint_every": 100, "seed": 2}
    straight = train(env=pendulum, **run)
    out = tmp_path / "factory"
    train(env=pendulum, out=out, stop_after=150, **run)
    _same_run(straight, train(env=pendulum, out=out, resume=True, **run))
    assert load_checkpoint(out / "checkpoint.pt")["config"]["task"] == "env:pendulum"
    mine = GymEnv("Pendulum-v1")
    again = train(env=mine, **run)
    assert [r["avg_reward"] for r in again.curve] == [r["avg_reward"] for r in straight.curve]
    assert not mine.is_closed  # the caller's env is left open
    mine.close()


def test_an_env_objects_run_is_named_by_its_gym_id_so_another_env_cannot_resume_it(tmp_path):
    from torchrl.envs import GymEnv, StepCounter, TransformedEnv

    from rrcc_torch.trainers import CheckpointError

    out, run = tmp_path / "run", {"steps": 100, "window": 100, "seed": 0}
    pendulum = GymEnv("Pendulum-v1")
    train(env=pendulum, out=out, **run)
    assert load_checkpoint(out / "checkpoint.pt")["config"]["task"] == "env:GymEnv(Pendulum-v1)"
    car = GymEnv("MountainCarContinuous-v0")
    with pytest.raises(CheckpointError, match=r"env:GymEnv\(Pendulum-v1\)"):
        train(env=car, out=out, resume=True, steps=200)
    wrapped = TransformedEnv(GymEnv("Pendulum-v1"), StepCounter())
    assert train(env=wrapped, **run).config.task == "env:TransformedEnv(Pendulum-v1)"
    for env in (pendulum, car, wrapped):
        env.close()


def test_a_run_of_an_env_object_named_before_its_gym_id_resumes_with_that_env(tmp_path):
    from torchrl.envs import GymEnv

    from rrcc_torch.trainers.checkpoint import save_checkpoint

    out, run = tmp_path / "run", {"steps": 200, "window": 100, "checkpoint_every": 100,
                                  "seed": 4}
    straight = train(env=GymEnv("Pendulum-v1"), **run)
    train(env=GymEnv("Pendulum-v1"), out=out, stop_after=100, **run)
    state = load_checkpoint(out / "checkpoint.pt")
    state["config"]["task"] = "env:GymEnv"  # as runs were named before
    save_checkpoint(out / "checkpoint.pt", state)
    resumed = train(env=GymEnv("Pendulum-v1"), out=out, resume=True)
    _same_run(straight, resumed)
    assert load_checkpoint(out / "checkpoint.pt")["config"]["task"] == "env:GymEnv"


def test_an_env_objects_run_resumes_in_a_new_process_given_the_same_env(tmp_path):
    import subprocess
    import sys

    from torchrl.envs import GymEnv

    out, run = tmp_path / "run", {"steps": 200, "window": 100, "checkpoint_every": 100,
                                  "seed": 6}
    straight = train(env=GymEnv("Pendulum-v1"), **run)
    train(env=GymEnv("Pendulum-v1"), out=out, stop_after=100, **run)
    script = ("from torchrl.envs import GymEnv\n"
              "from rrcc_torch.trainers import train\n"
              f"train(env=GymEnv('Pendulum-v1'), out={str(out)!r}, resume=True)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    resumed = train(env=GymEnv("Pendulum-v1"), out=out, resume=True)  # finished: read back
    _same_run(straight, resumed)
