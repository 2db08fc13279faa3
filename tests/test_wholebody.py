import math

import mujoco
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from wastesort.motion import wholebody as wb
from wastesort.stations.floor import FloorStation
from wastesort.world.layouts import FloorLayout

PANDA_TAU = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # N·m, Franka datasheet

seeds = st.integers(0, 2**32 - 1)
weights10 = st.lists(st.floats(0.2, 5.0), min_size=10, max_size=10)


def _problem(seed: int, block: bool = False):
    """Random full-rank J (6×10) and SPD M; with `block`, M = blockdiag(base 3×3, arm 7×7)."""
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(6, 10))
    A = rng.normal(size=(10, 10))
    M = A @ A.T + 0.5 * np.eye(10)
    if block:
        M[:3, 3:] = 0.0
        M[3:, :3] = 0.0
    assume(np.linalg.cond(J) < 1e3)
    return J, M, rng.normal(size=6)


@settings(max_examples=60, deadline=None)
@given(seeds, weights10)
def test_weighted_pinv_is_a_right_inverse(seed, w):
    J, M, _ = _problem(seed)
    A = np.linalg.solve(M * np.asarray(w), J.T)
    assume(np.linalg.cond(J @ A) < 1e6)  # W⁻¹M⁻¹ is not symmetric for general W and M
    assert np.allclose(J @ wb.weighted_pinv(J, M, w), np.eye(6), atol=1e-8)
    assert np.allclose(J @ wb.weighted_pinv(J, M, np.diag(w)), np.eye(6), atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(seeds, st.floats(0.1, 10.0))
def test_unit_weights_give_the_dynamically_consistent_inverse(seed, scale):
    J, M, _ = _problem(seed)
    Minv_Jt = np.linalg.solve(M, J.T)
    J_dc = Minv_Jt @ np.linalg.inv(J @ Minv_Jt)
    assert np.allclose(wb.weighted_pinv(J, M, np.ones(10)), J_dc, atol=1e-8)
    assert np.allclose(wb.weighted_pinv(J, M, np.full(10, scale)), J_dc, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(seeds, st.floats(0.2, 5.0), st.floats(0.2, 5.0))
def test_nullspace_projector_annihilates_and_is_idempotent(seed, w_base, w_arm):
    J, M, _ = _problem(seed, block=True)
    N = wb.nullspace_projector(J, M, np.r_[np.full(3, w_base), np.full(7, w_arm)])
    assert np.allclose(J @ N, 0.0, atol=1e-8)
    assert np.allclose(N @ N, N, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(seeds, st.floats(0.2, 5.0), st.floats(0.2, 5.0))
def test_weighted_pinv_minimises_weighted_kinetic_energy(seed, w_base, w_arm):
    J, M, xd = _problem(seed, block=True)
    W = np.r_[np.full(3, w_base), np.full(7, w_arm)]
    qd = wb.weighted_pinv(J, M, W) @ xd
    WM = W[:, None] * M  # symmetric: block-constant W commutes with block-diagonal M
    z = np.random.default_rng(seed + 1).normal(size=10)
    other = qd + wb.nullspace_projector(J, M, W) @ z  # another solution of J q̇ = ẋ
    assert np.allclose(J @ other, xd, atol=1e-8)
    assert qd @ WM @ qd <= other @ WM @ other + 1e-9


@settings(max_examples=60, deadline=None)
@given(seeds, weights10, st.integers(0, 9), st.floats(1.1, 20.0))
def test_larger_weight_moves_that_joint_less(seed, w, i, factor):
    J, _, xd = _problem(seed)
    M = np.diag(np.random.default_rng(seed).uniform(0.5, 5.0, 10))
    w = np.asarray(w)
    heavier = w.copy()
    heavier[i] *= factor
    before = wb.weighted_pinv(J, M, w) @ xd
    after = wb.weighted_pinv(J, M, heavier) @ xd
    assert abs(after[i]) <= abs(before[i]) + 1e-9


@settings(max_examples=60, deadline=None)
@given(seeds, st.floats(0.2, 5.0), st.floats(1.1, 20.0))
def test_heavier_arm_weight_shifts_motion_to_the_base(seed, w_arm, factor):
    J, M, xd = _problem(seed, block=True)

    def energies(wa):
        qd = wb.weighted_pinv(J, M, np.r_[np.ones(3), np.full(7, wa)]) @ xd
        return qd[:3] @ M[:3, :3] @ qd[:3], qd[3:] @ M[3:, 3:] @ qd[3:]

    (base0, arm0), (base1, arm1) = energies(w_arm), energies(w_arm * factor)
    assert arm1 <= arm0 + 1e-9
    assert base1 >= base0 - 1e-9


def test_bad_shapes_and_values_name_the_argument():
    J, M = np.ones((6, 10)), np.eye(10)
    with pytest.raises(ValueError, match="^M:"):
        wb.weighted_pinv(J, np.eye(9), np.ones(10))
    with pytest.raises(ValueError, match="^W:"):
        wb.weighted_pinv(J, M, np.ones(9))
    with pytest.raises(ValueError, match="^W:"):
        wb.weighted_pinv(J, M, np.r_[np.ones(9), -1.0])
    with pytest.raises(ValueError, match="^W:"):
        wb.weighted_pinv(J, M, np.ones((10, 10)))
    with pytest.raises(ValueError, match="^J:"):
        wb.weighted_pinv(np.ones((10, 6)), np.eye(6), np.ones(6))
    with pytest.raises(ValueError, match="^w_arm:"):
        wb.Phase("bad", 1.0, 0.0, 500.0, 50.0)
    with pytest.raises(ValueError, match="^D_adm:"):
        wb.Admittance(D_adm=(1.0, 1.0))


# ---- in the floor station (MuJoCo) ----------------------------------------------------------


def _floor_station() -> FloorStation:
    s = FloorStation.build(FloorLayout(items=1, randomize=False), seed=0)
    m, d = s.scene.model, s.scene.data
    s.scene.set_item_pose(0, (-3.0, 3.0, 0.1))  # park the one item far behind the robot
    mujoco.mj_forward(m, d)
    return s


@pytest.fixture
def station() -> FloorStation:
    return _floor_station()


def _floor_target(ctl, data) -> np.ndarray:
    """1.5 m ahead of the tool, 5 cm above the floor, gripper pointing down."""
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X[:3, 3] = ctl.X_WG(data)[:3, 3] + (1.5, 0.0, 0.0)
    X[2, 3] = 0.05
    return X


def test_the_floor_stations_panda_takes_torques_up_to_its_datasheet_limits(station):
    ctl = wb.WholeBodyController(station.scene.model, station.arm)
    assert ctl.not_torque == ""  # direct torque motors: apply() sends the law's torques as they are
    assert np.array_equal(ctl.tau_max, PANDA_TAU)


def test_base_priority_moves_the_base_more_than_arm_priority(station):
    shares, errors = {}, {}
    for phase in (wb.BASE_PRIORITY, wb.ARM_PRIORITY):
        s = station if phase is wb.BASE_PRIORITY else _floor_station()
        ctl = wb.WholeBodyController(s.scene.model, s.arm)
        X = _floor_target(ctl, s.scene.data)
        shares[phase.name] = wb.reach_shares(s, X, phase, seconds=8.0)
        errors[phase.name] = np.linalg.norm(ctl.X_WG(s.scene.data)[:3, 3] - X[:3, 3])
    print("base/arm shares:", shares, "final TCP errors (m):", errors)
    base_first, arm_first = shares["base_priority"][0], shares["arm_priority"][0]
    assert base_first > 0.5
    assert base_first > arm_first
    assert all(math.isclose(sum(v), 1.0) for v in shares.values())
    assert max(errors.values()) < 0.01  # both phases actually reach the floor target


def test_switching_phase_changes_weights_and_command_at_once(station):
    m, d = station.scene.model, station.scene.data
    ctl = wb.WholeBodyController(m, station.arm, phase=wb.BASE_PRIORITY)
    X = ctl.X_WG(d)
    X[:3, 3] += (0.05, 0.0, -0.05)  # near enough that no torque saturates
    assert np.array_equal(ctl.weights, np.r_[np.full(3, 1.0), np.full(7, 3.0)])
    before = ctl.update(d, X)
    ctl.phase = wb.ARM_PRIORITY
    ctl.v_base[:] = 0.0
    assert np.array_equal(ctl.weights, np.r_[np.full(3, 5.0), np.full(7, 1.0)])
    switched = ctl.update(d, X)
    reference = wb.WholeBodyController(m, station.arm, phase=wb.ARM_PRIORITY).update(d, X)
    assert np.allclose(switched.arm_torque, reference.arm_torque)
    assert np.allclose(switched.base_velocity, reference.base_velocity)
    assert not np.allclose(switched.arm_torque, before.arm_torque)
    assert not np.allclose(switched.base_velocity, before.base_velocity)
    with pytest.raises(ValueError, match="^phase:"):
        ctl.phase = "arm_priority"


def test_nan_target_holds_still_and_says_why(station):
    m, d = station.scene.model, station.scene.data
    ctl = wb.WholeBodyController(m, station.arm)
    ctl.v_base[:] = 0.3  # the base was moving
    X = np.full((4, 4), np.nan)
    cmd = ctl.update(d, X)
    assert "not finite" in cmd.reason
    assert np.array_equal(cmd.base_velocity, np.zeros(3))
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)  # at rest qfrc_bias is gravity alone
    assert np.allclose(cmd.arm_torque, d.qfrc_bias[ctl.dofs[3:]], atol=1e-6)
    ok = ctl.update(d, ctl.X_WG(d))
    assert ok.reason == "" and ok.ee_error < 1e-9


def test_wrong_shapes_raise_naming_the_argument(station):
    d = station.scene.data
    ctl = wb.WholeBodyController(station.scene.model, station.arm)
    with pytest.raises(ValueError, match="^X_WG_target:"):
        ctl.update(d, np.eye(3))
    with pytest.raises(ValueError, match="^V_target:"):
        ctl.update(d, np.eye(4), V_target=np.zeros(3))
    with pytest.raises(ValueError, match="^dt:"):
        ctl.update(d, np.eye(4), dt=0.0)
    with pytest.raises(ValueError, match="^X_WG_target:"):
        wb.reach_shares(station, np.eye(3), wb.BASE_PRIORITY, 0.1)


def test_apply_refuses_position_servos(station):
    m = station.scene.model
    a = m.actuator(station.arm.actuators[0]).id
    m.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_AFFINE
    ctl = wb.WholeBodyController(m, station.arm)
    cmd = ctl.update(station.scene.data, ctl.X_WG(station.scene.data))
    with pytest.raises(ValueError, match="^arm: actuator 'panda/actuator1'"):
        ctl.apply(station.scene.data, cmd)


def test_median_update_ms_times_one_update_in_milliseconds(station):
    ms = wb.median_update_ms(station, n=50)
    print(f"median update: {ms:.3f} ms")
    # One update (Jacobians, the mass matrix, the weighted solves) takes about a tenth of a
    # millisecond (wbc_update_ms_median in docs/BENCHMARKS.md): far from the microsecond of an
    # empty loop, and from a figure in seconds or in microseconds. The upper bound leaves room
    # for a loaded CI machine; the speed itself is a benchmark, not a test.
    assert 0.01 < ms < 20.0
