"""The ``rrcc`` command's help: complete, with units and defaults, and quick (torch-free)."""

import subprocess
import sys

import pytest

from rrcc_torch.trainers.cli import _parser, main

COMMANDS = ["train", "eval", "render", "reproduce", "paper report", "paper longer",
            "paper pretrain"]


def _subparser(command):
    parser = _parser()
    for word in command.split():
        parser = next(a for a in parser._actions if a.dest in ("command", "paper_command")
                      ).choices[word]
    return parser


def test_help_of_every_command_loads_neither_torch_nor_torchrl():
    script = (
        "import sys\n"
        "from rrcc_torch.trainers.cli import main\n"
        f"for argv in [['--help']] + [[*c.split(), '--help'] for c in {COMMANDS!r}]:\n"
        "    try:\n"
        "        main(argv)\n"
        "    except SystemExit:\n"
        "        pass\n"
        "heavy = sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'torchrl', 'numpy',"
        " 'numba', 'pybullet', 'matplotlib'})\n"
        "print('loaded:', heavy, file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          check=True)
    assert "loaded: []" in done.stderr
    assert "usage: rrcc reproduce" in done.stdout


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_has_help_stating_its_default(command):
    sub = _subparser(command)
    for action in sub._actions:
        if action.dest == "help" or not action.option_strings:
            continue
        assert action.help, f"{command} {action.option_strings[0]} has no help"
        if action.nargs != 0 and not action.required:  # takes a value: say what it defaults to
            assert "default" in action.help, f"{command} {action.option_strings[0]}"


def test_eval_states_the_unit_of_the_average_reward_and_the_shipped_policy_a_task_loads(capsys):
    main(["eval", "crawler-2", "--steps", "20"])
    assert "crawler-2 (crawler-2-ngac): average reward over 20 steps, in cm per decision step: " \
        "policy" in capsys.readouterr().out


def test_eval_takes_a_gymnasium_task_with_a_shipped_policy(capsys):
    main(["eval", "Pendulum-v1", "--steps", "50"])
    assert "Pendulum-v1 (Pendulum-v1-ngac-lambda): average reward over 50 steps, in reward " \
        "per decision step" in capsys.readouterr().out


def test_a_fresh_train_gets_its_algos_defaults_not_the_values_older_files_ran_with(tmp_path):
    # the values a saved config predates apply to saved configs only (a resume); a new run
    # of ngac-lambda has its escape and its target's anneal
    from rrcc_torch.trainers import TrainConfig, load_checkpoint

    out = tmp_path / "run"
    main(["train", "--env", "Pendulum-v1", "--algo", "ngac-lambda", "--steps", "100",
          "--window", "100", "--out", str(out), "--no-progress"])
    saved = load_checkpoint(out / "checkpoint.pt")["config"]
    expected = TrainConfig(task="Pendulum-v1", algo="ngac-lambda", steps=100, window=100)
    expected.check()
    for key in ("uniform_on_repeat", "repeat_of", "entropy_anneal", "epsilon"):
        assert saved[key] == getattr(expected, key), key
    assert (saved["uniform_on_repeat"], saved["repeat_of"]) == (1, "observation")


def test_train_names_settings_that_do_not_go_together_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(SystemExit):
        main(["train", "--env", "Pendulum-v1", "--algo", "ngac-lambda", "--update", "sgd",
              "--steps", "100", "--window", "100", "--out", str(out)])
    assert "learns by its in-place update only: update must be 'step'" in \
        capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("argv, said", [
    (["train", "--step", "100"], "rrcc train: error: unrecognized arguments: --step 100"),
    (["train", "--gama", "0.9"], "rrcc train: error: unrecognized arguments: --gama 0.9"),
    (["eval", "crawler-1", "--step", "5"], "rrcc eval: error: unrecognized arguments: --step"),
    (["paper", "report", "--bogus"], "rrcc paper report: error: unrecognized arguments: --bogus"),
])
def test_a_mistyped_flag_is_an_error_in_its_commands_usage_not_an_abbreviation(argv, said,
                                                                              capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    command = " ".join(argv[:2]) if argv[0] == "paper" else argv[0]
    assert said in err and f"usage: rrcc {command}" in err


def test_eval_takes_a_runs_folder_for_its_checkpoint(tmp_path, capsys):
    out = tmp_path / "run"
    main(["train", "--task", "target-2", "--steps", "100", "--window", "50", "--out", str(out),
          "--no-progress"])
    main(["eval", str(out), "--steps", "20"])
    by_folder = capsys.readouterr().out.splitlines()[-1]
    main(["eval", str(out / "checkpoint.pt"), "--steps", "20"])
    assert capsys.readouterr().out.splitlines()[-1] == by_folder
    with pytest.raises(SystemExit):
        main(["eval", str(tmp_path), "--steps", "20"])
    assert "is a folder without a checkpoint.pt" in capsys.readouterr().err
