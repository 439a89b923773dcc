"""ArmBatchEnv: N arms in one TorchRL env behave exactly like N lone ArmEnvs."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from rrcc_torch.envs import ArmBatchEnv, ArmEnv
from rrcc_torch.envs.scripted import arm_solution


@pytest.mark.parametrize("links", [4, 8])
def test_check_env_specs_passes_for_batched_arms(links: int) -> None:
    env = ArmBatchEnv(links=links, num_envs=3, seed=0)
    check_env_specs(env)
    assert env.batch_size == torch.Size([3])
    assert env.action_spec.shape == (3, links)
    env.close()


def test_each_batched_arm_follows_a_lone_arm_env_through_goals_and_partial_resets() -> None:
    links, n = 4, 3
    batch = ArmBatchEnv(links=links, num_envs=n, max_steps=7)
    lone = [ArmEnv(links=links, max_steps=7) for _ in range(n)]
    rng = np.random.default_rng(0)
    solution = arm_solution(links)
    td = batch.reset()
    lone_td = [env.reset() for env in lone]
    reached = 0
    for t in range(40):
        actions = rng.uniform(batch._sim_low, batch._sim_high, size=(n, links))
        actions[0] = solution[t % 4] if t % 4 < 3 else actions[0]  # arm 0 reaches the goal
        td["action"] = torch.as_tensor(actions, dtype=torch.float32)
        out, td = batch.step_and_maybe_reset(td)
        for i, env in enumerate(lone):
            lone_td[i]["action"] = torch.as_tensor(actions[i], dtype=torch.float32)
            lone_out, lone_td[i] = env.step_and_maybe_reset(lone_td[i])
            for key in ["reward", "terminated", "truncated", ("info", "substeps"),
                        ("info", "collision"), "joint_angles"]:
                assert torch.equal(out["next", key][i], lone_out["next", key]), (t, i, key)
            assert torch.equal(td["joint_angles"][i], lone_td[i]["joint_angles"])
        reached += int(out["next", "terminated"][0])
    assert reached >= 5  # arm 0 reached the goal and was reset while the others went on
    batch.close()
    for env in lone:
        env.close()


def test_noisy_batched_starts_match_lone_arm_envs_seeded_seed_plus_index() -> None:
    links, n, seed, noise = 4, 3, 5, 0.3
    batch = ArmBatchEnv(links=links, num_envs=n, seed=seed, max_steps=4, init_noise=noise)
    lone = [ArmEnv(links=links, seed=seed + i, max_steps=4, init_noise=noise) for i in range(n)]
    td = batch.reset()
    lone_td = [env.reset() for env in lone]
    starts = td["joint_angles"].clone()
    assert not torch.equal(starts[0], starts[1])  # each arm has its own draws
    assert starts.abs().max() <= noise and starts.abs().max() > 0
    rng = np.random.default_rng(1)
    for _ in range(10):  # through truncations: every reset draws a new noisy start
        actions = rng.uniform(batch._sim_low, batch._sim_high, size=(n, links)) * 0.3
        td["action"] = torch.as_tensor(actions, dtype=torch.float32)
        _, td = batch.step_and_maybe_reset(td)
        for i, env in enumerate(lone):
            lone_td[i]["action"] = torch.as_tensor(actions[i], dtype=torch.float32)
            _, lone_td[i] = env.step_and_maybe_reset(lone_td[i])
            assert torch.equal(td["joint_angles"][i], lone_td[i]["joint_angles"])
    with pytest.raises(ValueError, match="init_noise"):
        ArmBatchEnv(links=links, num_envs=2, init_noise=-1.0)
    batch.close()
    for env in lone:
        env.close()


def test_bad_batched_actions_raise_value_error_naming_the_rows_and_env_stays_usable() -> None:
    env = ArmBatchEnv(links=4, num_envs=3)
    td = env.reset()
    td["action"] = torch.zeros(3, 5)
    with pytest.raises(ValueError, match="shape"):
        env.step(td)
    bad = torch.zeros(3, 4)
    bad[1, 2] = float("nan")
    td["action"] = bad
    with pytest.raises(ValueError, match=r"NaN or inf \(rows \[1\]\)"):
        env.step(td)
    td["action"] = torch.zeros(3, 4, dtype=torch.int64)
    with pytest.raises(ValueError, match="dtype"):
        env.step(td)
    td["action"] = torch.full((3, 4), 100.0)  # clipped to the joint limits
    out = env.step(td)
    assert (out["next", "joint_angles"].abs() <= env.action_spec.space.high).all()
    with pytest.raises(ValueError, match="num_envs"):
        ArmBatchEnv(links=4, num_envs=0)
    env.close()


def test_close_disconnects_every_arms_client() -> None:
    env = ArmBatchEnv(links=4, num_envs=4)
    ids = [sim.client.id for sim in env.sims]
    assert all(p.isConnected(i) for i in ids)
    env.close()
    assert not any(p.isConnected(i) for i in ids)


def test_garbage_collection_disconnects_every_arms_client() -> None:
    import gc

    env = ArmBatchEnv(links=4, num_envs=3)
    ids = [sim.client.id for sim in env.sims]
    del env
    gc.collect()
    assert not any(p.isConnected(i) for i in ids)
