"""NGACLambdaLoss, the ``ngac-lambda`` learner: its update against a plain NumPy loop, the
temperature controller reaching its target entropy, exact resume through train(), and bad
settings named."""

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from rrcc_torch import GibbsBoltzmannPolicy, NGACLambdaLoss, QBoltzmannPolicy
from rrcc_torch.trainers import TrainConfig, load_checkpoint, train

N_S, N_A = 30, 12


def _policy(seed: int = 0) -> GibbsBoltzmannPolicy:
    return GibbsBoltzmannPolicy.from_specs(
        Bounded(0.0, 1.0, shape=(2,)), Bounded(-1.0, 1.0, shape=(1,)), cells=7,
        n_state_features=N_S, n_action_features=N_A, activation=0.2, seed=seed)


def g(idx: torch.Tensor) -> np.ndarray:
    """``G(a) / (T_a ρ_a)`` from one row of action features."""
    out = np.zeros(N_A)
    out[idx[idx < N_A].numpy()] = 1.0 / (N_A * 0.2)
    return out


def _batch(policy, obs, next_obs, reward, terminated):
    td = policy(TensorDict({"observation": obs}, [1]))
    td["next"] = TensorDict({"observation": next_obs, "reward": reward.reshape(1, 1),
                             "terminated": terminated.reshape(1, 1)}, [1])
    return td


VARIANTS = {  # trace_cutoff, true_online, average_reward_step, entropy_anneal, axis_choices
    "truncated": (0.01, False, 0.0, 0.0, 1.0),
    "dense": (0.0, False, 0.0, 0.0, 1.0),
    "true-online-differential": (0.01, True, 0.05, 0.0, 1.0),
    "annealed": (0.01, False, 0.0, 30.0, 1.0),
    "annealed-to-a-floor": (0.01, False, 0.0, 30.0, 3.0),  # log 3 / log 7 = 0.56 > 0.4
}


@pytest.mark.parametrize(("exact", "backend", "variant"), [
    (True, "auto", "truncated"), (False, "auto", "truncated"), (True, "torch", "truncated"),
    (False, "auto", "dense"), (True, "auto", "true-online-differential"),
    (False, "torch", "true-online-differential"), (True, "auto", "annealed"),
    (False, "torch", "annealed"), (True, "auto", "annealed-to-a-floor"),
    (False, "torch", "annealed-to-a-floor"),
])
def test_updates_equal_a_plain_numpy_loop_on_100_transitions(exact, backend, variant):
    """Truncated (or dense) traces, the true-online critic and the average reward, the
    target's annealing and its floor, compatible
    features (``E_π g`` exact, or from a second draw ``a'``), reward scaling and the
    temperature, transition by transition, on both backends: a twin policy (same seed) draws
    the same actions from the reference's θ."""
    policy, twin = _policy(), _policy()
    policy.use_backend(backend)
    twin.normalize_state = True  # as the loss sets its own policy's
    gamma, alpha, lmbda, kappa, target, alpha_p = 0.9, 0.3, 0.6, 0.05, 0.4, 0.01
    cutoff, online, eta, anneal, choices = VARIANTS[variant]
    loss = NGACLambdaLoss(policy, gamma=gamma, alpha=alpha, lmbda=lmbda, v_init=0.5,
                          target_entropy=target, entropy_rate=kappa,
                          exact_cells=4096 if exact else 0, trace_cutoff=cutoff,
                          true_online=online, average_reward_step=eta,
                          entropy_anneal=anneal, axis_choices=choices)
    # rows leave the traces (γλ)^k < cutoff steps after they last held the state
    horizon = math.inf if cutoff == 0 else math.floor(math.log(cutoff) / math.log(gamma * lmbda))
    assert loss.trace_horizon == (2**62 if cutoff == 0 else horizon) == (2**62 if cutoff == 0
                                                                          else 7)
    step = alpha * N_S * 0.2  # the true-online a: α T_s ρ_s
    age = np.full(N_S, -1)
    average, previous = 0.0, 0.0
    every_g = policy.action_coding.active_from_cells(torch.arange(7)[:, None]).double().numpy()
    rho = 0.2  # the action coding's activation
    cells = 7
    v = np.full(N_S, 0.5)
    w = np.zeros((N_S, N_A))
    theta, theta_nat = np.zeros((N_S, N_A)), np.zeros((N_S, N_A))
    z, big_z = np.zeros(N_S), np.zeros((N_S, N_A))
    rewards: list[float] = []
    collision, beta = 1.0 / cells, 1.0
    gen = torch.Generator().manual_seed(5)
    for t in range(100):
        obs, next_obs = torch.rand(1, 2, generator=gen), torch.rand(1, 2, generator=gen)
        reward = torch.randn(1, generator=gen) * 3
        terminated = torch.tensor([t % 17 == 16])
        td = _batch(policy, obs, next_obs, reward, terminated)
        diag = loss.update(loss.transition(td), alpha_p=alpha_p)
        # the reference, with the twin's θ set to its own and its draws made in the same order
        with torch.no_grad():
            twin.theta.zero_()
            twin.theta[:N_S, :N_A] = torch.as_tensor(theta, dtype=torch.float32)
        cells_a, _, s_idx, a_idx = twin.choose(obs)
        s_in = s_idx[0][s_idx[0] < N_S].numpy()
        energy = theta[s_in].sum(0) @ every_g.T / (max(len(s_in), 1) * N_A)
        probs = np.exp(energy - energy.max())
        probs /= probs.sum()
        if exact:
            expected, same = probs @ every_g / (N_A * 0.2), float((probs ** 2).sum())
        else:
            cells_b, _, _, b_idx = twin.choose(None, s_idx)
            expected = g(b_idx[0])
            same = float(bool((cells_a == cells_b).all()))
        s2 = policy.state_coding(next_obs)[0]
        s2_in = s2[s2 < N_S].numpy()

        rewards.append(float(reward))
        std = float(np.std(rewards)) if len(rewards) > 1 else 1.0
        r = float(reward) / std
        value = v[s_in].mean() if len(s_in) else 0.0
        next_value = v[s2_in].mean() if len(s2_in) else 0.0
        bootstrap = 0.0 if bool(terminated) else 1.0
        delta = r - average + gamma * bootstrap * next_value - value
        average += eta * delta
        psi = g(a_idx[0]) - expected
        adv = (w[s_in].sum(0) @ psi) / len(s_in) if len(s_in) else 0.0
        dutch = z[s_in].sum() / len(s_in)
        age[age >= 0] += 1
        z[age > horizon], big_z[age > horizon] = 0.0, 0.0
        age[age > horizon] = -1
        z *= gamma * lmbda
        age[s_in] = 0
        if online:  # van Seijen & Sutton's true-online TD(λ), x = 1_A(s) / n(s)
            x = np.zeros(N_S)
            x[s_in] = 1.0 / len(s_in)
            z += (1.0 - step * gamma * lmbda * dutch) * x
            v += step * (delta + value - previous) * z - step * (value - previous) * x
            previous = next_value * bootstrap
        else:
            z[s_in] = 1.0
            v += alpha * delta * z
        big_z *= gamma * lmbda
        big_z[s_in] += psi
        w += alpha * delta * big_z
        w[s_in] -= alpha * adv * psi
        if bool(terminated):
            z[:], big_z[:], age[:], previous = 0.0, 0.0, -1, 0.0
        collision += kappa * (same - collision)
        goal = target + (1 - target) * math.exp(-(t + 1) / anneal) if anneal else target
        goal = max(goal, math.log(choices) / math.log(cells))  # one axis: log k nats
        assert loss.entropy_target() == pytest.approx(goal, rel=1e-12)
        beta *= math.exp(kappa * (-math.log(collision) / math.log(cells) - goal))
        theta_nat += alpha_p * w
        theta = beta * theta_nat / rho
        np.testing.assert_allclose(diag[0].numpy(), [delta, adv, value], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(loss.critic_weights.detach().numpy(), v, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(loss.advantage_weights.detach().numpy(), w, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(policy.theta[:N_S, :N_A].detach().numpy(), theta, rtol=1e-3,
                               atol=1e-4)
    assert float(loss.inverse_temperature) == pytest.approx(beta, rel=1e-6)
    assert policy.theta[N_S:].abs().sum() == 0 and policy.theta[:, N_A:].abs().sum() == 0


def _collision_entropy(policy: GibbsBoltzmannPolicy, obs: torch.Tensor) -> float:
    """The policy's exact collision entropy ``-log Σ π²`` over its grid, as a fraction of
    ``log C``, averaged over the states ``obs``."""
    coding = policy.action_coding
    grid = torch.arange(int(coding.cells[0]))[:, None]
    dense = coding.dense(coding.cell_centres(grid))  # [C, 2 T_a]
    state_idx = policy.state_coding(obs)
    theta_sa = policy.state_action_weights(state_idx)  # [B, 2 T_a]
    inside = (state_idx < policy.n_state_features).sum(-1, keepdim=True).clamp_min(1)
    energy = theta_sa @ dense.T / (inside * policy.n_action_features)  # a mean per state
    probs = torch.softmax(energy, -1)
    return float((-torch.log((probs ** 2).sum(-1))).mean() / math.log(grid.shape[0]))


def test_the_temperature_controller_reaches_its_target_entropy_on_a_toy_task():
    """On a bandit (one reward per action, any state) the policy would turn greedy; the
    controller holds its collision entropy at the target instead."""
    policy = _policy(seed=3)
    target = 0.3
    loss = NGACLambdaLoss(policy, gamma=0.0, lmbda=0.0, target_entropy=target,
                          entropy_rate=0.02, entropy_anneal=500.0)  # 1 → ~0.3017 by 3000
    gen = torch.Generator().manual_seed(0)
    for _ in range(3000):
        obs = torch.rand(1, 2, generator=gen)
        td = policy(TensorDict({"observation": obs}, [1]))
        reward = -(td["action"] - 0.5).abs().reshape(1) * 4  # best near +0.5
        td["next"] = TensorDict({"observation": torch.rand(1, 2, generator=gen),
                                 "reward": reward.reshape(1, 1),
                                 "terminated": torch.ones(1, 1, dtype=torch.bool)}, [1])
        loss.update(loss.transition(td), alpha_p=0.05)
    probe = torch.rand(200, 2, generator=gen)
    assert _collision_entropy(policy, probe) == pytest.approx(target, abs=0.08)
    greedy, *_ = policy.choose(probe, greedy=True)
    assert (greedy.float().mean() - 4.5).abs() < 1.0  # cell 4-5 of 7 hold +0.5 (learned)
    assert float(loss.inverse_temperature) != 1.0


@pytest.mark.parametrize("options", [{}, {"true_online": True, "average_reward_step": 0.01,
                                          "axis_choices": 3.0, "epsilon": 0.1}])
def test_train_runs_ngac_lambda_and_resumes_exactly(tmp_path, options):
    run = {"env": "Pendulum-v1", "algo": "ngac-lambda", "steps": 300, "window": 100,
           "checkpoint_every": 100, "seed": 1, "n_state_features": 100, **options}
    straight = train(**run)
    out = tmp_path / "run"
    train(**run, out=out, stop_after=150)
    resumed = train(**run, out=out, resume=True)
    assert [r["avg_reward"] for r in straight.curve] == [r["avg_reward"] for r in resumed.curve]
    for name in ("critic_weights", "advantage_weights", "critic_trace", "advantage_trace",
                 "trace_age", "reward_stats", "collision", "inverse_temperature",
                 "average_reward", "previous_value", "updates"):
        assert torch.equal(getattr(straight.loss, name), getattr(resumed.loss, name)), name
    assert torch.equal(straight.policy.theta, resumed.policy.theta)
    assert straight.loss.true_online == bool(options)
    assert (float(straight.loss.average_reward) != 0.0) == bool(options)
    saved = load_checkpoint(out / "checkpoint.pt")["config"]
    assert (saved["gamma"], saved["lmbda"], saved["target_entropy"],
            saved["normalize_reward"], saved["state_activation"], saved["trace_cutoff"],
            saved["true_online"]) == (0.98, 0.7, 0.2, True, 0.05, 0.01, bool(options))
    assert straight.policy.epsilon == saved["epsilon"] == (0.1 if options else 0.0)
    assert (saved["uniform_on_repeat"], saved["repeat_of"]) == (1, "observation")
    assert (straight.policy.uniform_on_repeat, straight.policy.repeat_of) == (1, "observation")


@pytest.mark.parametrize("env, repeat_of, k, stop", [("MountainCarContinuous-v0", "coding", 2, 150),
                                                     ("arm-8", "observation", 1, 200)])
def test_a_resumed_run_remembers_how_long_the_state_has_repeated(tmp_path, env, repeat_of, k,
                                                                  stop):
    # the car starts nearly at rest: its coded state repeats for steps on end; the arm stops
    # at obstacles: its observation repeats. At the checkpoint the next sample is due to be
    # uniform (a run of at least k repeats)
    run = {"env": env, "algo": "ngac-lambda", "steps": 300, "window": 100,
           "checkpoint_every": 100, "seed": 1, "n_state_features": 100, "epsilon": 0.0,
           "uniform_on_repeat": k, "repeat_of": repeat_of, "noise_hold": 1}
    straight = train(**run)
    out = tmp_path / "run"
    train(**run, out=out, stop_after=stop)
    assert int(load_checkpoint(out / "checkpoint.pt")["repeats"]["run"][0]) >= k
    resumed = train(**run, out=out, resume=True)
    assert [r["avg_reward"] for r in straight.curve] == [r["avg_reward"] for r in resumed.curve]
    assert torch.equal(straight.policy.theta, resumed.policy.theta)


def test_a_resumed_run_holds_the_draws_the_straight_run_held(tmp_path):
    # the checkpoint at step 100 falls inside a hold of 16 samples (the 7th began at 97)
    from rrcc_torch.trainers.online import ResumeError

    run = {"env": "MountainCarContinuous-v0", "algo": "ngac-lambda", "steps": 300,
           "window": 100, "checkpoint_every": 100, "seed": 1, "n_state_features": 100,
           "noise_hold": 16}
    straight = train(**run)
    out = tmp_path / "run"
    train(**run, out=out, stop_after=150)
    saved = load_checkpoint(out / "checkpoint.pt")
    assert saved["config"]["noise_hold"] == 16 and 1 < saved["held"]["used"] < 16
    resumed = train(**run, out=out, resume=True)
    assert [r["avg_reward"] for r in straight.curve] == [r["avg_reward"] for r in resumed.curve]
    assert torch.equal(straight.policy.theta, resumed.policy.theta)
    unheld = train(**{**run, "noise_hold": 1})
    assert not torch.equal(unheld.policy.theta, straight.policy.theta)
    with pytest.raises(ResumeError, match="noise_hold 16 -> 4"):
        train(**{**run, "noise_hold": 4}, out=out, resume=True)


def test_the_algo_defaults_fill_only_what_is_left_out():
    config = TrainConfig(task="Pendulum-v1", algo="ngac-lambda", gamma=0.9)
    config.check()
    assert (config.gamma, config.n_state_features, config.v_init) == (0.9, 1000, 0.0)
    paper = TrainConfig(task="Pendulum-v1")
    paper.check()
    assert (paper.gamma, paper.n_state_features, paper.v_init, paper.lmbda) == (0.9, 200,
                                                                                   20.0, 0.0)


@pytest.mark.parametrize("kwargs, message", [
    ({"lmbda": 1.5}, "lmbda must be a finite number >= 0 and <= 1"),
    ({"target_entropy": -0.1}, "target_entropy must be a finite number > 0 and <= 1"),
    ({"target_entropy": 1.2}, "target_entropy must be a finite number > 0 and <= 1"),
    ({"entropy_rate": 0.0}, "entropy_rate must be a finite number > 0 and <= 1"),
    ({"normalize_reward": "yes"}, "normalize_reward"),
    ({"trace_cutoff": 1.0}, "trace_cutoff must be a finite number >= 0 and < 1"),
    ({"trace_cutoff": -0.01}, "trace_cutoff must be a finite number >= 0 and < 1"),
    ({"true_online": 2}, "true_online"),
    ({"average_reward_step": 1.5}, "average_reward_step must be a finite number >= 0 and <= 1"),
    ({"entropy_anneal": -1.0}, "entropy_anneal must be a finite number >= 0"),
    ({"axis_choices": 0.5}, "axis_choices must be a finite number >= 1"),
])
def test_bad_settings_are_refused_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NGACLambdaLoss(_policy(), **kwargs)
    if set(kwargs) <= {"lmbda", "trace_cutoff", "true_online", "average_reward_step",
                       "entropy_anneal", "axis_choices"}:
        with pytest.raises(ValueError, match=message):  # the same through train()'s config
            TrainConfig(task="Pendulum-v1", algo="ngac-lambda", **kwargs).check()


def test_an_epsilon_outside_the_unit_interval_is_refused_by_the_config():
    with pytest.raises(ValueError, match="epsilon must be a finite number >= 0 and <= 1"):
        TrainConfig(task="Pendulum-v1", algo="ngac-lambda", epsilon=-0.1).check()


@pytest.mark.parametrize("value", [2.5, -1, "3"])
def test_a_repeat_count_that_is_not_an_int_from_0_is_refused_by_the_config(value):
    with pytest.raises(ValueError, match="uniform_on_repeat must be an int >= 0"):
        TrainConfig(task="Pendulum-v1", algo="ngac-lambda", uniform_on_repeat=value).check()
    saved = TrainConfig(task="Pendulum-v1", algo="ngac-lambda", uniform_on_repeat=True)
    saved.check()  # a config saved while the option was a flag
    assert saved.uniform_on_repeat == 1 and type(saved.uniform_on_repeat) is int


def test_truncated_traces_hold_only_the_rows_met_within_their_horizon():
    """With ``γλ = 0.5`` and a cutoff of 0.1 a row stays on the traces for 3 steps after its
    rectangle last held the state; no other row carries a trace."""
    policy = _policy()
    loss = NGACLambdaLoss(policy, gamma=1.0, lmbda=0.5, trace_cutoff=0.1)
    assert loss.trace_horizon == 3
    gen = torch.Generator().manual_seed(3)
    met: list[set[int]] = []
    for _ in range(12):
        obs, next_obs = torch.rand(1, 2, generator=gen), torch.rand(1, 2, generator=gen)
        td = _batch(policy, obs, next_obs, torch.ones(1), torch.tensor([False]))
        tr = loss.transition(td)
        loss.update(tr)
        met.append({int(j) for j in tr.state_idx[0] if j < N_S})
        recent = set().union(*met[-4:])
        carried = {int(j) for j in torch.nonzero(loss.critic_trace).flatten()}
        assert carried == recent == {int(j) for j in torch.nonzero(loss.trace_age >= 0)}
        assert set(torch.nonzero(loss.advantage_trace.abs().sum(1)).flatten().tolist()) <= recent


def test_a_policy_that_scales_its_own_energy_and_a_batch_without_sequential_are_refused():
    q_policy = QBoltzmannPolicy.from_specs(Bounded(0.0, 1.0, shape=(2,)),
                                           Bounded(-1.0, 1.0, shape=(1,)), cells=7, seed=0)
    with pytest.raises(TypeError, match="GibbsBoltzmannPolicy itself"):
        NGACLambdaLoss(q_policy)
    policy = _policy()
    loss = NGACLambdaLoss(policy)
    td = policy(TensorDict({"observation": torch.rand(3, 2)}, [3]))
    td["next"] = TensorDict({"observation": torch.rand(3, 2), "reward": torch.ones(3, 1),
                             "terminated": torch.zeros(3, 1, dtype=torch.bool)}, [3])
    with pytest.raises(ValueError, match="needs sequential=True"):
        loss.update(loss.transition(td))
    with pytest.raises(ValueError, match="update must be 'step'"):
        train(env="Pendulum-v1", algo="ngac-lambda", steps=100, window=50, update="sgd")


def test_a_state_normalised_policy_is_the_same_on_both_backends():
    """``normalize_state``: Θ a mean over each state's own rectangles, in the compiled kernels
    and in torch ops alike (energy, Θ of the taken action, and the fused draw); the
    complement rows of ``theta`` are not read, whatever they hold."""
    compiled, plain = _policy(seed=4), _policy(seed=4)
    for p in (compiled, plain):
        p.normalize_state = True
        with torch.no_grad():
            p.theta.copy_(torch.randn(p.theta.shape, generator=torch.Generator().manual_seed(1)))
    plain.use_backend("torch")
    obs = torch.rand(16, 2, generator=torch.Generator().manual_seed(2))
    state_idx = compiled.state_coding(obs)
    inside = (state_idx < N_S).sum(-1).clamp_min(1)
    v_c, c0_c = compiled.energy_weights(state_idx)
    v_p, c0_p = plain.energy_weights(state_idx)
    torch.testing.assert_close(v_c, v_p)
    rows = compiled.theta[state_idx] * (state_idx < N_S)[..., None]  # the complements: out
    expected = (rows[..., :N_A] - rows[..., N_A:]).sum(1) / (inside[:, None] * N_A)
    torch.testing.assert_close(v_c, expected.detach())
    torch.testing.assert_close(c0_c, c0_p)
    torch.testing.assert_close(c0_c, (rows[..., N_A:].sum((1, 2)) / (inside * N_A)).detach())
    cells, _, _, action_idx = compiled.choose(obs)
    value = compiled.theta_value(state_idx, action_idx)
    torch.testing.assert_close(value, plain.theta_value(state_idx, action_idx))
    g = torch.zeros(16, 2 * N_A).scatter_(1, action_idx, 1.0)
    torch.testing.assert_close(value, ((v_c * g[:, :N_A]).sum(-1) + c0_c).detach())
    twin_cells, *_ = plain.choose(obs)
    assert torch.equal(cells, twin_cells)  # the same draws from the same generator state


@pytest.mark.parametrize("exact", [True, False])
def test_a_batch_updates_in_turn_alike_on_both_backends(exact):
    """Sequential batches of 4 (episode ends inside, truncated traces, the true-online critic
    and the average reward on): the compiled update and the torch one agree."""
    learners = []
    for backend in ("auto", "torch"):
        policy = _policy(seed=7)
        policy.use_backend(backend)
        loss = NGACLambdaLoss(policy, exact_cells=4096 if exact else 0, true_online=True,
                              average_reward_step=0.02, entropy_anneal=20.0)
        gen = torch.Generator().manual_seed(11)
        for t in range(25):
            obs, next_obs = torch.rand(4, 2, generator=gen), torch.rand(4, 2, generator=gen)
            td = policy(TensorDict({"observation": obs}, [4]))
            td["next"] = TensorDict({
                "observation": next_obs, "reward": torch.randn(4, 1, generator=gen),
                "terminated": torch.tensor([[t % 5 == 4], [False], [t % 7 == 6], [False]])},
                [4])
            loss.update(loss.transition(td), alpha_p=0.01, sequential=True)
        learners.append((policy, loss))
    (p1, l1), (p2, l2) = learners
    for name, value in l1.state_dict().items():
        torch.testing.assert_close(value, l2.state_dict()[name], rtol=1e-4, atol=1e-5,
                                   msg=name)
    torch.testing.assert_close(p1.theta, p2.theta, rtol=1e-3, atol=1e-4)


def test_true_online_with_several_envs_is_refused_naming_it():
    with pytest.raises(ValueError, match="true_online needs num_envs=1"):
        TrainConfig(task="Pendulum-v1", algo="ngac-lambda", true_online=True, num_envs=2,
                    steps=100, window=50).check()


def test_the_losses_td_error_subtracts_the_average_reward():
    """``forward``'s δ is the update's: with ``R̄ ≠ 0`` both subtract it."""
    policy = _policy()
    loss = NGACLambdaLoss(policy, average_reward_step=0.5, normalize_reward=False)
    gen = torch.Generator().manual_seed(2)
    for _ in range(3):
        td = _batch(policy, torch.rand(1, 2, generator=gen), torch.rand(1, 2, generator=gen),
                    torch.ones(1), torch.tensor([False]))
        loss.update(loss.transition(td))
    assert float(loss.average_reward) != 0.0
    td = _batch(policy, torch.rand(1, 2, generator=gen), torch.rand(1, 2, generator=gen),
                torch.ones(1), torch.tensor([False]))
    seen = float(loss(td)["td_error"])
    delta = float(loss.update(loss.transition(td))[0, 0])
    assert seen == pytest.approx(delta, abs=1e-5)


def test_a_checkpoint_older_than_the_repeat_settings_resumes_as_it_ran(tmp_path):
    """A saved config without ``uniform_on_repeat``/``repeat_of`` ran with neither: ``rrcc
    train --resume`` and ``train(resume=True)`` continue it so (the straight run's curve), and
    ``train()`` given today's default names the difference instead of changing the run."""
    from rrcc_torch.trainers.checkpoint import save_checkpoint
    from rrcc_torch.trainers.cli import main
    from rrcc_torch.trainers.online import ResumeError, read_curve

    run = {"env": "Pendulum-v1", "algo": "ngac-lambda", "steps": 300, "window": 100,
           "checkpoint_every": 100, "seed": 1, "n_state_features": 100}
    straight = train(**run, uniform_on_repeat=0)
    out = tmp_path / "run"
    train(**run, uniform_on_repeat=0, out=out, stop_after=200)
    state = load_checkpoint(out / "checkpoint.pt")
    for key in ("uniform_on_repeat", "repeat_of"):
        del state["config"][key]
    assert "repeats" not in state  # a policy without the escape remembers nothing
    save_checkpoint(out / "checkpoint.pt", state)
    with pytest.raises(ResumeError, match="uniform_on_repeat 0 -> 1"):
        train(**run, uniform_on_repeat=1, out=out, resume=True)
    kept = train(out=out, resume=True, stop_after=50)  # its own settings: as it ran
    assert (kept.config.uniform_on_repeat, kept.config.repeat_of) == (0, "coding")
    main(["train", "--env", "Pendulum-v1", "--algo", "ngac-lambda", "--steps", "300",
          "--out", str(out), "--resume"])
    resumed = load_checkpoint(out / "checkpoint.pt")
    assert int(resumed["step"]) == 300
    assert (resumed["config"]["uniform_on_repeat"], resumed["config"]["repeat_of"]) == (0,
                                                                                        "coding")
    curve = [float(r["avg_reward"]) for r in read_curve(out / "curve.csv")]
    assert curve == pytest.approx([r["avg_reward"] for r in straight.curve], rel=1e-9)


def test_a_checkpoint_whose_repeat_memory_does_not_fit_is_refused_naming_it(tmp_path):
    from rrcc_torch.trainers.checkpoint import CheckpointError, save_checkpoint

    run = {"env": "Pendulum-v1", "algo": "ngac-lambda", "steps": 200, "window": 100,
           "checkpoint_every": 100, "seed": 1, "n_state_features": 100}
    out = tmp_path / "run"
    train(**run, out=out, stop_after=100)
    state = load_checkpoint(out / "checkpoint.pt")
    state["repeats"] = {"state": torch.zeros(1, 2), "run": torch.zeros(1, dtype=torch.long)}
    save_checkpoint(out / "checkpoint.pt", state)
    with pytest.raises(CheckpointError, match=r"repeats must be None or a dict of a 'state' "
                                              r"\[B, 3\]"):
        train(**run, out=out, resume=True)


def test_step_on_a_collectors_batch_is_update_in_turn_restarting_the_traces_where_done():
    import copy

    policy = _policy(2)
    g_ = torch.Generator().manual_seed(2)
    td = policy(TensorDict({"observation": torch.rand(5, 2, generator=g_)}, [5]))
    done = torch.tensor([False, True, False, False, False]).reshape(5, 1)  # truncated there
    td["next"] = TensorDict({"observation": torch.rand(5, 2, generator=g_),
                             "reward": torch.randn(5, 1, generator=g_), "done": done,
                             "terminated": torch.zeros(5, 1, dtype=torch.bool)}, [5])
    stepped, updated = (NGACLambdaLoss(copy.deepcopy(policy), lmbda=0.9) for _ in range(2))
    out = stepped.step(td, alpha_p=0.01)
    diag = updated.update(updated.transition(td), 0.01, sequential=True, ended=done.reshape(5))
    assert torch.equal(out["td_error"], diag.mean(0)[0])
    for name in ("critic_weights", "advantage_weights", "critic_trace", "advantage_trace"):
        assert torch.equal(getattr(stepped, name), getattr(updated, name)), name
    ignored = NGACLambdaLoss(copy.deepcopy(policy), lmbda=0.9)  # without the flags: other
    ignored.update(ignored.transition(td), 0.01, sequential=True)
    assert not torch.equal(ignored.critic_weights, stepped.critic_weights)
