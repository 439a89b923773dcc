"""Bad input to the envs, trainers and CLI gets a clear error, not a crash or a traceback."""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from torchrl.envs import EnvBase

import rrcc_torch.envs  # noqa: F401  (registers the gymnasium ids)
from rrcc_torch.envs import ArmBatchEnv, ArmEnv, CrawlerEnv
from rrcc_torch.trainers import CheckpointError, load_checkpoint, train
from rrcc_torch.trainers.checkpoint import save_checkpoint
from rrcc_torch.trainers.cli import main as cli_main
from rrcc_torch.trainers.evaluate import (
    BASELINE_STREAM,
    PRETRAINED_DIR,
    average_reward,
    eval_seed,
    load_policy,
)
from rrcc_torch.trainers.tasks import get_task

ENVS: dict[str, Callable[[], EnvBase]] = {
    "crawler": lambda: CrawlerEnv(legs=1),
    "arm": lambda: ArmEnv(links=4),
    "arm-batch": lambda: ArmBatchEnv(links=4, num_envs=2),
}


def _render(env: EnvBase, width, height) -> np.ndarray:
    return env.render(0, width, height) if isinstance(env, ArmBatchEnv) else env.render(width,
                                                                                         height)


@pytest.fixture
def no_pybullet_render(monkeypatch):
    """Make reaching PyBullet's renderer fail: a size refused after it would crash the test."""
    import rrcc_torch.envs.arm as arm
    import rrcc_torch.envs.crawler as crawler

    def boom(*args, **kwargs):
        raise AssertionError("a bad image size reached PyBullet's getCameraImage")

    monkeypatch.setattr(crawler, "tiny_render", boom)
    monkeypatch.setattr(arm, "tiny_render", boom)


# -- envs --------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", sorted(ENVS))
@pytest.mark.parametrize("width, height, bad", [
    (-1, 24, "width"), (10, -5, "height"), (0, 24, "width"), (24, 0, "height"),
    (32.5, 24, "width"), ("32", 24, "width"), (True, 24, "width"), (24, None, "height"),
])
def test_render_refuses_sizes_that_are_not_ints_of_at_least_one_before_pybullet_sees_them(
        kind, width, height, bad, no_pybullet_render, monkeypatch):
    env = ENVS[kind]()
    try:
        with pytest.raises(ValueError, match=f"{bad} must be an int >= 1 \\(pixels\\), got"):
            _render(env, width, height)
        monkeypatch.undo()  # PyBullet's renderer back
        assert _render(env, np.int64(8), 6).shape == (6, 8, 3)  # still usable; NumPy ints work
    finally:
        env.close()


@pytest.mark.parametrize("index", [3, -1, 1.0, "0", True])
def test_arm_batch_render_refuses_an_index_that_names_no_arm(index):
    env = ArmBatchEnv(links=4, num_envs=3)
    try:
        with pytest.raises(ValueError, match=r"index must be an int in \[0, 3\)"):
            env.render(index, 8, 6)
        assert env.render(2, 8, 6).shape == (6, 8, 3)
    finally:
        env.close()


@pytest.mark.parametrize("kind", sorted(ENVS))
def test_step_reset_and_render_of_a_closed_env_say_it_is_closed(kind):
    env = ENVS[kind]()
    td = env.reset()
    td["action"] = env.action_spec.zero()
    env.close()
    name = type(env).__name__
    for call in (env.reset, lambda: env.step(td), lambda: _render(env, 8, 6),
                 lambda: env.rollout(2)):
        with pytest.raises(RuntimeError, match=f"{name} is closed"):
            call()


@pytest.mark.parametrize("env_id, options", [("rrcc/Crawler-v0", {"legs": 1}),
                                             ("rrcc/Arm-v0", {"links": 4})])
def test_gym_step_reset_and_render_of_a_closed_env_say_it_is_closed(env_id, options):
    env = gym.make(env_id, render_mode="rgb_array", **options)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    env.close()
    inner = env.unwrapped
    for call in (inner.reset, lambda: inner.step(action), inner.render):
        with pytest.raises(RuntimeError, match=f"{type(inner).__name__} is closed"):
            call()


@pytest.mark.parametrize("kind", sorted(ENVS))
def test_step_without_an_action_entry_says_the_entry_is_missing(kind):
    env = ENVS[kind]()
    try:
        td = env.reset()
        with pytest.raises(ValueError, match='the "action" entry is missing'):
            env.step(td.exclude("action"))
        td["action"] = env.action_spec.zero()
        assert env.step(td)["next", "joint_angles"].shape == env.action_spec.shape  # usable
    finally:
        env.close()


# -- evaluation --------------------------------------------------------------------------------
def test_seeded_random_baseline_on_target_2_does_not_replay_the_envs_own_targets():
    def baseline(seed):
        env = get_task("target-2").env(seed)
        try:
            return average_reward(env, None, 200, seed=seed)
        finally:
            env.close()

    first = baseline(0)
    assert first < 0.5  # about 2 pi sigma^2 = 0.14; the seed's own stream gave exactly 1.0
    assert baseline(0) == first  # still reproducible
    assert eval_seed(0, BASELINE_STREAM) != 0


def _policy_average(capsys, seed: int) -> float:
    cli_main(["eval", "crawler-1", "--steps", "30", "--seed", str(seed)])
    return float(re.search(r"policy (-?[\d.]+)", capsys.readouterr().out).group(1))


def test_cli_eval_seed_seeds_the_policys_own_draws(capsys):
    # crawler-1 has no randomness of its own: only the policy's draws change with the seed
    one, two, again = (_policy_average(capsys, s) for s in (1, 2, 1))
    assert one != two
    assert one == again


# -- checkpoints -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("good")
    train(task="target-2", steps=100, seed=0, window=50, out=out)
    return out / "checkpoint.pt"


def _edited(good: Path, tmp_path: Path, edit: Callable[[dict], None]) -> Path:
    payload = torch.load(good, weights_only=True)
    edit(payload)
    payload.pop("format")
    return save_checkpoint(tmp_path / "run" / "checkpoint.pt", payload)


def _set(*keys, value):
    def edit(payload):
        target = payload
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value
    return edit


LOAD_CASES = {
    "no task": (lambda p: p["config"].pop("task"), r"config without \['task'\]"),
    "config a string": (_set("config", value="target-2"), "config of type str"),
    "loss a number": (_set("loss", value=5), "loss of type int"),
    "unknown task": (_set("config", "task", value="crawler-9"), "unknown task 'crawler-9'"),
    "task not a name": (_set("config", "task", value=["target-2"]), "task is"),
    "bad seed": (_set("config", "seed", value=-1), "seed must be an int"),
    "step a string": (_set("step", value="100"), "step '100', not an int >= 0"),
}


@pytest.mark.parametrize("case", sorted(LOAD_CASES))
def test_checkpoints_with_bad_contents_raise_checkpoint_error_naming_the_problem(
        case, good_run, tmp_path, capsys):
    edit, message = LOAD_CASES[case]
    bad = _edited(good_run, tmp_path, edit)
    with pytest.raises(CheckpointError, match=message):
        load_policy(bad)
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["eval", str(bad), "--steps", "5"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "rrcc eval: error:" in err and "Traceback" not in err


def test_a_policy_with_nan_parameters_is_refused_when_loaded(good_run, tmp_path):
    def poison(payload):
        payload["loss"]["actor_network.theta"][0] = float("nan")

    with pytest.raises(CheckpointError, match=r"NaN or inf in the policy's \['theta'\]"):
        load_policy(_edited(good_run, tmp_path, poison))


RESUME_CASES = {
    "truncated actions": (lambda p: p.update(actions=p["actions"][:40]),
                          r"not the integer cells \(100, 2\)"),
    "actions off the grid": (lambda p: p.update(actions=p["actions"] + 1000), "off the grid"),
    "float actions": (lambda p: p.update(actions=p["actions"].float()), "integer cells"),
    "no rng": (lambda p: p.pop("rng"), r"lacks the entries \['rng'\]"),
    "bad rng": (_set("rng", "policy", value=torch.zeros(3, dtype=torch.uint8)),
                "bad 'policy' RNG state"),
    "bad seconds": (_set("seconds", value="7"), "seconds '7'"),
    "bad window": (_set("window", value=[0.0]), "has a window"),
    "loss of another learner": (_set("loss", value={"theta": torch.zeros(2)}),
                                "does not fit the target-2 ngac learner"),
}


@pytest.mark.parametrize("case", sorted(RESUME_CASES))
def test_resume_from_a_damaged_checkpoint_raises_checkpoint_error_naming_the_problem(
        case, good_run, tmp_path, capsys):
    edit, message = RESUME_CASES[case]
    bad = _edited(good_run, tmp_path, edit)
    with pytest.raises(CheckpointError, match=message):
        train(task="target-2", steps=200, seed=0, window=50, out=bad.parent, resume=True)
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["train", "--task", "target-2", "--steps", "200", "--window", "50", "--out",
                  str(bad.parent), "--resume", "--no-progress", "--logger", "none"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "rrcc train: error:" in err and "Traceback" not in err


def test_resume_from_a_shipped_pretrained_file_says_it_lacks_what_a_resume_needs(tmp_path,
                                                                                capsys):
    out = tmp_path / "run"
    out.mkdir()
    shutil.copyfile(PRETRAINED_DIR / "crawler-1-ngac.pt", out / "checkpoint.pt")
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["train", "--task", "crawler-1", "--out", str(out), "--resume",
                  "--no-progress", "--logger", "none"])
    assert exit_info.value.code == 2
    assert "lacks the entries ['seconds', 'rng', 'actions'] that a resume needs" in \
        capsys.readouterr().err


def test_the_checks_leave_a_valid_checkpoint_loading_and_resuming_as_before(good_run, tmp_path):
    payload = load_checkpoint(good_run, task="target-2", algo="ngac")
    assert payload["step"] == 100
    out = tmp_path / "run"
    out.mkdir()
    shutil.copyfile(good_run, out / "checkpoint.pt")
    shutil.copyfile(good_run.parent / "curve.csv", out / "curve.csv")
    resumed = train(task="target-2", steps=200, seed=0, window=50, out=out, resume=True)
    straight = train(task="target-2", steps=200, seed=0, window=50)
    assert torch.equal(resumed.policy.theta, straight.policy.theta)


# -- the CLI's paths ---------------------------------------------------------------------------
@pytest.mark.parametrize("gif, message", [
    ("out.txt", "must be a file name ending in .gif, got"),
    ("folder.gif", "is a folder, not a .gif file to write"),
    ("afile/x.gif", "afile is a file, not a folder"),
])
def test_cli_render_checks_the_gif_path_before_rendering(gif, message, tmp_path, capsys,
                                                         monkeypatch):
    (tmp_path / "folder.gif").mkdir()
    (tmp_path / "afile").write_text("")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["render", "crawler-1", "--gif", gif, "--steps", "1"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "rrcc render: error: argument --gif: " in err and message in err


def test_cli_train_out_that_is_a_file_is_an_argparse_error(tmp_path, capsys):
    existing = tmp_path / "notes.txt"
    existing.write_text("keep me\n")
    for out in (existing, existing / "run"):
        with pytest.raises(SystemExit) as exit_info:
            cli_main(["train", "--task", "target-2", "--steps", "50", "--out", str(out),
                      "--no-progress", "--logger", "none"])
        assert exit_info.value.code == 2
        assert (f"rrcc train: error: argument --out: {existing} is a file, not a folder"
                in capsys.readouterr().err)
    assert existing.read_text() == "keep me\n"


# -- train()'s arguments -----------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, message", [
    ({"resume": "no"}, "resume must be True or False, got 'no'"),
    ({"resume": 1}, "resume must be True or False, got 1"),
    ({"progress": "yes"}, "progress must be True or False, got 'yes'"),
    ({"on_window": 5}, "on_window must be a callable taking each window's row, or None, got 5"),
    ({"stop_after": 2.5}, "stop_after must be an int >= 1, got 2.5"),
    ({"stop_after": 0}, "stop_after must be an int >= 1, got 0"),
    ({"stop_after": "10"}, "stop_after must be an int >= 1, got '10'"),
])
def test_train_refuses_bad_call_options_before_building_an_env(kwargs, message, tmp_path,
                                                               no_env):
    with pytest.raises(ValueError) as info:
        train(task="target-2", steps=100, window=50, out=tmp_path, **kwargs)
    assert message in str(info.value)
    assert not any(tmp_path.iterdir())
