"""Physics perturbation and the robustness grids."""

import time

import mujoco
import numpy as np
import pytest

from sb3_uacer.envs import (
    ROBUSTNESS_GRIDS,
    TASKS,
    ProtagonistView,
    make_shared_env,
    perturb,
    robustness_grid,
)


def _walker():
    env = make_shared_env("WalkerRun")
    env.reset(seed=0)
    return env, env.model


def test_perturb_sets_exactly_the_named_values_and_restores_the_model_bit_for_bit(model_snapshot):
    env, model = _walker()
    nominal = model_snapshot(model)
    torso, floor = model.body("torso").id, model.geom("floor").id
    masses, frictions = model.body_mass.copy(), model.geom_friction.copy()
    with perturb(env, {"mass:torso": 5.0, "friction": 0.1, "friction:floor": 0.25}):
        expected_masses = masses.copy()
        expected_masses[torso] = 5.0
        np.testing.assert_array_equal(model.body_mass, expected_masses)
        expected_frictions = frictions.copy()
        expected_frictions[:, 0] = 0.1
        expected_frictions[floor, 0] = 0.25  # applied after "friction", so it wins for the floor
        np.testing.assert_array_equal(model.geom_friction, expected_frictions)
        # Derived constants follow: the subtree masses that velocity sensors and rewards use.
        assert model.body_subtreemass[torso] == pytest.approx(masses[1:].sum() - masses[torso] + 5.0)
    assert model_snapshot(model) == nominal


def _torso_speed(env, mass: float, protocol: str) -> tuple[float, float]:
    """The walker's measured speed (``torso_subtreelinvel`` x) in one fixed moving state with the torso
    mass set under ``protocol``, and the subtree mass the sensor divided by."""
    model, data = env.model, env.data
    sensor = model.sensor("torso_subtreelinvel")
    with perturb(env, {"mass:torso": mass}, protocol=protocol):
        data.qpos[:] = model.qpos0
        data.qvel[:] = np.linspace(-1.0, 1.5, model.nv)
        mujoco.mj_forward(model, data)
        return float(data.sensordata[sensor.adr[0]]), float(model.body_subtreemass[model.body("torso").id])


@pytest.mark.parametrize("mass", [5.0, 15.0])
def test_the_reference_protocol_leaves_subtree_masses_stale_and_scales_the_measured_speed(
    model_snapshot, mass
):
    """As the papers' code: body_mass written alone; the speed sensor divides the momentum by the old mass."""
    env, model = _walker()
    nominal = model_snapshot(model)
    torso = model.body("torso").id
    nominal_subtree = model.body_subtreemass.copy()
    with perturb(env, {"mass:torso": mass}, protocol="reference"):
        assert model.body_mass[torso] == mass
        np.testing.assert_array_equal(model.body_subtreemass, nominal_subtree)
    assert model_snapshot(model) == nominal
    physical_speed, true_mass = _torso_speed(env, mass, "physical")
    reference_speed, stale_mass = _torso_speed(env, mass, "reference")
    assert stale_mass == nominal_subtree[torso] and true_mass == pytest.approx(
        nominal_subtree[torso] - model.body_mass[torso] + mass
    )
    # same momentum, divided by the stale (reference) or the true (physical) subtree mass
    assert reference_speed == pytest.approx(physical_speed * true_mass / stale_mass, rel=1e-9)
    assert abs(reference_speed - physical_speed) > 1e-3
    assert model_snapshot(model) == nominal  # both protocols restore the nominal model exactly


def test_an_unknown_protocol_is_an_error_that_changes_nothing(model_snapshot):
    env, model = _walker()
    nominal = model_snapshot(model)
    message = r"protocol must be one of \('physical', 'reference'\), got 'paper'"
    with pytest.raises(ValueError, match=message), perturb(env, {"mass:torso": 5.0}, protocol="paper"):
        pass
    assert model_snapshot(model) == nominal


def test_the_model_is_restored_when_the_evaluation_inside_raises(model_snapshot):
    env, model = _walker()
    nominal = model_snapshot(model)
    with (
        pytest.raises(RuntimeError, match="evaluation failed"),
        perturb(env, {"mass:torso": 15.0, "friction": 1.3}),
    ):
        env.step(np.zeros(6), np.zeros(4))
        raise RuntimeError("evaluation failed")
    assert model_snapshot(model) == nominal


def test_a_perturbation_changes_the_dynamics_and_restoring_gives_the_nominal_trajectory(random_actions):
    env, fresh = make_shared_env("CheetahRun"), make_shared_env("CheetahRun")
    actions = random_actions(env.protagonist_action_space, 20)

    def rollout(target) -> np.ndarray:
        observations = [target.reset(seed=3)[0]]
        observations += [target.step(action, np.zeros(6))[0] for action in actions]
        return np.stack(observations)

    with perturb(env, {"mass:torso": 3.0, "friction": 0.1}):
        perturbed = rollout(env)
    nominal = rollout(fresh)
    assert not np.allclose(perturbed[1:], nominal[1:], atol=1e-3)
    np.testing.assert_array_equal(rollout(env), nominal)


def test_relative_values_scale_the_current_ones():
    env, model = _walker()
    masses, frictions = model.body_mass.copy(), model.geom_friction.copy()
    with perturb(env, {"mass": 2.0, "friction:floor": 0.5}, relative=True):
        np.testing.assert_array_equal(model.body_mass, np.r_[0.0, 2.0 * masses[1:]])  # the world body stays 0
        floor = model.geom("floor").id
        assert model.geom_friction[floor, 0] == 0.5 * frictions[floor, 0]
        np.testing.assert_array_equal(
            np.delete(model.geom_friction, floor, axis=0), np.delete(frictions, floor, 0)
        )


def test_any_model_field_by_element_name():
    env, model = _walker()
    foot = model.geom("right_foot").id
    with perturb(env, {"geom_friction:right_foot": 0.3, "body_inertia:torso": [1.0, 2.0, 3.0]}):
        np.testing.assert_array_equal(model.geom_friction[foot], [0.3, 0.3, 0.3])
        np.testing.assert_array_equal(model.body_inertia[model.body("torso").id], [1.0, 2.0, 3.0])
    assert env.physics_parameter("jnt_range:right_knee").get().shape == (2,)


def test_views_and_the_gymnasium_mujoco_tasks_are_perturbed_too(model_snapshot):
    view = ProtagonistView("Hopper")
    model = view.shared_env.model
    nominal = model_snapshot(model)
    with perturb(view, {"mass:torso": 9.0}):
        assert model.body_mass[model.body("torso").id] == 9.0
    assert model_snapshot(model) == nominal


def test_pendulum_mass_and_length_enter_the_dynamics_as_written():
    """Both torques (protagonist u = 1.5, adversary d = 0.8 x max force 0.5) act through 3 / (m l^2)."""
    view = ProtagonistView("Pendulum", opponent=lambda observation: np.array([0.8], dtype=np.float32))
    cos, sin, thdot = view.reset(seed=1)[0].astype(np.float64)
    th = np.arctan2(sin, cos)
    with perturb(view, {"mass": 2.0, "length": 0.5, "gravity": 9.0}):
        observation, reward, *_ = view.step(np.array([1.5], dtype=np.float32))
    torque = 1.5 + 0.8 * 0.5
    new_thdot = thdot + (3 * 9.0 / (2 * 0.5) * np.sin(th) + 3.0 / (2.0 * 0.5**2) * torque) * 0.05
    np.testing.assert_allclose(observation[2], new_thdot, rtol=1e-5)
    new_th = th + new_thdot * 0.05
    np.testing.assert_allclose(observation[:2], [np.cos(new_th), np.sin(new_th)], rtol=1e-5, atol=1e-6)
    angle = (th + np.pi) % (2 * np.pi) - np.pi
    assert reward == pytest.approx(-(angle**2 + 0.1 * thdot**2 + 0.001 * 1.5**2), rel=1e-5)  # u's cost only
    assert view.shared_env.physics_parameter("mass").get() == 1.0  # restored


@pytest.mark.parametrize(
    ("values", "relative", "message"),
    [
        ({"mass:torso": 0.0}, False, r"physics parameter 'mass:torso' must be > 0, got 0.0"),
        ({"mass:torso": -1.0}, False, r"'mass:torso' must be > 0, got -1.0"),
        ({"mass": 0.0}, True, r"physics parameter 'mass' must be > 0, got \[0. 0. 0. 0. 0. 0. 0.\]"),
        ({"friction": -0.1}, False, r"physics parameter 'friction' must be >= 0, got \[-0.1"),
        ({"body_inertia:torso": 0.0}, False, r"'body_inertia:torso' must be > 0"),
        (
            {"friction:floor": float("nan")},
            False,
            r"physics parameter 'friction:floor' must be finite, got nan",
        ),
        (
            {"mass:torsoo": 5.0},
            False,
            r"WalkerRun: unknown body 'torsoo'; the body names are \['world', 'torso'",
        ),
        (
            {"friction:ground": 0.5},
            False,
            r"WalkerRun: unknown geom 'ground'; the geom names are \['floor', ",
        ),
        (
            {"damping": 0.5},
            False,
            r"WalkerRun: unknown physics parameter 'damping'; use 'mass' or 'mass:<body>'",
        ),
        ({"body_nonsense:torso": 0.5}, False, r"unknown physics parameter 'body_nonsense:torso'"),
        ({"friction": 0.5, "mass:torso": -2.0}, False, r"'mass:torso' must be > 0, got -2.0"),
        (
            {"body_inertia:torso": [1.0, 2.0]},
            False,
            r"'body_inertia:torso' takes a number or an array of shape \(3,\)",
        ),
        (
            {"mass:torso": "heavy"},
            False,
            r"'mass:torso' takes a number or an array of shape \(\), got 'heavy'",
        ),
    ],
)
def test_bad_perturbations_are_clear_errors_and_change_nothing(values, relative, message, model_snapshot):
    env, model = _walker()
    nominal = model_snapshot(model)
    with pytest.raises(ValueError, match=message), perturb(env, values, relative=relative):
        pytest.fail("the block must not run")
    assert model_snapshot(model) == nominal


@pytest.mark.parametrize(
    ("name", "message"),
    [
        (
            "mass:bob",
            r"Pendulum: unknown physics parameter 'mass:bob'; use one of \['mass', 'length', 'gravity'\]",
        ),
        ("length", r"physics parameter 'length' must be > 0, got 0.0"),
    ],
)
def test_bad_pendulum_perturbations_are_clear_errors(name, message):
    env = make_shared_env("Pendulum")
    with pytest.raises(ValueError, match=message), perturb(env, {name: 0.0}):
        pytest.fail("the block must not run")
    assert [float(env.physics_parameter(p).get()) for p in ("mass", "length", "gravity")] == [1.0, 1.0, 10.0]


def test_perturbing_something_that_is_not_a_shared_env_is_an_error():
    import gymnasium as gym

    with pytest.raises(TypeError, match=r"expected a shared env or a view of one, got PendulumEnv"):
        perturb(gym.make("Pendulum-v1"), {"mass": 2.0}).__enter__()


@pytest.mark.parametrize(
    ("task", "rows", "row_range", "columns", "column_range"),
    [
        ("CartpoleSwingupSparse", "mass:pole_1", (0.05, 0.15), "mass:cart", (0.5, 1.5)),
        ("WalkerRun", "mass:torso", (5.0, 15.0), "friction", (0.1, 1.3)),
        ("HopperHop", "mass:torso", (1.0, 9.0), "friction", (0.1, 1.9)),
        ("CheetahRun", "mass:torso", (3.0, 9.0), "friction", (0.1, 1.9)),
        ("Pendulum", "mass", (0.5, 1.5), "length", (0.5, 1.5)),
        ("InvertedPendulum", "mass:pole", (2.5, 7.5), "mass:cart", (5.25, 15.75)),
        ("HalfCheetah", "mass:torso", (3.1, 9.4), "friction", (0.1, 0.7)),
        ("Hopper", "mass:torso", (1.8, 5.5), "friction", (0.1, 1.7)),
        ("Walker2d", "mass:torso", (1.8, 5.5), "friction", (0.1, 1.7)),
    ],
)
def test_robustness_grids_follow_the_protocol_and_apply_to_their_task(
    task, rows, row_range, columns, column_range
):
    grid = robustness_grid(task)
    assert (grid.rows, grid.columns, grid.shape) == (rows, columns, (11, 11))
    np.testing.assert_array_equal(grid.row_values, np.linspace(*row_range, 11))
    np.testing.assert_array_equal(grid.column_values, np.linspace(*column_range, 11))
    points = list(grid.points())
    assert len(points) == 121
    assert points[12] == ((1, 1), {rows: grid.row_values[1], columns: grid.column_values[1]})
    env = make_shared_env(task)
    nominal = env.physics_parameter(rows).get()
    assert grid.row_values[0] < nominal < grid.row_values[-1]  # the nominal model lies inside the grid
    with perturb(env, points[-1][1]):
        assert env.physics_parameter(rows).get() == row_range[1]
        np.testing.assert_array_equal(env.physics_parameter(columns).get(), column_range[1])


def test_a_121_point_sweep_reuses_one_env_cheaply(model_snapshot):
    env, model = _walker()
    nominal = model_snapshot(model)
    start = time.perf_counter()
    for _, values in robustness_grid("WalkerRun").points():
        with perturb(env, values):
            pass
    assert (
        time.perf_counter() - start < 2.0
    )  # ~0.1 ms per point (mj_setConst 3-9 us) against ~0.08 s per new env: benchmarks/sweep_throughput.md
    assert model_snapshot(model) == nominal


def test_unknown_grid_names_the_known_ones():
    with pytest.raises(
        ValueError,
        match=r"No robustness grid for task 'Ant'; grids exist for \[.*\]; for another task pass "
        r"grid=RobustnessGrid\(rows, row_values, columns, column_values\)",
    ):
        robustness_grid("Ant")
    assert set(ROBUSTNESS_GRIDS) == set(TASKS)  # every task is evaluated


def test_a_task_without_physical_quantities_says_what_to_implement():
    from gymnasium import spaces

    from sb3_uacer.envs import AdversarialEnv

    class PointMass(AdversarialEnv):  # a home-made task that defines only the dynamics' hooks
        pass

    box = spaces.Box(-1.0, 1.0, (1,), np.float32)
    env = PointMass("PointMass", box, box, adversary_dim=1, max_force=1.0, horizon=10)
    with pytest.raises(
        NotImplementedError,
        match=r"^PointMass \(PointMass\) defines no physical quantities to perturb: a subclass implements "
        r"physics_parameter\(name\)",
    ):
        env.physics_parameter("mass:point")


def test_mj_set_const_never_touches_the_running_simulation():
    env, _ = _walker()
    data = env.data
    env.step(np.full(6, 0.3), np.zeros(4))
    state = {name: getattr(data, name).copy() for name in ("qpos", "qvel", "qacc", "qacc_warmstart", "xpos")}
    time_before = data.time
    with perturb(env, {"mass:torso": 7.0}):
        for name, value in state.items():
            np.testing.assert_array_equal(getattr(data, name), value)
        assert data.time == time_before
