"""Online training, exact resume, checkpoint safety, the CLI, and TorchRL's own Trainer."""

import subprocess
import sys

import pytest
import torch

from rrcc_torch.trainers import CheckpointError, load_checkpoint, train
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
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(corrupt)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:2000])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_checkpoint(truncated)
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
        (["train", "--task", "crawler-9"], "invalid choice: 'crawler-9' (choose from"),
        (["train", "--algo", "ppo"], "invalid choice: 'ppo' (choose from"),
        (["reproduce", "fig99"], "invalid choice: 'fig99' (choose from"),
        (["train", "--steps", "many"], "invalid int value"),
        (["train", "--steps", "0"], "must be >= 1, got 0"),
        (["reproduce", "fig7", "--workers", "-1"], "must be >= 1, got -1"),
        (["eval", "no-such-policy"], "neither a checkpoint file nor a pretrained name"),
        (["eval", "crawler-3"], "no pretrained policy 'crawler-3'; shipped:"),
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
    from rrcc_torch.trainers.cli import DEFAULT_STEPS, DEFAULT_TASK
    from rrcc_torch.trainers.evaluate import average_reward
    from rrcc_torch.trainers.tasks import get_task

    assert DEFAULT_TASK == "crawler-1"
    result = train(task=DEFAULT_TASK, algo="ngac", steps=DEFAULT_STEPS, seed=0)
    env = get_task(DEFAULT_TASK).env(0)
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


def test_cli_resume_without_steps_keeps_the_runs_length(tmp_path):
    out = tmp_path / "cli"
    base = ["train", "--task", "target-2", "--window", "100", "--out", str(out), "--no-progress",
            "--logger", "none"]
    cli_main(base + ["--steps", "200"])
    cli_main(base + ["--resume"])  # the default 15,000 would be a different run; it keeps 200
    assert load_checkpoint(out / "checkpoint.pt")["step"] == 200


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
