"""Online training, exact resume, checkpoint safety, the CLI, and TorchRL's own Trainer."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from rrcc_torch.trainers import CheckpointError, TrainConfig, get_task, load_checkpoint, train
from rrcc_torch.trainers.cli import main as cli_main


@pytest.mark.timeout(900)
def test_interrupted_and_resumed_run_ends_with_identical_parameters(tmp_path):
    straight = train(task="crawler-1", algo="ngac", steps=2000, seed=3, checkpoint_every=500,
                     out=tmp_path / "straight")
    train(task="crawler-1", algo="ngac", steps=2000, seed=3, checkpoint_every=500,
          out=tmp_path / "resumed", stop_after=1000)
    interrupted = load_checkpoint(tmp_path / "resumed" / "checkpoint.pt")
    assert interrupted["step"] == 1000
    resumed = train(task="crawler-1", algo="ngac", steps=2000, seed=3, checkpoint_every=500,
                    out=tmp_path / "resumed", resume=True)
    for (name, a), (_, b) in zip(straight.loss.state_dict().items(),
                                 resumed.loss.state_dict().items(), strict=True):
        assert torch.equal(a, b), name
    assert [r["avg_reward"] for r in straight.curve] == [r["avg_reward"] for r in resumed.curve]


def test_qlearning_resume_mid_window_is_exact_in_parameters_and_curve(tmp_path):
    a = train(task="target-2", algo="qlearning", steps=600, seed=0, window=100,
              checkpoint_every=100, out=tmp_path / "a")
    train(task="target-2", algo="qlearning", steps=600, seed=0, window=100, checkpoint_every=100,
          out=tmp_path / "b", stop_after=250)  # stops in the middle of a window
    b = train(task="target-2", algo="qlearning", steps=600, seed=0, window=100,
              checkpoint_every=100, out=tmp_path / "b", resume=True)
    assert torch.equal(a.policy.theta, b.policy.theta)
    assert [r["avg_reward"] for r in a.curve] == [r["avg_reward"] for r in b.curve]


def test_sgd_route_trains_exactly_like_the_in_place_step():
    a = train(task="target-2", algo="ngac", steps=300, seed=1, window=100, update="step")
    b = train(task="target-2", algo="ngac", steps=300, seed=1, window=100, update="sgd")
    assert torch.allclose(a.policy.theta, b.policy.theta, atol=1e-5)
    assert torch.allclose(a.loss.critic_weights, b.loss.critic_weights, atol=1e-4)


def test_corrupt_truncated_and_foreign_checkpoints_give_clear_errors(tmp_path):
    train(task="target-2", steps=100, seed=0, window=50, out=tmp_path / "run")
    good = tmp_path / "run" / "checkpoint.pt"
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"\x00not a checkpoint" * 10)
    with pytest.raises(CheckpointError, match="corrupt") as caught:
        load_checkpoint(corrupt)
    assert "weights_only set to False" not in str(caught.value)  # torch's advice is not ours
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:2000])
    with pytest.raises(CheckpointError, match="corrupt, truncated"):
        load_checkpoint(truncated)
    text = tmp_path / "notes.txt"
    text.write_text("not a checkpoint\n")
    with pytest.raises(CheckpointError, match="not a readable rrcc checkpoint"):
        load_checkpoint(text)
    with pytest.raises(CheckpointError, match="task 'target-2', not 'crawler-2'"):
        load_checkpoint(good, task="crawler-2")
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not an rrcc checkpoint"):
        load_checkpoint(other)
    with pytest.raises(CheckpointError, match="task 'target-2'"):
        train(task="crawler-1", steps=100, out=tmp_path / "run", resume=True)


def test_checkpoints_load_with_weights_only(tmp_path):
    train(task="target-2", steps=100, seed=0, window=50, out=tmp_path)
    payload = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert payload["step"] == 100 and payload["config"]["task"] == "target-2"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--task", "crawler-9"], "unknown task 'crawler-9'; choose one of ['arm-4'"),
        (["train", "--algo", "ppo"], "invalid choice: 'ppo' (choose from"),
        (["reproduce", "fig99"], "invalid choice: 'fig99' (choose from"),
        (["train", "--steps", "many"], "invalid int value"),
        (["train", "--steps", "0"], "must be >= 1, got 0"),
        (["reproduce", "fig7", "--workers", "-1"], "must be >= 1, got -1"),
        (["eval", "no-such-policy"], "neither a checkpoint file nor a pretrained name"),
        (["eval", "crawler-4-qlearning"], "no pretrained policy 'crawler-4-qlearning'; shipped:"),
        (["train", "--seed", "-1"], "must be an int in [0, 2**62], got -1"),
        (["train", "--seed", "0.5"], "invalid int value: '0.5'"),
        (["eval", "crawler-1", "--seed", "-1"], "must be an int in [0, 2**62], got -1"),
        (["render", "crawler-1", "--gif", "x.gif", "--seed", "-3"], "got -3"),
        (["train", "--alpha-p", "nan"], "must be a finite number > 0, got nan"),
        (["train", "--alpha-p", "-1"], "must be a finite number > 0, got -1"),
        (["train", "--alpha-p", "inf"], "must be a finite number > 0, got inf"),
        (["train", "--alpha-p", "fast"], "invalid float value: 'fast'"),
        (["reproduce", "fig7", "--steps", "1500"], "multiple of 1000 (the curve's window"),
        (["reproduce", "curves", "--steps", "999"], "must be a multiple of 1000"),
    ],
)
def test_cli_bad_arguments_get_argparse_messages_naming_allowed_values(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli_main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_train_writes_curve_plot_and_checkpoint(tmp_path):
    out = tmp_path / "cli"
    cmd = [sys.executable, "-m", "rrcc_torch.trainers.cli", "train", "--task", "target-2",
           "--steps", "200", "--window", "100", "--out", str(out), "--no-progress"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "last window average reward" in done.stdout
    assert {"curve.csv", "curve.png", "checkpoint.pt"} <= {p.name for p in out.iterdir()}
    assert (out / "logs").is_dir()  # TorchRL's CSV logger
    evaluated = subprocess.run([sys.executable, "-m", "rrcc_torch.trainers.cli", "eval",
                                str(out / "checkpoint.pt"), "--steps", "100"],
                               capture_output=True, text=True, check=True)
    assert "uniform random" in evaluated.stdout


def test_torchrl_trainer_updates_our_policy_exactly_like_the_plain_online_loop(tmp_path):
    from torchrl.collectors import Collector
    from torchrl.trainers import Trainer

    from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss
    from rrcc_torch.toy import TargetEnv

    def parts():
        env = TargetEnv(seed=0)
        policy = GibbsBoltzmannPolicy.from_specs(env.observation_spec, env.action_spec,
                                                 cells=10, seed=0)
        loss = NGACLoss(policy)
        collector = Collector(env, policy, frames_per_batch=1, total_frames=50,
                              auto_register_policy_transforms=False)
        return policy, loss, collector

    policy, loss, collector = parts()
    trainer = Trainer(collector=collector, total_frames=50, frame_skip=1, loss_module=loss,
                      optimizer=loss.make_optimizer(alpha_p=0.01), optim_steps_per_batch=1,
                      clip_grad_norm=False, progress_bar=False,
                      save_trainer_file=tmp_path / "trainer.pt")
    trainer.train()
    plain_policy, plain_loss, plain_collector = parts()
    optimizer = plain_loss.make_optimizer(alpha_p=0.01)
    for batch in plain_collector:  # one SGD step of the summed loss_* terms per transition
        out = plain_loss(batch)
        optimizer.zero_grad()
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        optimizer.step()
    assert policy.theta.abs().sum() > 0
    for (name, a), (_, b) in zip(loss.state_dict().items(), plain_loss.state_dict().items(),
                                 strict=True):
        assert torch.equal(a, b), name


@pytest.mark.timeout(1200)  # about a minute on a quiet 2-core machine
def test_default_crawler_1_training_ends_clearly_above_the_random_policy():
    from rrcc_torch.trainers.evaluate import average_reward
    from rrcc_torch.trainers.tasks import get_task

    assert TrainConfig().task == "crawler-1"
    result = train()  # the defaults of a bare `rrcc train`
    env = get_task("crawler-1").env(0)
    random = average_reward(env, None, steps=2000)
    env.close()
    assert abs(random) < 0.1  # the random policy does not drift (cm per step)
    assert result.curve[-1]["avg_reward"] > random + 0.15


def test_cli_render_writes_a_gif_of_a_trained_policy(tmp_path):
    from PIL import Image

    train(task="crawler-1", steps=50, seed=0, window=50, out=tmp_path / "run")
    gif = tmp_path / "gait.gif"
    cli_main(["render", str(tmp_path / "run" / "checkpoint.pt"), "--gif", str(gif),
              "--steps", "3"])
    with Image.open(gif) as image:
        assert image.n_frames == 4 and image.size[0] > 0


def test_cli_render_draws_a_gymnasium_run_or_names_the_missing_renderer(tmp_path, capsys):
    """MuJoCo renders off-screen (EGL); Pendulum-v1 draws with pygame, which the dev extra
    leaves out: then the command names it and writes nothing."""
    import importlib.util

    from PIL import Image

    train(env="Swimmer-v5", steps=100, window=100, warmup_steps=100, out=tmp_path / "swim")
    gif = tmp_path / "swim.gif"
    cli_main(["render", str(tmp_path / "swim" / "checkpoint.pt"), "--gif", str(gif), "--steps",
              "2"])
    with Image.open(gif) as image:
        assert image.n_frames == 3 and image.size == (480, 480)
    train(env="Pendulum-v1", steps=100, window=100, out=tmp_path / "pend")
    gif = tmp_path / "pend.gif"
    argv = ["render", str(tmp_path / "pend" / "checkpoint.pt"), "--gif", str(gif), "--steps", "2"]
    if importlib.util.find_spec("pygame") is not None:
        cli_main(argv)
        assert gif.is_file()
        return
    with pytest.raises(SystemExit) as exit_info:
        cli_main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "task 'Pendulum-v1' cannot render on this machine" in err and "pygame" in err
    assert not gif.exists()


def test_cli_reports_a_corrupt_checkpoint_as_a_usage_error(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["eval", str(bad)])
    assert exit_info.value.code == 2
    assert "rrcc eval: error:" in capsys.readouterr().err


def test_resume_refuses_changed_settings_and_a_shorter_run_but_extends_a_longer_one(tmp_path):
    out = tmp_path / "run"
    train(task="target-2", steps=200, seed=0, window=100, out=out)
    with pytest.raises(ValueError, match=r"alpha_p 0.001 -> 0.5"):
        train(task="target-2", steps=200, seed=0, window=100, alpha_p=0.5, out=out, resume=True)
    with pytest.raises(ValueError, match="already at step 200, past steps=100"):
        train(task="target-2", steps=100, seed=0, window=100, out=out, resume=True)
    longer = train(task="target-2", steps=300, seed=0, window=100, out=out, resume=True)
    assert [r["step"] for r in longer.curve] == [100.0, 200.0, 300.0]
    straight = train(task="target-2", steps=300, seed=0, window=100)
    assert torch.equal(longer.policy.theta, straight.policy.theta)


def test_a_python_resume_keeps_the_runs_own_settings_where_none_are_given(tmp_path):
    out = tmp_path / "run"
    first = train(task="target-2", steps=200, seed=3, window=100, gamma=0.95, out=out)
    again = train(out=out, resume=True)  # its task, gamma and length, not the defaults
    assert again.config.task == "target-2" and again.config.gamma == 0.95
    assert load_checkpoint(out / "checkpoint.pt")["step"] == 200  # finished: not extended
    assert again.curve == first.curve
    longer = train(out=out, resume=True, steps=300)
    straight = train(task="target-2", steps=300, seed=3, window=100, gamma=0.95)
    assert torch.equal(longer.policy.theta, straight.policy.theta)
    with pytest.raises(ValueError, match=r"gamma 0.95 -> 0.9"):  # a setting given must match
        train(out=out, resume=True, steps=300, gamma=0.9)


def test_a_resume_accepts_the_grid_and_sweeps_it_ran_with_named_at_their_defaults(tmp_path):
    out = tmp_path / "run"
    train(task="target-2", steps=200, seed=0, window=100, out=out)  # cells, sweeps: None
    cells = get_task("target-2").cells
    train(out=out, resume=True, steps=300, cells=cells, sweeps=10)  # 20 cells, 5 x 2 sweeps
    train(out=out, resume=True, steps=400, cells=(cells, cells))
    for other, message in (({"cells": 7}, r"cells \(20, 20\) -> 7"),
                           ({"sweeps": 4}, r"sweeps 10 -> 4")):
        with pytest.raises(ValueError, match=message):
            train(out=out, resume=True, steps=500, **other)


def test_cli_resume_without_steps_keeps_the_runs_length_and_checkpoint_interval(tmp_path):
    out = tmp_path / "cli"
    base = ["train", "--task", "target-2", "--window", "100", "--out", str(out), "--no-progress",
            "--logger", "none"]
    cli_main(base + ["--steps", "200", "--checkpoint-every", "100"])
    cli_main(base + ["--resume"])  # the default 15,000 would be a different run; it keeps 200
    config = load_checkpoint(out / "checkpoint.pt")["config"]
    assert load_checkpoint(out / "checkpoint.pt")["step"] == 200
    assert config["checkpoint_every"] == 100  # not the default 10,000
    cli_main(base + ["--resume", "--steps", "300", "--checkpoint-every", "50"])
    assert load_checkpoint(out / "checkpoint.pt")["config"]["checkpoint_every"] == 50


def test_cli_eval_seeds_the_random_baseline_too(capsys):
    argv = ["eval", "crawler-1", "--steps", "200", "--seed", "7"]
    cli_main(argv)
    first = capsys.readouterr().out
    cli_main(argv)
    assert capsys.readouterr().out == first  # policy and uniform random both repeat
    state = torch.get_rng_state()
    from rrcc_torch.trainers.evaluate import average_reward
    from rrcc_torch.trainers.tasks import get_task

    env = get_task("target-2").env(0)
    average_reward(env, None, 20, seed=3)
    env.close()
    assert torch.equal(torch.get_rng_state(), state)  # the global generator is left as it was


def test_the_largest_documented_seed_trains(tmp_path):
    result = train(task="target-2", steps=50, window=50, seed=2**62, out=tmp_path / "big")
    assert result.config.seed == 2**62 and len(result.curve) == 1
    with pytest.raises(ValueError, match=r"seed must be an int in \[0, 2\*\*62\]"):
        train(task="target-2", steps=50, window=50, seed=2**62 + 1)


def test_cli_reproduce_fig11_draws_a_reach_of_the_shipped_arm_policy(tmp_path, capsys):
    cli_main(["reproduce", "fig11", "--results", str(tmp_path)])
    assert (tmp_path / "fig11.png").stat().st_size > 0
    assert "fig11.png" in capsys.readouterr().out


def test_train_takes_a_logger_by_name_and_rejects_unknown_ones(tmp_path):
    result = train(task="target-2", steps=200, window=100, seed=0, out=tmp_path, logger="csv")
    logged = list((tmp_path / "logs").rglob("avg_reward.csv"))
    assert len(logged) == 1
    rows = logged[0].read_text().split()
    assert [float(r.split(",")[1]) for r in rows] == pytest.approx(
        [row["avg_reward"] for row in result.curve])
    with pytest.raises(ValueError, match=r"one of \('csv', 'tensorboard', 'none'\), got 'wandb'"):
        train(task="target-2", steps=100, window=100, logger="wandb")
    with pytest.raises(ValueError, match="give out="):
        train(task="target-2", steps=100, window=100, logger="csv")


@pytest.mark.parametrize(
    "field, value, error, message",
    [
        ("steps", 20.5, ValueError, "steps must be an int >= 1, got 20.5"),
        ("steps", "20", ValueError, "steps must be an int >= 1, got '20'"),
        ("steps", True, ValueError, "steps must be an int >= 1, got True"),
        ("steps", 0, ValueError, "steps must be an int >= 1, got 0"),
        ("window", 2.5, ValueError, "window must be an int >= 1, got 2.5"),
        ("window", -1, ValueError, "window must be an int >= 1, got -1"),
        ("checkpoint_every", 0, ValueError, "checkpoint_every must be an int >= 1, got 0"),
        ("checkpoint_every", None, ValueError, "checkpoint_every must be an int >= 1"),
        ("seed", None, ValueError, "seed must be an int in [0, 2**62], got None"),
        ("seed", "0", ValueError, "seed must be an int in [0, 2**62], got '0'"),
        ("seed", -1, ValueError, "seed must be an int in [0, 2**62], got -1"),
        ("seed", 2**62 + 1, ValueError, "seed must be an int in [0, 2**62]"),
        ("alpha_p", float("nan"), ValueError, "alpha_p must be a finite number > 0, got nan"),
        ("alpha_p", float("inf"), ValueError, "alpha_p must be a finite number > 0, got inf"),
        ("alpha_p", -1, ValueError, "alpha_p must be a finite number > 0, got -1"),
        ("alpha_p", 0.0, ValueError, "alpha_p must be a finite number > 0, got 0.0"),
        ("alpha_p", "0.001", ValueError, "alpha_p must be a finite number > 0, got '0.001'"),
    ],
)
def test_train_refuses_bad_numbers_naming_the_field_before_building_an_env(
        field, value, error, message, no_env):
    with pytest.raises(error) as info:
        train(**{"task": "target-2", "steps": 100, "window": 50, field: value})
    assert message in str(info.value)
    with pytest.raises(error):
        TrainConfig(task="target-2", **{field: value}).check()


def test_train_takes_numpy_numbers_as_the_same_run_and_saves_python_ones(tmp_path):
    plain = train(task="target-2", steps=200, window=100, seed=1, alpha_p=0.002)
    numpy = train(task="target-2", steps=np.int64(200), window=np.int32(100), seed=np.int64(1),
                  alpha_p=np.float64(0.002), checkpoint_every=np.int64(100), out=tmp_path)
    assert torch.equal(plain.policy.theta, numpy.policy.theta)
    assert [r["avg_reward"] for r in plain.curve] == [r["avg_reward"] for r in numpy.curve]
    config = torch.load(tmp_path / "checkpoint.pt", weights_only=True)["config"]
    assert type(config["steps"]) is int and type(config["alpha_p"]) is float


def test_resume_without_out_is_refused_instead_of_training_from_scratch(no_env):
    with pytest.raises(ValueError, match="resume needs out="):
        train(task="target-2", steps=100, window=50, resume=True)


@pytest.mark.parametrize("steps, error", [(0, ValueError), (-5, ValueError), (2.5, ValueError),
                                          ("10", ValueError)])
def test_average_reward_needs_an_int_number_of_steps_of_at_least_one(steps, error):
    from rrcc_torch.trainers import average_reward, get_task

    env = get_task("target-2").env(0)
    try:
        with pytest.raises(error, match="steps must be an int >= 1"):
            average_reward(env, None, steps)
    finally:
        env.close()


def test_tensorboard_logger_without_the_package_says_to_install_it(tmp_path, capsys,
                                                                   monkeypatch):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # import fails
    with pytest.raises(ImportError, match="pip install tensorboard"):
        train(task="target-2", steps=100, window=50, logger="tensorboard", out=tmp_path / "a")
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["train", "--task", "target-2", "--steps", "100", "--logger", "tensorboard",
                  "--out", str(tmp_path / "b"), "--no-progress"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "rrcc train: error: --logger tensorboard needs the tensorboard package" in err
    assert "pip install tensorboard" in err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_cli_train_shorter_than_a_window_says_no_window_finished(tmp_path, capsys):
    cli_main(["train", "--task", "target-2", "--steps", "50", "--window", "100", "--out",
              str(tmp_path), "--no-progress", "--logger", "none"])
    out = capsys.readouterr().out
    assert "50 steps, no window of 100 steps finished" in out
    assert "nan" not in out


def test_cli_render_of_a_task_without_a_renderer_is_a_usage_error(tmp_path, capsys):
    train(task="target-2", steps=50, seed=0, window=50, out=tmp_path / "run")
    gif = tmp_path / "x.gif"
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["render", str(tmp_path / "run" / "checkpoint.pt"), "--gif", str(gif)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "rrcc render: error: task 'target-2' has no renderer" in err
    assert "arm-4, arm-8, crawler-1, crawler-2, crawler-3, crawler-4" in err
    assert not gif.exists()


def test_every_task_says_truly_whether_its_env_renders():
    from rrcc_torch.trainers.tasks import BUILT_IN, TASKS

    for task in (TASKS[name] for name in sorted(BUILT_IN)):
        env = task.env(0)
        try:
            assert callable(getattr(env, "render", None)) == task.renders, task.name
        finally:
            env.close()


@pytest.mark.parametrize("figure", ["fig2", "fig11", "fig12"])
@pytest.mark.parametrize("option", [["--steps", "1000"], ["--seeds", "2"], ["--workers", "1"],
                                    ["--backend", "ray"], ["--storage", "s3://bucket/x"]])
def test_cli_reproduce_figures_without_a_sweep_refuse_the_sweep_options(figure, option,
                                                                       tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["reproduce", figure, *option, "--results", str(tmp_path)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "rrcc reproduce: error: --steps, --seeds, --workers, --backend, --address and " \
           "--storage apply to the learning-curve figures only (fig7, fig8, fig9, fig10, " \
           f"fig13, fig14, curves); {figure} takes none of them (got {option[0]})" in err
    assert not any(tmp_path.iterdir())


# -- run folders: nothing finished is overwritten, each window logged once ---------------------
def _files(folder):
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_training_into_a_folder_that_holds_a_run_is_refused_and_keeps_the_run(tmp_path):
    from rrcc_torch.trainers import RunFolderError

    out = tmp_path / "run"
    train(task="target-2", steps=500, window=100, out=out, logger="csv")
    before = _files(out)
    with pytest.raises(RunFolderError, match=f"{out} already holds a run .*--resume.*--force"):
        train(task="target-2", steps=100, window=100, out=out, logger="csv")
    assert _files(out) == before
    fresh = train(task="target-2", steps=100, window=100, out=out, logger="csv", force=True)
    assert [r["step"] for r in fresh.curve] == [100.0]
    (out / "checkpoint.pt").unlink()  # a run killed before its first checkpoint: its logs
    with pytest.raises(RunFolderError, match="before its first checkpoint, so it cannot be "
                                             r"resumed; train into another out .*--force"):
        train(task="target-2", steps=100, window=100, out=out, logger="csv")
    logged = (out / "logs" / "train" / "scalars" / "avg_reward.csv").read_text().splitlines()
    assert [row.split(",")[0] for row in logged] == ["100"]  # the old run's logs went with it


def test_resume_from_a_folder_without_a_checkpoint_is_an_error_naming_it(tmp_path):
    from rrcc_torch.trainers import ResumeError

    out = tmp_path / "killed-early"
    out.mkdir()
    with pytest.raises(ResumeError, match=f"no checkpoint.pt in {out} to resume"):
        train(task="target-2", steps=300, window=100, out=out, resume=True)
    assert not any(out.iterdir())  # nothing trained, nothing written


def test_a_resumed_run_logs_each_window_once(tmp_path):
    out = tmp_path / "run"
    run = {"task": "target-2", "steps": 400, "window": 100, "checkpoint_every": 200}

    def ctrl_c_at_300(row):
        if row["step"] == 300:
            raise KeyboardInterrupt  # after the checkpoint at 200, before the next one

    with pytest.raises(KeyboardInterrupt):
        train(**run, out=out, logger="csv", on_window=ctrl_c_at_300)
    train(**run, out=out, logger="csv", resume=True)
    for name in ("avg_reward", "td_error"):
        rows = (out / "logs" / "train" / "scalars" / f"{name}.csv").read_text().splitlines()
        assert [row.split(",")[0] for row in rows] == ["100", "200", "300", "400"]
    straight = train(**run)
    logged = (out / "logs" / "train" / "scalars" / "avg_reward.csv").read_text().splitlines()
    assert [float(row.split(",")[1]) for row in logged] == \
        [r["avg_reward"] for r in straight.curve]


def test_the_progress_bar_says_it_compiles_then_rates_the_steps_after_the_first(tmp_path,
                                                                               capsys):
    train(task="target-2", steps=300, window=100, out=tmp_path / "run", progress=True)
    err = capsys.readouterr().err.replace("\r", "\n")
    assert "target-2 ngac (compiling kernels…)" in err
    last = [line for line in err.splitlines() if line.strip()][-1]
    assert last.startswith("target-2 ngac: 100%") and "300/300" in last


# -- cells: one number, or one per action axis -------------------------------------------------
def test_cells_one_per_action_axis_train_resume_exactly_and_come_from_the_cli(tmp_path):
    run = {"task": "target-2", "cells": (4, 7), "steps": 200, "window": 100,
           "checkpoint_every": 100}
    cut = train(**run, out=tmp_path / "cut", stop_after=100)
    assert cut.policy.action_coding.cells.tolist() == [4, 7]
    resumed = train(**run, out=tmp_path / "cut", resume=True)
    straight = train(**run)
    assert [r["avg_reward"] for r in resumed.curve] == [r["avg_reward"] for r in straight.curve]
    cli_main(["train", "--task", "target-2", "--cells", "4,7", "--steps", "100", "--window",
              "100", "--out", str(tmp_path / "cli"), "--no-progress"])
    assert load_checkpoint(tmp_path / "cli" / "checkpoint.pt")["config"]["cells"] == (4, 7)


@pytest.mark.parametrize("cells, message", [
    ((4, 7, 3), r"one per action axis \(2\), got 3: \[4, 7, 3\]"),
    ((4, 0), r"cells\[1\] must be an int >= 1, got 0"),
    ((), "cells must be an int >= 1 or one per axis, got an empty list"),
])
def test_cells_of_the_wrong_length_or_value_are_refused_and_no_run_is_written(tmp_path, cells,
                                                                             message):
    with pytest.raises(ValueError, match=message):
        train(task="target-2", cells=cells, steps=100, window=100, out=tmp_path / "run")
    assert not (tmp_path / "run").exists()  # no folder, no lock left behind


@pytest.mark.parametrize("argv, message", [
    (["--task", "target-2", "--cells", "4,7,9"], "cannot build the ngac agent for target-2: "
                                                 "cells must be one int, or one per action"),
    (["--env", "CartPole-v1"], "discrete actions are not supported"),
])
def test_cli_train_with_settings_that_do_not_fit_the_env_says_so_and_leaves_no_folder(
        tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["train", *argv, "--steps", "100", "--out", str(tmp_path / "run"),
                  "--no-progress"])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
