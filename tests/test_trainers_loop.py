"""The trainer's online loop: one env gives TorchRL's one-frame collector run to the bit, N envs
give the documented order (act on all, step all, update on each in turn), batched runs resume
exactly, and bad num_envs are refused."""

import copy

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector

from rrcc_torch.trainers import get_task, make_agent, train
from rrcc_torch.trainers.loop import OnlineLoop

ALPHA_P = 0.001


def _weights(loss):
    return {k: v.detach().clone() for k, v in loss.state_dict().items()}


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


@pytest.mark.parametrize("task_name, algo", [("target-2", "ngac"), ("target-2", "qlearning"),
                                             ("crawler-1", "ngac")])
def test_one_env_gives_the_one_frame_collectors_run_to_the_bit(task_name, algo):
    steps, seed = 120, 3
    task = get_task(task_name)

    def agent():
        torch.manual_seed(seed)
        env = task.env(seed)
        return (env, *make_agent(task, algo, env, seed))

    env, policy, loss = agent()  # the reference: TorchRL's Collector, one frame per batch
    collector = Collector(env, policy, frames_per_batch=1, total_frames=steps,
                          track_traj_ids=False, auto_register_policy_transforms=False)
    ref_cells, ref_rewards = [], []
    for batch in collector:
        loss.step(batch, ALPHA_P) if algo == "ngac" else loss.step(batch)
        ref_cells.append(batch["action_cells"].reshape(-1).clone())
        ref_rewards.append(float(batch["next", "reward"].sum()))
    collector.shutdown()
    env.close()
    ref = _weights(loss)

    env, policy, loss = agent()
    loop = OnlineLoop(env, policy, loss, ALPHA_P)
    loop.start()
    cells, rewards = [], []
    for _ in range(steps):
        reward, _, taken = loop.step()
        cells.append(taken.reshape(-1))
        rewards.append(reward)
    env.close()
    _assert_same(ref, _weights(loss))
    assert torch.equal(torch.stack(ref_cells), torch.stack(cells))
    assert ref_rewards == rewards


@pytest.mark.parametrize("algo", ["ngac", "qlearning"])
def test_n_envs_act_together_then_update_on_each_transition_in_batch_order(algo):
    n, steps, seed = 4, 30, 5
    task = get_task("target-2")

    torch.manual_seed(seed)
    envs = [task.env(seed + i) for i in range(n)]  # the reference: a plain loop over N envs
    policy, loss = make_agent(task, algo, envs[0], seed)
    tds = [env.reset() for env in envs]

    def act():
        batch = policy(TensorDict({"observation": torch.stack(
            [td["observation"] for td in tds])}, [n]))
        return batch

    act()  # the loop drops one action at the start, as the collector's set-up did
    ref_cells = []
    for _ in range(steps):
        chosen = act()
        for i, env in enumerate(envs):
            for key in ("action", "action_cells", "state_features", "action_features"):
                tds[i][key] = chosen[key][i]
            full, tds[i] = env.step_and_maybe_reset(tds[i])
            loss.step(full.unsqueeze(0), ALPHA_P) if algo == "ngac" else \
                loss.step(full.unsqueeze(0))
        ref_cells.append(chosen["action_cells"])
    ref = _weights(loss)

    torch.manual_seed(seed)
    env = task.envs(seed, n)
    policy, loss = make_agent(task, algo, env, seed)
    loop = OnlineLoop(env, policy, loss, ALPHA_P)
    loop.start()
    cells = [loop.step()[2] for _ in range(steps)]
    env.close()
    _assert_same(ref, _weights(loss))
    assert torch.equal(torch.stack(ref_cells), torch.stack(cells))


@pytest.mark.parametrize("task_name", ["target-2", "arm-4", "Pendulum-v1"])
def test_a_batched_run_counts_transitions_and_resumes_exactly(task_name, tmp_path):
    run = {"task": task_name, "steps": 240, "window": 80, "checkpoint_every": 80, "seed": 2,
           "num_envs": 4}
    straight = train(**run)
    assert [r["step"] for r in straight.curve] == [80.0, 160.0, 240.0]
    out = tmp_path / "run"
    train(**run, out=out, stop_after=120)  # between checkpoints
    resumed = train(**run, out=out, resume=True)
    assert [r["avg_reward"] for r in straight.curve] == [r["avg_reward"] for r in resumed.curve]
    _assert_same(_weights(straight.loss), _weights(resumed.loss))
    saved = torch.load(out / "checkpoint.pt", weights_only=True)
    assert saved["config"]["num_envs"] == 4 and saved["actions"].shape[0] == 240


@pytest.mark.parametrize("kwargs, message", [
    ({"num_envs": 0}, "num_envs must be an int >= 1, got 0"),
    ({"num_envs": 2.5}, "num_envs must be an int >= 1, got 2.5"),
    ({"num_envs": 3}, "steps, window and checkpoint_every must be a multiple of num_envs=3 "
     "(each counts transitions over all envs), got steps 100, window 20, checkpoint_every 100"),
    ({"num_envs": 4, "window": 50}, "window must be a multiple of num_envs=4 (each counts "
     "transitions over all envs), got window 50"),
])
def test_bad_num_envs_are_refused_before_anything_is_written(kwargs, message, tmp_path):
    out = tmp_path / "bad"
    with pytest.raises(ValueError) as info:
        train(**{"task": "target-2", "steps": 100, "window": 20, "checkpoint_every": 100,
                 "out": out, **kwargs})
    assert message in str(info.value)
    assert not out.exists()


def test_a_resume_with_another_num_envs_is_refused(tmp_path):
    from rrcc_torch.trainers import ResumeError

    out = tmp_path / "run"
    train(task="target-2", steps=40, window=20, out=out, num_envs=2)
    with pytest.raises(ResumeError, match="num_envs 2 -> 4"):
        train(task="target-2", steps=80, window=20, out=out, num_envs=4, resume=True)


def test_an_env_object_trains_on_its_own_batch_only(tmp_path):
    from torchrl.envs import GymEnv, SerialEnv

    one = GymEnv("Pendulum-v1")
    with pytest.raises(ValueError, match=r"batch size \[\], so num_envs must be 1, got 2.*"
                                         r"pass a callable seed -> env"):
        train(env=one, steps=40, window=20, num_envs=2, out=tmp_path / "one")
    assert not (tmp_path / "one").exists()
    two = SerialEnv(2, lambda: GymEnv("Pendulum-v1"))
    with pytest.raises(ValueError, match=r"batch size \[2\], so num_envs must be 2, got 1"):
        train(env=two, steps=40, window=20)
    run = {"steps": 40, "window": 20, "checkpoint_every": 20, "num_envs": 2, "seed": 1}
    straight = train(env=two, **run)
    train(env=two, out=tmp_path / "two", stop_after=20, **run)
    resumed = train(env=two, out=tmp_path / "two", resume=True, **run)
    assert [r["avg_reward"] for r in straight.curve] == [r["avg_reward"] for r in resumed.curve]
    _assert_same(_weights(straight.loss), _weights(resumed.loss))
    assert not one.is_closed and not two.is_closed  # the caller's envs are left open
    one.close()
    two.close()


def _loop(task_name, algo, n, seed, mode="direct"):
    """A started loop: ``"direct"`` as built (a plain gymnasium env stepped directly where the
    env is one), ``"fused"`` stepping through TorchRL's ``step_and_maybe_reset``, ``"plain"``
    step by step (``policy.choose``, then ``loss.update``)."""
    torch.manual_seed(seed)
    task = get_task(task_name)
    env = task.envs(seed, n)
    policy, loss = make_agent(task, algo, env, seed)
    loop = OnlineLoop(env, policy, loss, ALPHA_P)
    if mode != "direct":
        loop._direct = None
    if mode == "plain":
        loop._fused = None
    loop.start()
    return loop


@pytest.mark.parametrize("algo, task_name, n", [
    *((algo, task, n) for algo in ("ngac", "qlearning", "ngac-lambda")
      for task, n in (("Pendulum-v1", 1), ("Pendulum-v1", 3), ("Swimmer-v5", 1))),
    ("ngac-lambda", "Swimmer-v5", 2), ("ngac-lambda", "arm-8", 1), ("ngac-lambda", "arm-8", 2)])
def test_the_fused_step_is_the_step_by_step_loop_to_the_bit(algo, task_name, n):
    # Pendulum-v1's episodes end at 200 steps: the next actions then act on reset states;
    # Swimmer-v5's observations are float64; ngac-lambda's E_π g is exact on the gymnasium
    # envs' grids and drawn (a second Gibbs sample) on arm-8's, whose pinned arm repeats its
    # observation, so that its uniform actions fire
    loops = [_loop(task_name, algo, n, 4, mode) for mode in ("direct", "fused", "plain")]
    assert loops[0]._direct is not None  # one env, gymnasium's vector env, ArmBatchEnv
    assert loops[0]._fused is not None and loops[-1]._fused is None
    fused_steps = [0, 0]  # the steps the compiled step took (it drew the next actions)
    for i in range(215):
        # some steps leave the next draws to the next step, as the last one does: the
        # generators then stand where the step-by-step loop leaves them
        act_next = i % 7 != 3 and i < 214
        plain = loops[-1]
        b = plain.step(act_next)
        for j, loop in enumerate(loops[:-1]):
            a = loop.step(act_next)
            fused_steps[j] += loop._pending
            assert a[:2] == b[:2] and torch.equal(a[2], b[2]), i
            assert torch.equal(loop.diagnostics, plain.diagnostics), i
            assert torch.equal(loop.ended, plain.ended)
            for field in ("state_idx", "action_idx", "action_cells", "next_state_idx",
                          "reward", "bootstrap"):
                x, y = getattr(loop.transition, field), getattr(plain.transition, field)
                assert x.dtype == y.dtype and torch.equal(x, y), (i, field)
    assert min(fused_steps) > 150  # all but the steps without act_next and the resets
    for loop in loops[:-1]:
        _assert_same(_weights(loop.loss), _weights(plain.loss))
        assert torch.equal(loop.policy.generator.get_state(), plain.policy.generator.get_state())
        if algo == "ngac-lambda":  # the repeat memory too
            assert all(torch.equal(x, y) for x, y in zip(
                loop.policy.repeats.values(), plain.policy.repeats.values(), strict=True))
    for loop in loops:
        loop.env.close()


@pytest.mark.parametrize("algo, task_name, n", [("ngac", "Pendulum-v1", 1),
                                                 ("qlearning", "Pendulum-v1", 2),
                                                 ("ngac-lambda", "Pendulum-v1", 1),
                                                 ("ngac-lambda", "arm-8", 2)])
def test_held_draws_are_held_alike_by_the_fused_step_and_the_step_by_step_loop(algo, task_name,
                                                                                n):
    # noise_hold 4: the compiled steps take the held draws from the policy and draw only the
    # rest (the mixing's uniforms; on arm-8 the update's a'), in the step-by-step order;
    # Pendulum-v1's episodes end at 200 steps, whose reset states act step by step
    loops = [_loop(task_name, algo, n, 4, mode) for mode in ("direct", "plain")]
    for loop in loops:
        loop.policy.noise_hold = 4
    for i in range(210):
        act_next = i % 7 != 3 and i < 209
        b = loops[1].step(act_next)
        a = loops[0].step(act_next)
        assert a[:2] == b[:2] and torch.equal(a[2], b[2]), i
        assert torch.equal(loops[0].diagnostics, loops[1].diagnostics), i
    held = [loop.policy.held for loop in loops]
    assert held[0]["used"] == held[1]["used"] and torch.equal(held[0]["noise"], held[1]["noise"])
    assert torch.equal(loops[0].policy.generator.get_state(),
                       loops[1].policy.generator.get_state())
    _assert_same(_weights(loops[0].loss), _weights(loops[1].loss))
    for loop in loops:
        loop.env.close()


@pytest.mark.parametrize("settings", [{"repeat_of": "coding"}, {"uniform_on_repeat": 3},
                                      {"epsilon": 0.3, "uniform_on_repeat": 0}])
def test_the_fused_ngac_lambda_step_mixes_uniform_actions_as_the_step_by_step_loop(settings):
    # the compiled step compares the coded states or the observations, counts the repeats and
    # mixes in ε's uniform actions as policy.choose does, drawing the same uniforms
    loops = [_loop("arm-8", "ngac-lambda", 2, 6, mode) for mode in ("fused", "plain")]
    for loop in loops:
        for key, value in settings.items():
            setattr(loop.policy, key, value)
    for i in range(120):
        a, b = (loop.step(act_next=i < 119) for loop in loops)  # the last leaves no draw
        assert a[:2] == b[:2] and torch.equal(a[2], b[2]), i
    assert torch.equal(loops[0].policy.generator.get_state(),
                       loops[1].policy.generator.get_state())
    memories = [loop.policy.repeats for loop in loops]
    assert (memories[0] is None) == (memories[1] is None)
    if memories[0] is not None:
        assert all(torch.equal(memories[0][k], memories[1][k]) for k in ("state", "run"))
    _assert_same(_weights(loops[0].loss), _weights(loops[1].loss))
    for loop in loops:
        loop.env.close()


@pytest.mark.parametrize("algo", ["ngac", "ngac-lambda"])
def test_the_fused_step_writes_to_tensors_replaced_or_moved_between_steps(algo):
    # a parameter replaced, the state coding replaced (by a copy with other bounds), a trace
    # buffer replaced, a weight given new storage (.data) and buffers moved to shared memory
    # (as for a multi-process collector): the compiled step reads its tables again and reads
    # and updates the new tensors, as step by step (Pendulum-v1: every step's TD error moves
    # the weights)
    loops = [_loop("Pendulum-v1", algo, 1, 5, mode) for mode in ("fused", "plain")]
    served = 0
    for i in range(90):
        if i in (30, 45, 60):
            for loop in loops:
                policy, loss = loop.policy, loop.loss
                if i == 30:
                    policy.theta = torch.nn.Parameter(policy.theta.detach().clone())
                    policy.state_coding = copy.deepcopy(policy.state_coding)
                    policy.state_coding.low.sub_(0.5)
                    if algo == "ngac-lambda":
                        loss.critic_trace = loss.critic_trace.clone()
                elif i == 45:  # the weights stay where they are
                    policy.state_coding.share_memory()
                    if algo == "ngac-lambda":
                        loss.reward_stats.share_memory_()
                else:
                    loss.advantage_weights.data = loss.advantage_weights.data.clone()
        a, b = (loop.step(act_next=i not in (29, 44, 59, 89)) for loop in loops)
        served += loops[0]._pending
        assert a[:2] == b[:2] and torch.equal(a[2], b[2]), i
    assert served > 80
    _assert_same(_weights(loops[0].loss), _weights(loops[1].loss))
    assert torch.equal(loops[0].policy.theta, loops[1].policy.theta)
    for loop in loops:
        loop.env.close()


def _half_pendulum(seed=None):
    from torchrl.envs import DTypeCastTransform, GymEnv, TransformedEnv

    env = TransformedEnv(GymEnv("Pendulum-v1"), DTypeCastTransform(
        torch.float32, torch.float16, in_keys=["observation"]))
    if seed is not None:
        env.set_seed(seed)
    return env


def test_the_fused_ngac_lambda_step_compares_float16_observations_as_step_by_step():
    # the repeat memory of a float16 observation (written step by step by the set-up sample)
    # is widened for the compiled comparison: the same run, across an episode end
    from rrcc_torch.trainers.tasks import Task, register_task

    register_task(Task("env:half-pendulum", _half_pendulum, (20,), renders=False))
    loops = [_loop("env:half-pendulum", "ngac-lambda", 1, 3, mode)
             for mode in ("fused", "plain")]
    for i in range(230):
        a, b = (loop.step(act_next=i < 229) for loop in loops)
        assert a[:2] == b[:2] and torch.equal(a[2], b[2]), i
    assert torch.equal(loops[0].policy.generator.get_state(),
                       loops[1].policy.generator.get_state())
    _assert_same(_weights(loops[0].loss), _weights(loops[1].loss))
    for loop in loops:
        loop.env.close()


@pytest.mark.parametrize("setting", [("epsilon", 0.3), ("uniform_on_repeat", True)])
def test_the_fused_step_steps_aside_for_a_policy_that_mixes_in_uniform_actions(setting):
    # the compiled step draws the Boltzmann sample only: with uniform actions the loop goes
    # step by step, and the run is the step-by-step loop's, uniform actions included
    loops = [_loop("Pendulum-v1", "ngac", 1, 5, mode) for mode in ("fused", "plain")]
    for loop in loops:
        setattr(loop.policy, *setting)
    for i in range(60):
        a, b = (loop.step() for loop in loops)
        assert a[:2] == b[:2] and torch.equal(a[2], b[2]), i
        assert torch.equal(loops[0].diagnostics, loops[1].diagnostics), i
    assert torch.equal(loops[0].policy.generator.get_state(),
                       loops[1].policy.generator.get_state())
    _assert_same(_weights(loops[0].loss), _weights(loops[1].loss))
    for loop in loops:
        loop.env.close()


def test_a_plain_gym_env_is_stepped_directly_for_the_unfused_learner_too():
    # step by step (no compiled step), the direct env step gives the learner the numbers
    # TorchRL's step_and_maybe_reset gives (an episode ends at 200 steps)
    direct, torchrl = (_loop("Pendulum-v1", "ngac-lambda", 1, 2, mode)
                       for mode in ("direct", "fused"))
    direct._fused = torchrl._fused = None
    assert direct._direct is not None and torchrl._direct is None
    for i in range(205):
        a, b = direct.step(), torchrl.step()
        assert a[:2] == b[:2] and torch.equal(a[2], b[2]), i
        assert torch.equal(direct.diagnostics, torchrl.diagnostics)
        assert torch.equal(direct.transition.bootstrap, torchrl.transition.bootstrap)
    _assert_same(_weights(direct.loss), _weights(torchrl.loss))
    for loop in (direct, torchrl):
        loop.env.close()


@pytest.mark.parametrize("algo, fused", [("ngac", True), ("qlearning", False),
                                         ("ngac-lambda", True), ("ngac-lambda", False)])
def test_a_pybullet_env_is_stepped_directly_with_the_numbers_of_step_and_maybe_reset(algo,
                                                                                      fused):
    # a crawler whose episodes are cut at 25 steps: truncated, bootstrapped, reset (with the
    # env's own noisy restart), each with the compiled step and without it
    from rrcc_torch.envs import CrawlerEnv

    loops = []
    for direct in (True, False):
        torch.manual_seed(6)
        env = CrawlerEnv(legs=2, seed=6, max_steps=25, init_noise=0.05)
        policy, loss = make_agent(get_task("crawler-2"), algo, env, 6)
        loop = OnlineLoop(env, policy, loss, ALPHA_P)
        assert loop._direct is not None
        if not direct:
            loop._direct = None
        if not fused:
            loop._fused = None
        loop.start()
        loops.append(loop)
    ends = 0
    for i in range(80):
        act_next = i % 9 != 4
        a, b = (loop.step(act_next) for loop in loops)
        assert a[:2] == b[:2] and torch.equal(a[2], b[2]), i
        assert torch.equal(loops[0].diagnostics, loops[1].diagnostics), i
        assert torch.equal(loops[0].ended, loops[1].ended), i
        ends += int(loops[0].ended.sum())
        for field in ("next_state_idx", "reward", "bootstrap"):
            x, y = (getattr(loop.transition, field) for loop in loops)
            assert x.dtype == y.dtype and torch.equal(x, y), (i, field)
    assert ends == 3
    _assert_same(_weights(loops[0].loss), _weights(loops[1].loss))
    assert torch.equal(loops[0].policy.generator.get_state(), loops[1].policy.generator.get_state())
    assert (loops[0].env.sim.q == loops[1].env.sim.q).all()
    for loop in loops:
        loop.env.close()


def _direct_against_torchrl(build, task_name, algo, seed, steps, skip):
    """Four loops on ``build()``'s env: stepped directly and through TorchRL's
    ``step_and_maybe_reset``, each fused and step by step; ``steps`` steps (every ``skip``-th
    and the last leave their draws to the next), all compared with the plain TorchRL loop at
    every step and at the end. Returns the loops and each step's ``ended`` flags."""
    loops = []
    for mode in ("direct", "fused", "direct-plain", "plain"):
        torch.manual_seed(seed)
        env = build()
        policy, loss = make_agent(get_task(task_name), algo, env, seed)
        loop = OnlineLoop(env, policy, loss, ALPHA_P)
        assert loop._direct is not None
        if mode in ("fused", "plain"):
            loop._direct = None
        if mode.endswith("plain"):
            loop._fused = None
        loop.start()
        loops.append(loop)
    ended = []
    for i in range(steps):
        act_next = i % skip != 1 and i < steps - 1
        *others, ref = (loop.step(act_next) for loop in loops)
        for loop, out in zip(loops[:-1], others, strict=True):
            assert out[:2] == ref[:2] and torch.equal(out[2], ref[2]), i
            assert torch.equal(loop.diagnostics, loops[-1].diagnostics), i
            assert torch.equal(loop.ended, loops[-1].ended), i
            for field in ("next_state_idx", "reward", "bootstrap"):
                x, y = getattr(loop.transition, field), getattr(loops[-1].transition, field)
                assert x.dtype == y.dtype and torch.equal(x, y), (i, field)
        ended.append(loops[0].ended.clone())
    for loop in loops[:-1]:
        _assert_same(_weights(loop.loss), _weights(loops[-1].loss))
        assert torch.equal(loop.policy.generator.get_state(),
                           loops[-1].policy.generator.get_state())
    return loops, torch.stack(ended)


@pytest.mark.parametrize("algo", ["ngac", "qlearning", "ngac-lambda"])
def test_a_serial_env_of_crawlers_is_stepped_directly_with_the_numbers_of_step_and_maybe_reset(
        algo):
    # three crawlers cut at 9, 14 and 21 steps (noisy restarts), each env stepped and
    # restarted directly, against the SerialEnv stepped through TorchRL; fused and plain
    from functools import partial

    from torchrl.envs import SerialEnv

    from rrcc_torch.envs import CrawlerEnv

    def build():
        return SerialEnv(3, [partial(CrawlerEnv, legs=1, seed=5 + i, max_steps=k,
                                     init_noise=0.05) for i, k in enumerate((9, 14, 21))])

    loops, ended = _direct_against_torchrl(build, "crawler-1", algo, 5, 45, 4)
    assert ended.sum(0).tolist() == [5, 3, 2]
    for loop in loops[:-1]:
        for mine, theirs in zip(loop.env._envs, loops[-1].env._envs, strict=True):
            assert (mine.sim.q == theirs.sim.q).all()
    for loop in loops:
        loop.env.close()


@pytest.mark.parametrize("algo", ["ngac", "qlearning", "ngac-lambda"])
def test_a_batch_of_arms_is_stepped_directly_with_the_numbers_of_step_and_maybe_reset(algo):
    # three arms cut every 7 steps, restarted with noise, against the batch stepped through
    # TorchRL; fused and plain
    from rrcc_torch.envs import ArmBatchEnv

    def build():
        return ArmBatchEnv(links=4, num_envs=3, seed=2, max_steps=7, init_noise=0.05)

    loops, ended = _direct_against_torchrl(build, "arm-4", algo, 2, 30, 4)
    assert ended.sum(0).tolist() == [4, 4, 4]
    for loop in loops[:-1]:
        for mine, theirs in zip(loop.env.sims, loops[-1].env.sims, strict=True):
            assert (mine.q == theirs.q).all()


def test_a_pybullet_env_changed_by_a_subclass_a_patch_or_a_transform_goes_through_torchrl():
    # the direct step reads the crawler's own hooks: a subclass may change what a step returns
    # through any of them (here the packed observation), a patch on the instance likewise
    from torchrl.envs import TransformedEnv
    from torchrl.envs.transforms import RewardScaling

    from rrcc_torch.envs import CrawlerEnv

    class Halved(CrawlerEnv):
        def _pack(self, *args):
            out = super()._pack(*args)
            out["joint_angles"] = out["joint_angles"] / 2
            return out

    def patched():
        env = CrawlerEnv(legs=2, seed=0)
        step = env.step_and_maybe_reset
        env.step_and_maybe_reset = lambda td: step(td)
        return env

    from functools import partial

    from torchrl.envs import SerialEnv

    from rrcc_torch.envs import ArmBatchEnv

    class Arms(ArmBatchEnv):  # the batch's hooks likewise
        pass

    def patched_arms():
        env = ArmBatchEnv(links=8, num_envs=2, seed=0)
        env._observation = lambda: {"joint_angles": torch.zeros(2, 8)}
        return env

    for task, build in (
            ("crawler-2", lambda: Halved(legs=2, seed=0)), ("crawler-2", patched),
            ("crawler-2", lambda: TransformedEnv(CrawlerEnv(legs=2, seed=0),
                                                 RewardScaling(0.0, 2.0))),
            ("crawler-2", lambda: SerialEnv(2, [partial(Halved, legs=2, seed=0)] * 2)),
            ("arm-8", lambda: Arms(links=8, num_envs=2, seed=0)), ("arm-8", patched_arms)):
        env = build()
        policy, loss = make_agent(get_task(task), "ngac", env, 0)
        assert OnlineLoop(env, policy, loss, ALPHA_P)._direct is None, task
        env.close()


@pytest.mark.parametrize("algo", ["ngac", "qlearning"])
def test_the_fused_step_follows_a_reload_of_other_rectangles_between_steps(algo):
    # load_state_dict copies θ and the rectangles in place and rebuilds the sampler's bit
    # sets: the compiled step must read them again
    donor = _loop("Pendulum-v1", algo, 1, 7, "plain")
    state = {k: v.clone() for k, v in donor.loss.state_dict().items()}
    donor.env.close()
    loops = [_loop("Pendulum-v1", algo, 1, 0, mode) for mode in ("direct", "fused", "plain")]
    for i in range(40):
        outs = [loop.step(act_next=i != 20) for loop in loops]  # no draw across the reload
        if i == 20:
            for loop in loops:
                loop.loss.load_state_dict(state)
        assert all(o[:2] == outs[-1][:2] and torch.equal(o[2], outs[-1][2])
                   for o in outs[:-1]), i
    for loop in loops[:-1]:
        _assert_same(_weights(loop.loss), _weights(loops[-1].loss))
    for loop in loops:
        loop.env.close()


def _staggered(limits, seed):
    """gymnasium's vector env of Pendulum-v1s whose episodes end every ``limits[i]`` steps,
    as the gymnasium tasks wrap theirs (same-step autoreset)."""
    import gymnasium
    from torchrl.envs import GymWrapper

    vec = gymnasium.vector.SyncVectorEnv(
        [lambda k=k: gymnasium.make("Pendulum-v1", max_episode_steps=k) for k in limits],
        autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)
    env = GymWrapper(vec)
    env.set_seed(seed)
    return env


@pytest.mark.parametrize("algo", ["ngac", "qlearning", "ngac-lambda"])
def test_a_vector_env_is_stepped_directly_with_the_numbers_of_step_and_maybe_reset(algo):
    # envs ending apart (an ended env's final observation is its next state, its reset one
    # is acted on) and together (TorchRL's wrapper then resets them all once more), each
    # with the compiled step and without it, against TorchRL's path
    loops, ended = _direct_against_torchrl(lambda: _staggered((6, 9, 12), 3), "Pendulum-v1",
                                           algo, 3, 80, 5)
    assert ended.sum(0).tolist() == [13, 8, 6] and int(ended.all(1).sum()) == 2
    for loop in loops:
        loop.env.close()


def test_a_gym_env_is_stepped_directly_only_where_its_numbers_are_the_losss():
    from torchrl.envs import GymEnv

    loop = _loop("Pendulum-v1", "ngac", 1, 0)
    assert loop._direct is not None
    loop.env.close()
    def patched():  # a step replaced on the instance: the loop must call it
        env = GymEnv("Pendulum-v1")
        step = env.step_and_maybe_reset
        env.step_and_maybe_reset = lambda td: step(td)
        return env

    for build, keys in ((lambda: GymEnv("Pendulum-v1"), {"terminated": "done"}),
                        (lambda: GymEnv("Pendulum-v1", convert_actions_to_numpy=False), {}),
                        (patched, {})):
        env = build()
        policy, loss = make_agent(get_task("Pendulum-v1"), "ngac", env, 0)
        loss.set_keys(**keys)
        assert OnlineLoop(env, policy, loss, ALPHA_P)._direct is None
        env.close()
    with pytest.raises(ValueError, match="alpha_p must be a finite number >= 0, got nan"):
        OnlineLoop(env, policy, loss, float("nan"))


def test_a_vector_env_changed_by_a_transform_a_patch_or_its_reset_mode_goes_through_torchrl():
    import gymnasium
    from torchrl.envs import GymWrapper, RewardScaling

    def patched():
        env = _staggered((5, 7), 0)
        step = env.step_and_maybe_reset
        env.step_and_maybe_reset = lambda td: step(td)
        return env

    def disabled():  # resets by TorchRL's reset mask instead of within the step
        return GymWrapper(gymnasium.make_vec(
            "Pendulum-v1", num_envs=2, vectorization_mode="sync",
            vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.DISABLED}))

    def reads_twice(gym_env):  # TorchRL's reader of the wrapped env's reward, replaced
        base = getattr(gym_env, "base_env", gym_env)
        read = base.read_reward
        base.read_reward = lambda reward: read(reward * 2)
        return gym_env

    from torchrl.envs import GymEnv

    for build in (lambda: _staggered((5, 7), 0).append_transform(RewardScaling(0.0, 2.0)),
                  patched, disabled, lambda: reads_twice(_staggered((5, 7), 0)),
                  lambda: reads_twice(GymEnv("Pendulum-v1"))):
        env = build()
        policy, loss = make_agent(get_task("Pendulum-v1"), "ngac", env, 0)
        assert OnlineLoop(env, policy, loss, ALPHA_P)._direct is None
        env.close()
    env = _staggered((5, 7), 0)
    policy, loss = make_agent(get_task("Pendulum-v1"), "ngac", env, 0)
    assert OnlineLoop(env, policy, loss, ALPHA_P)._direct is not None
    env.close()


class _NaNAfter:
    """A Pendulum-v1 whose observation turns NaN at its ``k``-th step (a broken user env)."""

    def __init__(self, k):
        self.k = k

    def __call__(self, seed):
        from torchrl.envs import GymEnv, Transform, TransformedEnv

        k = self.k

        class Breaks(Transform):
            count = 0

            def _step(self, tensordict, next_tensordict):
                Breaks.count += 1
                if Breaks.count >= k:
                    next_tensordict["observation"] = torch.full_like(
                        next_tensordict["observation"], float("nan"))
                return next_tensordict

        return TransformedEnv(GymEnv("Pendulum-v1"), Breaks())


@pytest.mark.parametrize("algo", ["ngac", "qlearning", "ngac-lambda"])
def test_a_nan_next_state_is_named_and_a_diverged_update_refused(algo):
    from rrcc_torch.trainers.tasks import Task, register_task

    register_task(Task("env:nan-at-2", _NaNAfter(2), (5,), renders=False))
    for mode in ("direct", "fused", "plain"):
        fused = mode != "plain"
        loop = _loop("env:nan-at-2", algo, 1, 0, mode)
        loop.step()
        with pytest.raises(ValueError, match="input contains NaN"):
            loop.step()
        loop.env.close()
        loop = _loop("Pendulum-v1", algo, 1, 0, mode)
        loop.step()
        weights = loop.policy.theta if algo == "qlearning" else loop.loss.critic_weights
        weights.data.fill_(float("inf"))  # in place: the compiled step reads it too
        # the fused step updates before it acts; step by step, Q-learning acts on θ first
        message = "the update diverged" if fused or algo != "qlearning" else "v contains NaN"
        with pytest.raises(ValueError, match=message):
            loop.step()
        loop.env.close()
