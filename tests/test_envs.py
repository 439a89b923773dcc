"""API tests of the PyBullet environments: specs, gymnasium, seeding, bad input."""

from __future__ import annotations

import gc
import re
import resource

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from torchrl.data import Binary, Bounded
from torchrl.envs import GymEnv, SerialEnv
from torchrl.envs.utils import check_env_specs

from rrcc_torch.envs import ArmBatchEnv, ArmEnv, CrawlerEnv
from rrcc_torch.envs._urdf import ARM, ASSETS, COMMITTED, asset_name, render_text
from rrcc_torch.envs.arm import ArmLayout
from rrcc_torch.envs.crawler import CrawlerPhysics

VARIANTS = [("crawler", n) for n in (1, 2, 3, 4)] + [("arm", 4), ("arm", 8)]


def make(kind: str, n: int, **kw) -> CrawlerEnv | ArmEnv:
    return CrawlerEnv(legs=n, **kw) if kind == "crawler" else ArmEnv(links=n, **kw)


@pytest.mark.parametrize("kind,n", VARIANTS)
def test_check_env_specs_passes_for_every_variant(kind: str, n: int) -> None:
    env = make(kind, n, seed=0)
    check_env_specs(env)
    env.close()


def test_crawler_specs_follow_the_interface_contract() -> None:
    env = CrawlerEnv(legs=3)
    obs = env.observation_spec
    assert isinstance(obs["joint_angles"], Bounded) and obs["joint_angles"].shape == (6,)
    assert obs["joint_angles"].dtype == torch.float32
    assert isinstance(obs["touch"], Binary) and obs["touch"].shape == (3,)
    assert obs["touch"].dtype == torch.float32
    assert obs["info", "substeps"].dtype == torch.int64
    assert obs["info", "touch_event"].dtype == torch.bool
    act = env.action_spec
    assert isinstance(act, Bounded) and act.shape == (6,) and act.dtype == torch.float32
    torch.testing.assert_close(act.space.low, obs["joint_angles"].space.low)
    assert env.reward_spec.shape == (1,) and env.reward_spec.dtype == torch.float32
    for key in ("done", "terminated", "truncated"):
        assert env.full_done_spec[key].shape == (1,)
        assert env.full_done_spec[key].dtype == torch.bool
    assert env.batch_size == torch.Size([])
    td = env.rollout(4)
    assert set(td["next"].keys()) >= {"joint_angles", "touch", "info", "reward", "done",
                                       "terminated", "truncated"}
    assert set(td["next", "info"].keys()) == {"substeps", "touch_event"}
    assert set(td["next", "touch"].unique().tolist()) <= {0.0, 1.0}
    env.close()


def test_arm_specs_follow_the_interface_contract() -> None:
    env = ArmEnv(links=8)
    obs = env.observation_spec
    assert isinstance(obs["joint_angles"], Bounded) and obs["joint_angles"].shape == (8,)
    assert obs["info", "collision"].dtype == torch.bool
    assert obs["info", "substeps"].dtype == torch.int64
    assert env.action_spec.shape == (8,) and "touch" not in obs.keys()
    assert set(obs["info"].keys()) == {"substeps", "collision"}
    env.close()


@pytest.mark.parametrize("kind,n", [("crawler", 1), ("crawler", 2), ("crawler", 3),
                                    ("crawler", 4), ("arm", 4), ("arm", 8)])
def test_gymnasium_env_checker_accepts_registered_ids(kind: str, n: int) -> None:
    env = (gym.make("rrcc/Crawler-v0", legs=n, render_mode="rgb_array") if kind == "crawler"
           else gym.make("rrcc/Arm-v0", links=n, render_mode="rgb_array"))
    check_env(env.unwrapped)  # with its render check: rgb_array frames
    env.reset()
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # a picture, not a blank frame
    env.close()


def test_torchrl_gymenv_wraps_the_gymnasium_ids_with_the_same_keys() -> None:
    env = GymEnv("rrcc/Crawler-v0", legs=2)
    check_env_specs(env)
    assert {"joint_angles", "touch"} <= set(env.observation_spec.keys())
    env.close()
    env = GymEnv("rrcc/Arm-v0", links=4)
    check_env_specs(env)
    env.close()


def test_serial_env_vectorises_the_unbatched_env() -> None:
    env = SerialEnv(2, lambda: CrawlerEnv(legs=2))
    td = env.rollout(3)
    assert td.batch_size == torch.Size([2, 3])
    env.close()


@pytest.mark.parametrize("kind,n", [("crawler", 3), ("arm", 8)])
def test_same_seed_and_actions_give_identical_trajectories(kind: str, n: int) -> None:
    def run(seed: int) -> torch.Tensor:
        env = make(kind, n, init_noise=0.1)
        env.set_seed(seed)
        gen = torch.Generator().manual_seed(123)
        td = env.reset()
        rows = []
        low, high = env.action_spec.space.low, env.action_spec.space.high
        for _ in range(40):
            td["action"] = low + (high - low) * torch.rand(low.shape, generator=gen)
            out, td = env.step_and_maybe_reset(td)
            rows.append(torch.cat([out["next", "joint_angles"], out["next", "reward"]]))
        env.close()
        return torch.stack(rows)

    a, b, c = run(7), run(7), run(8)
    assert torch.equal(a, b)
    assert not torch.equal(a, c)  # the seed drives the start-pose noise


def test_gym_reset_with_seed_is_deterministic() -> None:
    env = gym.make("rrcc/Crawler-v0", legs=2)
    rng = np.random.default_rng(0)
    acts = [rng.uniform(-1, 1, 4).astype(np.float32) for _ in range(20)]
    runs = []
    for _ in range(2):
        env.reset(seed=3)
        runs.append([env.step(a)[0]["joint_angles"].copy() for a in acts])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))
    env.close()


@pytest.mark.parametrize("kind,n", [("crawler", 2), ("arm", 4)])
def test_bad_actions_raise_value_error_naming_the_problem_and_env_stays_usable(
    kind: str, n: int
) -> None:
    env = make(kind, n)
    dim = env.action_spec.shape[0]
    td = env.reset()
    cases = {
        "shape": torch.zeros(dim + 1),
        "dtype": torch.zeros(dim, dtype=torch.int64),
        "NaN": torch.full((dim,), float("nan")),
        "inf": torch.tensor([float("inf")] + [0.0] * (dim - 1)),
    }
    for word, action in cases.items():
        td["action"] = action
        with pytest.raises(ValueError, match=word):
            env.step(td)
    td["action"] = torch.zeros(dim)
    out = env.step(td)  # still usable
    assert out["next", "joint_angles"].shape == (dim,)
    env.close()


def test_gym_bad_action_raises_value_error() -> None:
    env = gym.make("rrcc/Arm-v0", links=4).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(4, np.nan, dtype=np.float32))
    env.close()


@pytest.mark.parametrize("make", [lambda: ArmEnv(links=4), lambda: CrawlerEnv(legs=1)],
                         ids=["arm-4", "crawler-1"])
def test_out_of_range_targets_are_clipped_to_the_joint_limits(make, monkeypatch) -> None:
    env = make()
    commanded = []
    step = env.sim.step
    monkeypatch.setattr(env.sim, "step", lambda t: (commanded.append(np.array(t)), step(t))[1])
    td = env.reset()
    action = torch.zeros(env.action_spec.shape)
    action[0], action[-1] = -50.0, 100.0  # far below and far above the limits
    td["action"] = action
    out = env.step(td)["next"]
    low, high = env.sim.low, env.sim.high
    assert np.array_equal(commanded[0], np.clip(action.numpy(), low, high))
    assert commanded[0][0] == pytest.approx(low[0]) and commanded[0][-1] == pytest.approx(high[-1])
    assert float(out["joint_angles"][0]) < float(td["joint_angles"][0])  # moved toward it
    env.close()


@pytest.mark.parametrize(
    "factory,match",
    [(lambda: CrawlerEnv(legs=0), r"\(1, 2, 3, 4\)"), (lambda: CrawlerEnv(legs=5), "legs"),
     (lambda: ArmEnv(links=1), r"\[2, 32\]"), (lambda: ArmEnv(links=40), "links"),
     (lambda: CrawlerEnv(legs=True), "got True"), (lambda: CrawlerEnv(legs=2.0), "got 2.0"),
     (lambda: ArmEnv(links=4.0), "got 4.0"), (lambda: ArmEnv(links=False), "got False")],
)
def test_leg_and_link_counts_out_of_range_are_rejected_with_allowed_values(factory, match) -> None:
    with pytest.raises(ValueError, match=match):
        factory()


def test_numpy_integer_counts_are_accepted_as_ints() -> None:
    crawler, arm = CrawlerEnv(legs=np.int64(2)), ArmEnv(links=np.int32(4))
    assert type(crawler.legs) is int and crawler.action_spec.shape == (4,)
    assert type(arm.links) is int and arm.action_spec.shape == (4,)
    crawler.close()
    arm.close()


@pytest.mark.parametrize("max_steps", [0, -3, True, 5.0, "10"])
def test_bad_max_steps_is_rejected_before_any_client_is_opened(max_steps) -> None:
    gc.collect()
    probe = CrawlerEnv(legs=1)
    free = probe.client_id
    probe.close()
    for make in (lambda: CrawlerEnv(legs=1, max_steps=max_steps),
                 lambda: ArmEnv(links=4, max_steps=max_steps),
                 lambda: ArmBatchEnv(links=4, num_envs=2, max_steps=max_steps)):
        with pytest.raises(ValueError, match="max_steps must be a positive int or None"):
            make()
    probe = CrawlerEnv(legs=1)
    assert probe.client_id <= free
    probe.close()
    env = ArmEnv(links=4, max_steps=np.int64(3))
    assert type(env.max_steps) is int and env.rollout(10).shape[0] == 3
    env.close()


def test_crawler_is_continuing_and_truncates_only_with_max_steps() -> None:
    env = CrawlerEnv(legs=2)
    td = env.rollout(30, break_when_any_done=False)
    assert not td["next", "done"].any()
    env.close()
    env = CrawlerEnv(legs=2, max_steps=5)
    td = env.rollout(10)
    assert td.shape[0] == 5 and bool(td["next", "truncated"][-1])
    assert not td["next", "terminated"].any()
    env.close()


@pytest.mark.parametrize("kind,n", [("crawler", 2), ("arm", 8)])
def test_render_returns_an_rgb_array_from_tiny_renderer(kind: str, n: int) -> None:
    env = make(kind, n)
    img = env.render(width=64, height=48)
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 1.0
    env.close()


def _rss_kb() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def test_500_create_close_cycles_leave_no_client_connected_and_memory_flat() -> None:
    ids = []
    for _ in range(20):  # warm-up: allocator pools, torch and pybullet lazy state
        CrawlerEnv(legs=1).close()
    before = _rss_kb()
    for i in range(500):
        env = CrawlerEnv(legs=1) if i % 5 else ArmEnv(links=4)
        ids.append(env.client_id)
        env.close()
        assert env.client_id == -1
    after = _rss_kb()
    assert not any(p.isConnected(physicsClientId=i) for i in ids)
    assert after - before < 20_000, f"RSS grew by {after - before} kB over 500 cycles"


def test_garbage_collection_disconnects_the_client() -> None:
    env = CrawlerEnv(legs=1)
    cid = env.client_id
    assert p.isConnected(physicsClientId=cid)
    del env
    gc.collect()
    assert not p.isConnected(physicsClientId=cid)


def test_committed_urdf_assets_match_the_generator() -> None:
    for kind, counts in COMMITTED.items():
        for n in counts:
            text = (ASSETS / asset_name(kind, n)).read_text()
            assert text == render_text(kind, n), f"re-run python -m rrcc_torch.envs._urdf ({n})"


@pytest.mark.parametrize("make", [lambda: CrawlerEnv(legs=2), lambda: ArmEnv(links=4)],
                         ids=["crawler", "arm"])
def test_hold_next_reset_keeps_the_current_state_for_one_reset(make) -> None:
    env = make()
    start = env.reset()["joint_angles"]
    torch.manual_seed(0)
    for _ in range(20):  # a move away from the start (a random arm move may collide at once)
        td = env.reset()
        td["action"] = env.action_spec.rand()
        after = env.step(td)["next"]["joint_angles"]
        if not torch.equal(after, start):
            break
    env.hold_next_reset()
    assert torch.equal(env.reset()["joint_angles"], after)  # held: the state is kept
    assert not torch.equal(env.reset()["joint_angles"], after)  # the hold lasts one reset
    env.close()


@pytest.mark.parametrize("kind", ["crawler", "arm"])
def test_gym_init_noise_follows_the_reset_seed_like_the_torchrl_env(kind: str) -> None:
    if kind == "crawler":
        g, env = gym.make("rrcc/Crawler-v0", legs=2, init_noise=0.3), CrawlerEnv(
            legs=2, seed=5, init_noise=0.3)
    else:
        g, env = gym.make("rrcc/Arm-v0", links=4, init_noise=0.3), ArmEnv(
            links=4, seed=5, init_noise=0.3)
    first, _ = g.reset(seed=5)
    again, _ = g.reset(seed=5)
    other, _ = g.reset(seed=6)
    assert np.array_equal(first["joint_angles"], again["joint_angles"])
    assert not np.array_equal(first["joint_angles"], other["joint_angles"])
    assert np.allclose(first["joint_angles"], env.reset()["joint_angles"].numpy())
    with pytest.raises(ValueError, match="init_noise"):
        gym.make("rrcc/Arm-v0", links=4, init_noise=-1.0)
    g.close()
    env.close()


@pytest.mark.parametrize("noise", [-0.1, float("inf"), float("nan"), "a lot", "0.1", True])
def test_bad_init_noise_is_rejected_before_any_client_is_opened(noise) -> None:
    makers = [lambda: CrawlerEnv(legs=1, init_noise=noise),
              lambda: ArmEnv(links=4, init_noise=noise),
              lambda: ArmBatchEnv(links=4, num_envs=2, init_noise=noise),
              lambda: gym.make("rrcc/Crawler-v0", legs=1, init_noise=noise),
              lambda: gym.make("rrcc/Arm-v0", links=4, init_noise=noise)]
    gc.collect()
    probe = CrawlerEnv(legs=1)  # PyBullet hands out the lowest free client id
    free = probe.client_id
    probe.close()
    for make in makers:
        with pytest.raises(ValueError, match="init_noise must be a finite number >= 0"):
            make()
    probe = CrawlerEnv(legs=1)
    assert probe.client_id <= free  # no client was left open by the failed constructions
    probe.close()


def _assert_rejected_before_any_client_is_opened(makers, error: type[Exception],
                                                 match: str) -> None:
    """Every maker raises ``error`` (message matching ``match``) and leaves no client open."""
    gc.collect()
    probe = CrawlerEnv(legs=1)  # PyBullet hands out the lowest free client id
    free = probe.client_id
    probe.close()
    for make in makers:
        with pytest.raises(error, match=match):
            make()
    probe = CrawlerEnv(legs=1)
    assert probe.client_id <= free  # no client was left open by the failed constructions
    probe.close()


BAD_SEEDS = [1.5, 2.0, "a", "3", -1, np.int64(-2), True, False, [0]]


@pytest.mark.parametrize("seed", BAD_SEEDS, ids=repr)
def test_bad_seed_is_rejected_before_any_client_is_opened(seed) -> None:
    _assert_rejected_before_any_client_is_opened(
        [lambda: CrawlerEnv(legs=1, seed=seed), lambda: ArmEnv(links=4, seed=seed),
         lambda: ArmBatchEnv(links=4, num_envs=2, seed=seed)],
        ValueError, r"seed must be None or an int >= 0, got ")


@pytest.mark.parametrize("seed", BAD_SEEDS, ids=repr)
def test_bad_seed_in_set_seed_or_gym_reset_raises_and_leaves_the_generator_as_it_was(
    seed,
) -> None:
    match = r"seed must be None or an int >= 0, got "
    envs = [CrawlerEnv(legs=2, seed=3, init_noise=0.5), ArmEnv(links=4, seed=3, init_noise=0.5),
            ArmBatchEnv(links=4, num_envs=2, seed=3, init_noise=0.5)]
    twins = [CrawlerEnv(legs=2, seed=3, init_noise=0.5), ArmEnv(links=4, seed=3, init_noise=0.5),
             ArmBatchEnv(links=4, num_envs=2, seed=3, init_noise=0.5)]
    for env, twin in zip(envs, twins, strict=True):
        with pytest.raises(ValueError, match=match):
            env.set_seed(seed)
        assert env._seed == 3
        assert torch.equal(env.reset()["joint_angles"], twin.reset()["joint_angles"])
        env.close()
        twin.close()
    for g in (gym.make("rrcc/Crawler-v0", legs=2, init_noise=0.5),
              gym.make("rrcc/Arm-v0", links=4, init_noise=0.5)):
        first, _ = g.reset(seed=3)
        with pytest.raises(ValueError, match=match):  # not gymnasium's own error.Error
            g.reset(seed=seed)
        assert g.unwrapped.np_random_seed == 3
        g.close()


def test_numpy_integer_seeds_give_the_same_starts_as_python_ints() -> None:
    for make in (lambda s: CrawlerEnv(legs=2, seed=s, init_noise=0.5),
                 lambda s: ArmEnv(links=4, seed=s, init_noise=0.5),
                 lambda s: ArmBatchEnv(links=4, num_envs=2, seed=s, init_noise=0.5)):
        a, b = make(np.int64(7)), make(7)
        assert type(a._seed) is int and a._seed == 7
        assert torch.equal(a.reset()["joint_angles"], b.reset()["joint_angles"])
        a.close()
        b.close()
    g = gym.make("rrcc/Arm-v0", links=4, init_noise=0.5)
    first, _ = g.reset(seed=np.int64(7))  # gymnasium alone refuses NumPy integers
    again, _ = g.reset(seed=7)
    assert np.array_equal(first["joint_angles"], again["joint_angles"])
    g.close()


@pytest.mark.parametrize("bad", [{"time_step": 0.01}, {}, "default", ArmLayout()],
                         ids=["dict", "empty-dict", "str", "ArmLayout"])
def test_physics_of_the_wrong_type_raises_type_error_before_any_client_is_opened(bad) -> None:
    _assert_rejected_before_any_client_is_opened(
        [lambda: CrawlerEnv(legs=1, physics=bad),
         lambda: gym.make("rrcc/Crawler-v0", legs=1, physics=bad)],
        TypeError, "physics must be a CrawlerPhysics or None, got ")


@pytest.mark.parametrize("bad", [{"ring_outer": 0.8}, {}, "default", CrawlerPhysics()],
                         ids=["dict", "empty-dict", "str", "CrawlerPhysics"])
def test_layout_of_the_wrong_type_raises_type_error_before_any_client_is_opened(bad) -> None:
    _assert_rejected_before_any_client_is_opened(
        [lambda: ArmEnv(links=4, layout=bad),
         lambda: ArmBatchEnv(links=4, num_envs=2, layout=bad),
         lambda: gym.make("rrcc/Arm-v0", links=4, layout=bad)],
        TypeError, "layout must be an ArmLayout or None, got ")


@pytest.mark.parametrize("noise", [1.0 + 1e-9, 1.5, 5, 100.0])
def test_crawler_init_noise_above_one_is_rejected_before_any_client_is_opened(noise) -> None:
    _assert_rejected_before_any_client_is_opened(
        [lambda: CrawlerEnv(legs=1, init_noise=noise),
         lambda: gym.make("rrcc/Crawler-v0", legs=1, init_noise=noise)],
        ValueError, r"init_noise must be a finite number >= 0 and <= 1\.0 \(a fraction of each "
        r"joint's half range\), got ")


@pytest.mark.parametrize("noise", [ARM["bend_limit"] + 1e-9, 3.0, np.pi, 100])
def test_arm_init_noise_above_the_bend_limit_is_rejected_before_any_client_is_opened(
    noise,
) -> None:
    _assert_rejected_before_any_client_is_opened(
        [lambda: ArmEnv(links=4, init_noise=noise),
         lambda: ArmBatchEnv(links=4, num_envs=2, init_noise=noise),
         lambda: gym.make("rrcc/Arm-v0", links=4, init_noise=noise)],
        ValueError, r"init_noise must be a finite number >= 0 and <= "
        + re.escape(f"{ARM['bend_limit']!r} (rad: the smallest joint limit, 160 deg), got "))


@pytest.mark.parametrize("make", [lambda: CrawlerEnv(legs=2, seed=0, init_noise=1.0),
                                  lambda: ArmEnv(links=4, seed=0, init_noise=ARM["bend_limit"])],
                         ids=["crawler-1.0", "arm-bend-limit"])
def test_init_noise_at_its_bound_starts_within_the_limits_and_observes_the_real_state(
    make,
) -> None:
    env = make()
    for _ in range(20):
        obs = env.reset()["joint_angles"]
        q = env.sim.q
        assert np.all(env.sim.low <= q) and np.all(q <= env.sim.high)
        assert torch.equal(obs, torch.as_tensor(q, dtype=torch.float32))  # nothing clamped
    env.close()
