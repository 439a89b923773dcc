"""Behaviour tests of the PyBullet environments: gaits, symmetry, contacts, the arm's solutions."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
import torch

from rrcc_torch.envs import ArmEnv, CrawlerEnv
from rrcc_torch.envs.arm import ArmSim, arm_keyposes
from rrcc_torch.envs.crawler import CrawlerSim
from rrcc_torch.envs.scripted import CrawlerGait, arm_solution


def _gait_mean(legs: int, steps: int) -> float:
    env = CrawlerEnv(legs=legs)
    gait = CrawlerGait(legs)
    td = env.reset()
    total = 0.0
    for _ in range(steps):
        td["action"] = torch.as_tensor(gait(td), dtype=torch.float32)
        td = env.step(td)["next"]
        total += float(td["reward"])
    env.close()
    return total / steps


def _random_mean(legs: int, steps: int, seed: int) -> float:
    sim = CrawlerSim(legs)
    rng = np.random.default_rng(seed)
    total = sum(sim.step(rng.uniform(sim.low, sim.high))[0] for _ in range(steps))
    sim.close()
    return total / steps


@pytest.mark.parametrize("legs", [1, 2, 3, 4])
def test_scripted_gait_crawls_forward_while_uniform_random_policy_does_not_drift(legs: int) -> None:
    gait = _gait_mean(legs, 200)
    rand = _random_mean(legs, 1000, seed=0)
    assert gait > 0.25, f"gait {gait:.3f} cm/step"
    assert gait < 2.0  # V = 20 with gamma = 0.9 means 2 cm/step: optimistic for these gaits
    assert abs(rand) < 0.1, f"random {rand:.3f} cm/step"
    assert abs(rand) < 0.3 * gait


def test_crawler_is_mirror_symmetric_so_random_drift_has_zero_mean() -> None:
    sim = CrawlerSim(2)
    rng = np.random.default_rng(1)
    acts = [rng.uniform(sim.low, sim.high) for _ in range(8)]  # short: contacts are chaotic
    fwd = sum(sim.step(a)[0] for a in acts)
    sim.reset()
    back = sum(sim.step(-a)[0] for a in acts)
    sim.close()
    assert abs(fwd) > 0.5
    assert fwd == pytest.approx(-back, abs=0.1 * abs(fwd))


def test_crawler_at_rest_neither_sinks_nor_creeps() -> None:
    sim = CrawlerSim(4)
    x0, z0, _ = sim.body_pose()
    for _ in range(400):  # 2 s holding the start pose
        p.stepSimulation(physicsClientId=sim.client.id)
    x1, z1, pitch = sim.body_pose()
    sim.close()
    assert abs(x1 - x0) < 1e-3 and abs(z1 - z0) < 1e-3 and abs(pitch) < 1e-2


def test_touch_event_ends_the_decision_step_before_the_joints_arrive() -> None:
    env = CrawlerEnv(legs=1)
    td = env.reset()
    td["action"] = torch.tensor([0.0, math.radians(110.0)])  # fold the knee: the foot lifts
    out = env.step(td)["next"]
    assert bool(out["info", "touch_event"]) and float(out["touch"][0]) == 0.0
    assert abs(float(out["joint_angles"][1]) - math.radians(110.0)) > 0.05
    env.close()


@pytest.mark.parametrize("links", [3, 4, 6, 8])
def test_scripted_arm_solution_reaches_goal_in_three_decision_steps(links: int) -> None:
    env = ArmEnv(links=links)
    td = env.reset()
    rewards, dones = [], []
    for target in arm_solution(links):
        td["action"] = torch.as_tensor(target, dtype=torch.float32)
        td = env.step(td)["next"]
        rewards.append(float(td["reward"]))
        dones.append(bool(td["terminated"]))
        assert not bool(td["info", "collision"])
    assert rewards == [0.0, 0.0, 1.0] and dones == [False, False, True]
    td = env.reset()  # back at the start
    assert torch.equal(td["joint_angles"], torch.zeros(links))
    env.close()


@pytest.mark.parametrize("links", [4, 8])
def test_rotating_the_stretched_arm_collides(links: int) -> None:
    env = ArmEnv(links=links)
    td = env.reset()
    target = torch.zeros(links)
    target[0] = math.radians(135.0)
    td["action"] = target
    out = env.step(td)["next"]
    assert bool(out["info", "collision"]) and not bool(out["terminated"])
    assert float(out["joint_angles"][0]) < math.radians(10.0)  # stopped near the start
    env.close()


@pytest.mark.parametrize("links", [4, 8])
def test_no_two_step_shortcut_merging_curl_and_rotate_or_rotate_and_extend(links: int) -> None:
    """From the start, curling while rotating collides. From the curl, no rotating step reaches
    the goal: rotating while extending more than half way collides (directly to the extended
    goal pose too), and the smaller extensions that pass still need a third step."""
    curl, rotated, extended = arm_keyposes(links)
    sim = ArmSim(links)
    for frac in np.linspace(0.2, 1.0, 9):  # how much of the rotation the curl step also does
        sim.reset()
        _, info = sim.step(curl + frac * (rotated - curl))
        assert info.event and not info.terminated, f"curl+rotate {frac:.1f} did not collide"
    for frac in np.linspace(0.0, 1.0, 11):  # how much of the extension the rotate step also does
        sim.reset()
        _, first = sim.step(curl.copy())
        assert not first.event  # the curl itself is free
        _, info = sim.step(rotated + frac * (extended - rotated))
        assert not info.terminated, f"curl, then rotate+extend {frac:.1f}, reached the goal"
        if frac >= 0.5:
            assert info.event, f"rotate+extend {frac:.1f} did not collide"
    sim.close()


def test_collision_leaves_the_arm_at_a_contact_free_pose() -> None:
    sim = ArmSim(8)
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(200):
        _, info = sim.step(rng.uniform(sim.low, sim.high))
        if info.event:
            hits += 1
            assert not sim._contacts()[0]
        if info.terminated:
            sim.reset()
    sim.close()
    assert hits > 50


def test_arm_forward_kinematics_matches_pybullet() -> None:
    sim = ArmSim(4)
    sim.reset(np.array([0.3, -0.5, 0.7, 0.2]))
    ang = np.cumsum(sim.q)
    tip = sim._link * np.array([np.cos(ang).sum(), np.sin(ang).sum()])
    np.testing.assert_allclose(sim.tip_xy(), tip, atol=1e-6)
    sim.close()


def test_crawler_track_has_no_end() -> None:
    # a good gait covers ~1.6 cm per step: 1000 m within 100k steps; the slide must not stop it
    import pybullet as p

    from rrcc_torch.envs.scripted import CrawlerGait

    env = CrawlerEnv(legs=2)
    td = env.reset()
    sim = env.sim
    p.resetJointState(sim.robot, 0, 999.9, physicsClientId=sim.client.id)
    gait = CrawlerGait(2)
    for _ in range(100):
        td["action"] = torch.as_tensor(gait(td), dtype=torch.float32)
        td = env.step(td)["next"]
    assert sim.body_x() > 1000.1  # the old +-1000 m slide limit stopped it at 1000.0
    env.close()
