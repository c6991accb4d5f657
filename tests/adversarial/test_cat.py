"""CAT with the MAS action adversary: the perturbation, its curriculum, and CAT runs through the trainer."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.adversarial import CAT, METHODS, CheckpointEveryIterations, IterationCallback
from sb3_uacer.adversarial.cat import DENSITIES, MASAdversary
from sb3_uacer.envs import ProtagonistView, make_shared_env

HORIZON = 20
TINY = dict(learning_starts=20, batch_size=16)


def task() -> gym.Env:
    return make_shared_env("Pendulum", horizon=HORIZON)


def protagonist(algo: type = UACERSAC, seed: int = 0, env: gym.Env | None = None):
    policy_kwargs = dict(net_arch=[8], n_critics=2) if algo is UACERSAC else dict(net_arch=[8])
    env = env if env is not None else ProtagonistView(task)
    return algo("MlpPolicy", env, seed=seed, policy_kwargs=policy_kwargs, **TINY)


def run(method, algo: type = UACERSAC, n_iterations: int = 3, seed: int = 0, env=None, **kwargs):
    model = protagonist(algo, seed, env)
    trainer = AdversarialTrainer(
        model, None, method=method, n_iterations=n_iterations, episodes_per_agent=1, seed=seed, **kwargs
    )
    trainer.learn()
    return trainer


class ThreeJoints(gym.Env):
    """Only spaces: a 3-d action space for the perturbation's L2 geometry (Pendulum's is 1-d)."""

    observation_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
    action_space = spaces.Box(np.array([-2, 0, -1], np.float32), np.array([2, 1, 1], np.float32))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


@pytest.fixture(scope="module")
def policy():
    return SAC("MlpPolicy", ThreeJoints(), policy_kwargs=dict(net_arch=[8]), seed=0).policy


def batch(n: int = 64, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    observations = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
    actions = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
    actions[:8] = rng.choice([-1.0, 1.0], (8, 3))  # corners of the action box
    return observations, actions


def log_density(policy, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """SB3's own log pi(a | s) of the actor."""
    obs, _ = policy.obs_to_tensor(observations)
    with th.no_grad():
        mean, log_std, kwargs = policy.actor.get_action_dist_params(obs)
        distribution = policy.actor.action_dist.proba_distribution(mean, log_std, **kwargs)
        return distribution.log_prob(th.as_tensor(actions)).numpy()


@pytest.mark.parametrize("density", DENSITIES)
@pytest.mark.parametrize("learning_rate", [3.0, 50.0])
@pytest.mark.parametrize("radius", [0.01, 0.1, 0.5, 2.0, 4.0])
def test_the_perturbation_never_leaves_the_l2_ball_but_may_leave_the_action_bounds(
    policy, radius, learning_rate, density
) -> None:
    """Unclipped, as the reference's (the env clips what it executes): the batch's corners leave [-1, 1]."""
    observations, actions = batch(256, seed=int(radius * 100))
    adversary = MASAdversary(policy, learning_rate, density=density)
    perturbed, steps = adversary.perturb(observations, actions, radius)
    change = np.linalg.norm(perturbed - actions, axis=1)
    assert (change <= radius * (1 + 1e-5) + 1e-6).all()
    assert (np.abs(perturbed) <= 1.0 + radius * (1 + 1e-5)).all()
    if radius >= 0.1:
        assert (np.abs(perturbed) > 1.0).any()
    assert ((steps >= 2) & (steps <= 27)).all()


def gaussian(a, mean, std):
    return np.exp(-((a - mean) ** 2) / (2 * std**2)) / (std * np.sqrt(2 * np.pi))


def hand_mas(mean, std, action, lr, max_steps, tolerance, radius, density="reference"):
    """The reference MAS rules for one row, in float64, with the per-component density ``density``.

    "reference": p_i(a) = N(a; mu_i, s_i), the pre-squash Gaussian at the action; "squashed":
    p_i(a) = N(atanh a; mu_i, s_i) / (1 - a^2 + 1e-6). Two steps, then more while some component moves
    by more than ``tolerance`` (at most ``max_steps``); project the total change onto the L2 ball once.
    """

    def gradient(a):
        if density == "reference":
            return gaussian(a, mean, std) * -(a - mean) / std**2
        a = np.clip(a, -1 + 1e-6, 1 - 1e-6)
        u = np.arctanh(a)
        p = np.exp(-((u - mean) ** 2) / (2 * std**2)) / (std * np.sqrt(2 * np.pi)) / (1 - a**2 + 1e-6)
        d_log = -(u - mean) / std**2 / (1 - a**2) + 2 * a / (1 - a**2 + 1e-6)
        inside = np.abs(np.clip(a, -1, 1)) < 1 - 1e-6
        return p * d_log * inside

    previous = action - lr * gradient(action)
    current = previous - lr * gradient(previous)
    steps, extra = 2, 0
    while np.abs(current - previous).max() > tolerance and extra < max_steps:
        previous, current = current, current - lr * gradient(current)
        steps, extra = steps + 1, extra + 1
    change = current - action
    norm = np.linalg.norm(change)
    if norm > radius:
        change = change / norm * radius
    return action + change, steps


@pytest.mark.parametrize("density", DENSITIES)
def test_the_perturbation_follows_the_reference_rules_on_a_fixed_batch(policy, density: str) -> None:
    """Descend the density (not its log), stop per component, project once at the end."""
    observations, actions = batch(32)
    obs, _ = policy.obs_to_tensor(observations)
    with th.no_grad():
        mean, log_std, _ = policy.actor.get_action_dist_params(obs)
    mean, std = mean.double().numpy(), log_std.exp().double().numpy()
    for lr, max_steps, tolerance, radius in [
        (0.05, 25, 1e-3, 0.3),
        (0.05, 4, 1e-4, 10.0),
        (3.0, 25, 1e-3, 0.2),
        (3.0, 25, 3e-2, 0.5),  # the reference density's tails are flat: a looser tolerance stops some rows
    ]:
        adversary = MASAdversary(policy, lr, max_steps, tolerance, density)
        got, steps = adversary.perturb(observations, actions, radius)
        hand = [
            hand_mas(
                mean[i], std[i], actions[i].astype(np.float64), lr, max_steps, tolerance, radius, density
            )
            for i in range(32)
        ]
        np.testing.assert_allclose(got, np.stack([h[0] for h in hand]), atol=2e-4)
        np.testing.assert_array_equal(steps, [h[1] for h in hand])
    assert len(np.unique(steps)) > 1


def reference_log_density(policy, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """log prod_i N(a_i; mu_i, s_i), the pre-squash Gaussian at the action (the reference's density)."""
    obs, _ = policy.obs_to_tensor(observations)
    with th.no_grad():
        mean, log_std, _ = policy.actor.get_action_dist_params(obs)
    mean, std = mean.double().numpy(), log_std.exp().double().numpy()
    return np.log(gaussian(actions.astype(np.float64), mean, std)).sum(axis=1)


@pytest.mark.parametrize(
    ("density", "measure"), [("squashed", log_density), ("reference", reference_log_density)]
)
def test_the_perturbation_lowers_the_protagonists_density(policy, density: str, measure) -> None:
    observations, _ = batch(128)
    obs, _ = policy.obs_to_tensor(observations)
    with th.no_grad():
        actions = policy.actor(obs).numpy()  # the protagonist's own samples
    perturbed, _ = MASAdversary(policy, density=density).perturb(observations, actions, 0.2)
    lower = measure(policy, observations, perturbed) < measure(policy, observations, actions)
    assert lower.mean() > 0.9


class OneJoint(gym.Env):
    """Only spaces: a 1-d action in [-1, 1], as the dm_control tasks' (the reference's executed action)."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


def fixed_gaussian_model(algo: type, mean: float, std: float, env: gym.Env | None = None):
    """A model whose pre-squash Gaussian is N(mean, std) in every state (the actor's heads set by hand),
    and a few observations."""
    policy_kwargs = dict(net_arch=[8], n_critics=2) if algo is UACERSAC else dict(net_arch=[8])
    model = algo("MlpPolicy", env or OneJoint(), policy_kwargs=policy_kwargs, seed=0, **TINY)
    with th.no_grad():
        for head, value in ((model.actor.mu, mean), (model.actor.log_std, np.log(std))):
            head.weight.zero_()
            head.bias.fill_(value)
    model.observation_space.seed(0)
    observations = np.stack([model.observation_space.sample() for _ in range(5)])
    obs, _ = model.policy.obs_to_tensor(observations)
    with th.no_grad():
        got_mean, got_log_std, _ = model.actor.get_action_dist_params(obs)
    np.testing.assert_allclose(got_mean.numpy(), mean, rtol=1e-6)
    np.testing.assert_allclose(got_log_std.exp().numpy(), std, rtol=1e-6)
    return model, observations


@pytest.mark.parametrize("algo", [SAC, UACERSAC])
def test_the_reference_density_steps_down_the_pre_squash_gaussian_at_the_action(algo: type) -> None:
    """By hand: a' = a - lr dN(a; mu, s)/da = a - lr N(a; mu, s) (-(a - mu) / s^2), twice (each step
    moves less than the tolerance 1, so no more): the default density, as the reference's mas.py."""
    mean, std, lr = 0.5, 0.6, 0.1
    actions = np.array([[-0.9], [-0.2], [0.2], [0.45], [0.8]], np.float32)

    def step(a):
        density = np.exp(-((a - mean) ** 2) / (2 * std**2)) / (std * np.sqrt(2 * np.pi))
        return a - lr * density * (-(a - mean) / std**2)

    first = step(actions.astype(np.float64))
    hand = step(first)
    assert (np.abs(hand) < 1).all() and (np.abs(hand - first) < 1).all()  # no clip, two steps
    model, observations = fixed_gaussian_model(algo, mean, std)
    for adversary in (
        MASAdversary(model.policy, lr, tolerance=1.0),
        MASAdversary(model.policy, lr, tolerance=1.0, density="reference"),
    ):
        got, steps = adversary.perturb(observations, actions, radius=10.0)
        np.testing.assert_allclose(got, hand, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(steps, 2)
    # the first step alone: in 1-d both steps move the same way (away from mu), so the ball of radius
    # |a_1 - a_0| cuts the total change back to the first step
    for row in range(len(actions)):
        radius = float(np.abs(first[row, 0] - actions[row, 0]))
        got, _ = MASAdversary(model.policy, lr, tolerance=1.0).perturb(
            observations[row : row + 1], actions[row : row + 1], radius
        )
        np.testing.assert_allclose(got, first[row : row + 1], rtol=1e-5, atol=1e-6)
    squashed, _ = MASAdversary(model.policy, lr, tolerance=1.0, density="squashed").perturb(
        observations, actions, radius=10.0
    )
    assert np.abs(squashed - hand).max() > 1e-2  # the hand formula tells the two densities apart
    # CAT's default density builds the same adversary on the protagonist (Pendulum: normalised actions)
    model, observations = fixed_gaussian_model(algo, mean, std, env=ProtagonistView(task))
    trainer = AdversarialTrainer(model, None, method=CAT(learning_rate=lr, tolerance=1.0), n_iterations=2)
    trainer.method.setup(trainer)
    got, steps = trainer.method._adversary.perturb(observations, actions, radius=10.0)
    np.testing.assert_allclose(got, hand, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(steps, 2)


def test_the_two_densities_perturb_a_saturated_policy_differently() -> None:
    """|mu| = 3: the sampled actions sit near tanh(3) = 0.995, 4 s below the pre-squash mean, where
    N(a; mu, s) is tiny and flat (each step ~ 6e-3: all 27 steps, ~0.1 in all), while the squashed
    density there is large and steep (the first step spends the whole budget)."""
    mean, std, radius = 3.0, 0.5, 1.0
    model, observations = fixed_gaussian_model(SAC, mean, std)
    actions = np.tanh(mean + std * np.random.default_rng(1).standard_normal((5, 1))).astype(np.float32)
    reference, reference_steps = MASAdversary(model.policy).perturb(observations, actions, radius)
    squashed, _ = MASAdversary(model.policy, density="squashed").perturb(observations, actions, radius)
    hand = [hand_mas(mean, std, a.astype(np.float64), 3.0, 25, 1e-3, radius) for a in actions]
    np.testing.assert_allclose(reference, np.stack([h[0] for h in hand]), atol=1e-5)
    np.testing.assert_array_equal(reference_steps, [h[1] for h in hand])
    assert (reference_steps == 27).all()
    assert (np.abs(reference - actions) < 0.15).all()
    np.testing.assert_allclose(np.abs(squashed - actions), radius, rtol=1e-5)
    hand = [hand_mas(mean, std, a.astype(np.float64), 3.0, 25, 1e-3, radius, "squashed")[0] for a in actions]
    np.testing.assert_allclose(squashed, np.stack(hand), atol=1e-5)


def reference_budgets(budget: float, n_iterations: int) -> list[float]:
    """mas_experiment.py's table, built as it builds it: int(0.2 N) zeros, linspace(0, B*, int(0.6 N)), B*."""
    zeros = [0.0] * int(0.2 * n_iterations)
    ramp = np.linspace(0, budget, int(round(0.8 - 0.2, 2) * n_iterations)).tolist()
    return zeros + ramp + [budget] * int(round(1 - 0.8, 2) * n_iterations)


@pytest.mark.parametrize("n_iterations", [5, 10, 20, 200])
def test_the_radius_follows_the_reference_curriculum_table(n_iterations: int) -> None:
    """Iteration n (1-based) gets entry n - 1: at N = 200 the radius leaves 0 at iteration 42, not 41."""
    table = reference_budgets(0.6, n_iterations)
    assert len(table) == n_iterations
    got = [CAT(radius=0.6).radius_at(n, n_iterations) for n in range(1, n_iterations + 1)]
    assert got == table
    if n_iterations == 10:
        assert got == pytest.approx([0, 0, 0, 0.12, 0.24, 0.36, 0.48, 0.6, 0.6, 0.6], abs=1e-12)
    if n_iterations == 200:
        assert got[40] == 0.0 and got[41] == pytest.approx(0.6 / 119)  # iterations 41 and 42
        assert got[158] < 0.6 and got[159:] == [0.6] * 41  # B* from iteration 160
    # another curriculum: int(0 N) = 0 zeros, linspace(0, 1, 2), then 1
    assert [CAT(radius=1.0, curriculum=(0.0, 0.5)).radius_at(n, 4) for n in range(1, 5)] == [0, 1, 1, 1]


@pytest.mark.parametrize(
    ("task_name", "overrides", "budget"),
    [
        ("Pendulum", {}, 0.5),
        ("CartpoleSwingupSparse", {}, 0.005),
        ("WalkerRun", {}, 1.0),
        ("Pendulum", {"max_force": 0.3}, 0.3),
    ],
)
def test_the_default_budget_is_the_tasks_force_limit(task_name: str, overrides: dict, budget: float) -> None:
    """B* = the task's adversary force limit (reference mas_experiment.py), at n = 0, 2, 5, 8, 10 of 10."""
    model = protagonist(env=ProtagonistView(task_name, **overrides))
    trainer = AdversarialTrainer(model, None, method="cat", n_iterations=10)
    trainer.method.setup(trainer)
    hand = [0.0, 0.0, 0.4 * budget, budget, budget]  # the table: 0, 0, 0, 0.2 B*, ..., B*, B*, B*
    assert [trainer.method.radius_at(n, 10) for n in (0, 2, 5, 8, 10)] == pytest.approx(hand, abs=1e-12)
    explicit = AdversarialTrainer(model, None, method="cat", method_kwargs=dict(radius=0.25), n_iterations=10)
    explicit.method.setup(explicit)
    assert explicit.method.radius_at(10, 10) == 0.25


class RecordRadius(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.radii: list[float] = []

    def _on_training_start(self) -> None:
        self.radii.append(self.training_env.radius)

    def _on_step(self) -> bool:
        return True


class PlainEnvBetweenPhases(IterationCallback):
    def __init__(self) -> None:
        self.checked = 0

    def on_iteration_end(self, trainer: AdversarialTrainer, iteration: int) -> bool:
        assert type(trainer.protagonist.get_env()) is DummyVecEnv  # evaluation sees the protagonist alone
        self.checked += 1
        return True


def test_each_protagonist_phase_runs_at_its_iterations_radius_and_only_the_phases_are_perturbed() -> None:
    record, check = RecordRadius(), PlainEnvBetweenPhases()
    run(CAT(radius=0.3), n_iterations=5, protagonist_callback=record, callbacks=[check])
    assert record.radii == pytest.approx([0.0, 0.0, 0.15, 0.3, 0.3])  # 1 zero, linspace(0, 0.3, 3), 0.3
    assert check.checked == 5


def buffer_and_parameters(model) -> list[np.ndarray]:
    buffer, n = model.replay_buffer, model.replay_buffer.size()
    stored = [buffer.observations, buffer.next_observations, buffer.actions, buffer.rewards, buffer.dones]
    return [array[:n] for array in stored] + [p.detach().numpy() for p in model.policy.state_dict().values()]


@pytest.mark.parametrize("algo", [SAC, UACERSAC])
def test_with_radius_zero_a_cat_run_is_a_plain_sac_run_bit_for_bit(algo: type) -> None:
    cat, sac = run(CAT(radius=0.0), algo, seed=4), run("sac", algo, seed=4)
    assert cat.protagonist.num_timesteps == sac.protagonist.num_timesteps == 3 * HORIZON
    for a, b in zip(
        buffer_and_parameters(cat.protagonist), buffer_and_parameters(sac.protagonist), strict=True
    ):
        np.testing.assert_array_equal(a, b)


class RecordActions(gym.Wrapper):
    """The actions the env actually receives."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.actions: list[np.ndarray] = []

    def step(self, action):
        self.actions.append(np.array(action, dtype=np.float32))
        return self.env.step(action)


@pytest.mark.parametrize("algo", [SAC, UACERSAC])
def test_the_buffer_holds_the_perturbed_action_and_the_env_executes_it_clipped(algo: type) -> None:
    """As the reference (its replay memory stores the unclipped sum; its simulator clamps the control)."""
    radius = 0.5
    cat_env, sac_env = RecordActions(ProtagonistView(task)), RecordActions(ProtagonistView(task))
    cat = run(CAT(radius=radius, curriculum=(0.0, 0.0)), algo, n_iterations=2, env=cat_env).protagonist
    run("sac", algo, n_iterations=2, env=sac_env)
    executed = np.stack(cat_env.actions)
    stored = cat.replay_buffer.actions[: len(executed), 0]
    assert len(executed) == cat.replay_buffer.size() == 2 * HORIZON
    np.testing.assert_allclose(np.clip(stored, -1, 1), executed / 2, atol=1e-6)  # [-2, 2]
    assert (np.abs(stored) > 1 + 1e-3).any() and (np.abs(executed) <= 2).all()
    # warm-up actions are drawn from the action space alone, the same in both runs: CAT perturbed them
    sampled = np.stack(sac_env.actions)[:20] / 2
    change = np.abs(stored[:20] - sampled)
    assert ((change > 0) & (change <= radius + 1e-6)).all()
    # ... on the observations they were taken in (the warm-up protagonist is the untrained one)
    observations = cat.replay_buffer.observations[:20, 0]
    redone, _ = MASAdversary(protagonist(algo).policy).perturb(observations, sampled, radius)
    np.testing.assert_allclose(stored[:20], redone, atol=1e-5)
    # clip_stored_actions=True stores what was executed (this package's rule before 2026-12-24)
    clipped_env = RecordActions(ProtagonistView(task))
    clipped = run(
        CAT(radius=radius, curriculum=(0.0, 0.0), clip_stored_actions=True),
        algo,
        n_iterations=2,
        env=clipped_env,
    ).protagonist
    np.testing.assert_allclose(
        clipped.replay_buffer.actions[: 2 * HORIZON, 0], np.stack(clipped_env.actions) / 2, atol=1e-6
    )
    np.testing.assert_array_equal(np.stack(clipped_env.actions)[:20], executed[:20])
    env = cat.get_env()  # after training the protagonist acts alone
    env.reset()
    env.step(np.array([[1.5]], dtype=np.float32))
    assert type(env) is DummyVecEnv and cat_env.actions[-1][0] == 1.5


def test_the_density_is_part_of_the_method_state_and_reaches_the_adversary() -> None:
    assert CAT().density == "reference" and CAT().state_dict()["density"] == "reference"
    state = CAT(density="squashed").state_dict()
    assert state["density"] == "squashed"
    restored = CAT()
    restored.load_state_dict(state)
    assert restored.density == "squashed" and restored.state_dict() == state
    older = {key: value for key, value in state.items() if key != "density"}  # before the option
    restored = CAT()
    restored.load_state_dict(older)
    assert restored.density == "squashed"  # what those runs descended
    assert (
        state["clip_stored_actions"] is False
        and CAT(clip_stored_actions=True).state_dict()["clip_stored_actions"]
    )
    older = {key: value for key, value in state.items() if key != "clip_stored_actions"}
    restored = CAT()
    restored.load_state_dict(older)
    assert restored.clip_stored_actions is True  # what those runs stored
    for density in DENSITIES:
        trainer = AdversarialTrainer(
            protagonist(), None, method="cat", method_kwargs=dict(density=density), n_iterations=2
        )
        trainer.method.setup(trainer)
        assert trainer.method._adversary.density == density


@pytest.mark.parametrize("name", ["cat", "cat_uacer"])
def test_the_shipped_configs_descend_the_reference_density_and_store_unclipped_actions(name: str) -> None:
    from sb3_uacer import experiment

    for task in ("WalkerRun", "Pendulum"):
        config = experiment.load_config(f"zoo_configs/adversarial/{name}.yml", task)
        assert config["method_kwargs"]["density"] == "reference"
        assert config["method_kwargs"]["clip_stored_actions"] is False
        method = CAT(**config["method_kwargs"])
        assert method.density == "reference" and method.clip_stored_actions is False


def test_a_cat_run_resumes_exactly(tmp_path: Path) -> None:
    settings = dict(
        radius=0.5, learning_rate=2.0, max_steps=10, tolerance=1e-2, curriculum=(0.1, 0.9), density="squashed"
    )
    straight = run(CAT(**settings), n_iterations=4, seed=3)

    class StopAfterTwo(IterationCallback):
        def on_iteration_end(self, trainer, iteration):
            return iteration < 2

    first = run(
        CAT(**settings),
        n_iterations=4,
        seed=3,
        callbacks=[CheckpointEveryIterations(str(tmp_path)), StopAfterTwo()],
    )
    assert first.iteration == 2
    resumed = AdversarialTrainer.load(tmp_path, env=task)
    assert isinstance(resumed.method, CAT) and resumed.method.state_dict() == CAT(**settings).state_dict()
    resumed.learn()
    assert resumed.iteration == 4
    for a, b in zip(
        buffer_and_parameters(straight.protagonist), buffer_and_parameters(resumed.protagonist), strict=True
    ):
        np.testing.assert_array_equal(a, b)


def test_cat_is_registered_and_bad_arguments_are_reported() -> None:
    assert METHODS["cat"] is CAT and not CAT.needs_adversary
    model = protagonist()
    with pytest.raises(ValueError, match="method 'cat' trains no adversary: pass adversary=None"):
        AdversarialTrainer(model, protagonist(), method="cat")
    with pytest.raises(
        ValueError, match=r"radius must be None \(the task's max_force\) or a finite number >= 0, got -1"
    ):
        AdversarialTrainer(model, None, method="cat", method_kwargs=dict(radius=-1))
    bad = [
        (dict(radius="big"), r"radius must be .* got 'big'"),
        (dict(learning_rate=0), "learning_rate must be a finite number > 0, got 0"),
        (dict(learning_rate=-3.0), "learning_rate must be a finite number > 0, got -3.0"),
        (dict(max_steps=0), "max_steps must be an integer >= 1, got 0"),
        (dict(max_steps=2.5), "max_steps must be an integer >= 1, got 2.5"),
        (dict(tolerance=-1e-3), "tolerance must be a finite number >= 0, got -0.001"),
        (dict(curriculum=(0.8, 0.2)), r"0 <= start <= end <= 1, got \(0.8, 0.2\)"),
        (dict(curriculum=0.5), r"curriculum must be \(start, end\), got 0.5"),
        (dict(density="tanh"), "density must be one of 'reference', 'squashed', got 'tanh'"),
        (dict(density=None), "density must be one of 'reference', 'squashed', got None"),
        (dict(clip_stored_actions="no"), "clip_stored_actions must be True or False, got 'no'"),
    ]
    for kwargs, message in bad:
        with pytest.raises(ValueError, match=message):
            CAT(**kwargs)
    with pytest.raises(ValueError, match="density must be one of 'reference', 'squashed', got 'Reference'"):
        AdversarialTrainer(model, None, method="cat", method_kwargs=dict(density="Reference"))
    with pytest.raises(ValueError, match="density must be one of 'reference', 'squashed', got 'gaussian'"):
        MASAdversary(model.policy, density="gaussian")
    td3 = TD3("MlpPolicy", ProtagonistView(task), policy_kwargs=dict(net_arch=[8]), **TINY)
    with pytest.raises(ValueError, match=r"needs the protagonist's policy density: .* got TD3"):
        AdversarialTrainer(td3, None, method="cat", n_iterations=1).learn()
