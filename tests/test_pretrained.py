"""Every shipped pretrained policy beats a uniform random policy on a fresh seed."""

import pytest
import torch

from rrcc_torch import GibbsBoltzmannPolicy
from rrcc_torch.trainers import load_pretrained, pretrained_manifest, pretrained_names
from rrcc_torch.trainers.evaluate import average_reward, task_of
from rrcc_torch.trainers.paper.pretrain import EVAL_SEED, beats_random
from rrcc_torch.trainers.tasks import get_task

NAMES = pretrained_names()
PAPER_TASKS = ["crawler-1", "crawler-2", "crawler-3", "crawler-4", "arm-4", "arm-8"]
FRESH_SEED = 7777  # neither a training seed nor the manifest's evaluation seed
assert FRESH_SEED != EVAL_SEED


def test_manifest_accounts_for_every_paper_task_and_every_shipped_file():
    manifest = pretrained_manifest()
    shipped = {k for k in manifest if k != "not_shipped"}
    assert shipped == set(NAMES)
    accounted = shipped | set(manifest.get("not_shipped", {}))
    assert {f"{t}-ngac" for t in PAPER_TASKS} <= accounted  # shipped, or the reason why not
    for name in shipped:
        assert manifest[name]["eval_reward"] > manifest[name]["random_reward"]


@pytest.mark.parametrize("name", NAMES)
def test_shipped_policy_beats_uniform_random_by_the_stated_margin(name):
    policy = load_pretrained(name)
    assert isinstance(policy, GibbsBoltzmannPolicy)
    task = get_task(task_of(name))
    policy.generator.manual_seed(FRESH_SEED)
    torch.manual_seed(FRESH_SEED)
    env = task.env(FRESH_SEED)
    trained = average_reward(env, policy, steps=1000)
    env.close()
    env = task.env(FRESH_SEED)
    random = average_reward(env, None, steps=1000)
    env.close()
    assert beats_random(task.name, trained, random), (trained, random)


@pytest.mark.parametrize("name", NAMES)
def test_shipped_policy_samples_as_it_did_when_the_manifest_measured_it(name):
    # a file saved before a setting existed loads with the value its run had then, not
    # today's default (ngac-lambda's uniform action after a repeat, or its held draws, would
    # move its draws)
    from rrcc_torch.trainers.checkpoint import load_checkpoint
    from rrcc_torch.trainers.config import saved_fields
    from rrcc_torch.trainers.evaluate import PRETRAINED_DIR

    policy = load_pretrained(name)
    saved = saved_fields(load_checkpoint(PRETRAINED_DIR / f"{name}.pt")["config"])
    assert (policy.uniform_on_repeat, policy.noise_hold) == (saved["uniform_on_repeat"],
                                                             saved["noise_hold"])
    if name == "Pendulum-v1-ngac-lambda":  # saved before both existed: neither
        assert not policy.mixes_uniform and policy.noise_hold == 1
    entry = pretrained_manifest()[name]
    task = get_task(task_of(name))
    policy.generator.manual_seed(entry["eval_seed"])
    torch.manual_seed(entry["eval_seed"])
    env = task.env(entry["eval_seed"])
    assert average_reward(env, policy, entry["eval_steps"]) == pytest.approx(
        entry["eval_reward"], rel=1e-6)
    env.close()


def test_unknown_pretrained_name_lists_what_is_shipped():
    with pytest.raises(ValueError, match="shipped"):
        load_pretrained("crawler-9")


@pytest.mark.skipif("arm-4-ngac" not in NAMES, reason="no shipped arm-4 policy")
def test_reach_picture_of_the_shipped_arm_policy(tmp_path):
    from rrcc_torch.trainers.paper.reach_picture import reach_picture

    path, decisions = reach_picture("arm-4", tmp_path / "reach.png", max_steps=12, tries=5)
    assert path.is_file() and path.stat().st_size > 1000
    assert decisions == -1 or decisions >= 3  # no solution is shorter than curl-rotate-extend


def test_export_considers_runs_in_extra_folders_for_their_own_task_only(tmp_path):
    from rrcc_torch.trainers import train
    from rrcc_torch.trainers.paper.pretrain import export_best

    extra = tmp_path / "long"
    train(task="crawler-1", algo="ngac", steps=300, window=100, seed=0, out=extra / "c1")
    train(task="target-2", algo="ngac", steps=100, window=100, seed=0, out=extra / "toy")
    manifest = export_best(tmp_path / "no-sweep", out=tmp_path / "out", eval_steps=20,
                           extra=[extra])
    shipped = manifest.get("crawler-1-ngac")  # 20 evaluation steps: either outcome may come
    if shipped is not None:
        assert shipped["source"] == str(extra / "c1") and shipped["steps"] == 300
        assert [p.name for p in (tmp_path / "out").glob("*.pt")] == ["crawler-1-ngac.pt"]
    else:
        assert str(extra / "c1") in manifest["not_shipped"]["crawler-1-ngac"]
        assert not list((tmp_path / "out").glob("*.pt"))
    for task in ("crawler-2", "crawler-3", "crawler-4", "arm-4", "arm-8"):
        assert manifest["not_shipped"][f"{task}-ngac"] == "no run yet"


def test_export_of_some_tasks_keeps_the_other_shipped_policies_and_their_entries(tmp_path):
    import json

    from rrcc_torch.trainers.paper.pretrain import export_best

    out = tmp_path / "out"
    out.mkdir()
    (out / "arm-4-ngac.pt").write_bytes(b"kept as it is")
    kept = {"not_shipped": {"arm-4-qlearning": "kept reason", "crawler-1-qlearning": "stale"},
            "arm-4-ngac": {"source": "gone", "eval_reward": 0.3, "random_reward": 0.01}}
    (out / "manifest.json").write_text(json.dumps(kept))
    manifest = export_best(tmp_path / "no-sweep", out=out, eval_steps=20, tasks=["crawler-1"])
    assert manifest["arm-4-ngac"] == kept["arm-4-ngac"]
    assert manifest["not_shipped"]["arm-4-qlearning"] == "kept reason"
    assert manifest["not_shipped"]["crawler-1-ngac"] == "no run yet"  # re-exported: no run
    assert manifest["not_shipped"]["crawler-1-qlearning"] == "no run yet"
    assert "crawler-2-ngac" not in manifest["not_shipped"]  # not asked for, not in the old one
    assert (out / "arm-4-ngac.pt").read_bytes() == b"kept as it is"
    assert json.loads((out / "manifest.json").read_text()) == manifest
    # the paper's task order, not the order of export: a partial re-export diffs only its entries
    assert list(manifest["not_shipped"]) == ["crawler-1-ngac", "crawler-1-qlearning",
                                             "arm-4-qlearning"]
    assert list(manifest) == ["not_shipped", "arm-4-ngac"]


def test_export_of_an_unknown_task_names_the_known_ones(tmp_path):
    from rrcc_torch.trainers.paper.pretrain import export_best

    with pytest.raises(ValueError, match=r"unknown task.*crawler-9.*arm-4"):
        export_best(tmp_path, out=tmp_path / "out", tasks=["crawler-9"])


def test_export_of_one_run_ships_it_beside_the_others_or_writes_nothing(tmp_path):
    import json

    from rrcc_torch.trainers import train
    from rrcc_torch.trainers.paper.pretrain import export_run

    out = tmp_path / "out"
    out.mkdir()
    kept = {"not_shipped": {"arm-4-qlearning": "kept reason"},
            "arm-4-ngac": {"source": "gone", "eval_reward": 0.3, "random_reward": 0.01}}
    (out / "manifest.json").write_text(json.dumps(kept))
    run = tmp_path / "run"
    train(env="Pendulum-v1", algo="ngac-lambda", steps=200, window=100, seed=0, out=run,
          n_state_features=100)
    try:
        manifest = export_run(run, out=out, eval_steps=50)
    except ValueError as err:  # 200 steps: either outcome may come
        assert "below the shipping margin, nothing exported" in str(err)
        assert [p.name for p in out.iterdir()] == ["manifest.json"]
        assert json.loads((out / "manifest.json").read_text()) == kept
    else:
        entry = manifest["Pendulum-v1-ngac-lambda"]
        assert (entry["source"], entry["steps"], entry["algo"]) == (str(run), 200, "ngac-lambda")
        assert manifest["arm-4-ngac"] == kept["arm-4-ngac"]
        assert sorted(p.name for p in out.glob("*.pt")) == ["Pendulum-v1-ngac-lambda.pt"]
    assert task_of("Pendulum-v1-ngac-lambda") == "Pendulum-v1"
    assert task_of("crawler-2-qlearning") == "crawler-2"


def test_rrcc_paper_pretrain_out_exports_into_that_folder_and_leaves_the_packages_alone(tmp_path):
    import json
    import shutil

    from rrcc_torch.trainers import train
    from rrcc_torch.trainers.cli import main
    from rrcc_torch.trainers.evaluate import PRETRAINED_DIR

    shipped = {p.name: p.stat().st_mtime_ns for p in PRETRAINED_DIR.iterdir()}
    run, out = tmp_path / "run", tmp_path / "mine"
    train(task="arm-4", steps=200, window=100, seed=0, out=run)
    shutil.copy(PRETRAINED_DIR / "arm-4-ngac.pt", run / "checkpoint.pt")  # a trained policy
    main(["paper", "pretrain", "--run", str(run), "--out", str(out), "--eval-steps", "300"])
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["arm-4-ngac"]["source"] == str(run)
    assert sorted(p.name for p in out.glob("*.pt")) == ["arm-4-ngac.pt"]
    assert {p.name: p.stat().st_mtime_ns for p in PRETRAINED_DIR.iterdir()} == shipped
    exported = (out / "arm-4-ngac.pt").read_bytes()
    with pytest.raises(SystemExit):  # the same policy again: the shipped one is kept
        main(["paper", "pretrain", "--run", str(run), "--out", str(out), "--eval-steps", "300"])
    assert (out / "arm-4-ngac.pt").read_bytes() == exported
    assert sorted(p.name for p in out.iterdir()) == ["arm-4-ngac.pt", "manifest.json"]
    weak = tmp_path / "weak"
    train(task="arm-4", steps=200, window=100, seed=0, out=weak)
    with pytest.raises(SystemExit):  # below random's margin: no folder left behind
        main(["paper", "pretrain", "--run", str(weak), "--out", str(tmp_path / "new"),
              "--eval-steps", "300"])
    assert not (tmp_path / "new").exists()
