import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from wastesort.errors import WastesortError
from wastesort.motion.cartesian import plan_toss_line
from wastesort.motion.trajectory import ramp_distance
from wastesort.toss.ballistics import (
    ReleaseNoise,
    hit_probability,
    landing,
    release_speed,
    release_velocity,
)
from wastesort.toss.release import (
    BinTarget,
    TossLimits,
    best_toss,
    line_length,
    plan_release,
)
from wastesort.toss.residual import TossResidual, fit_residual, flight_ratio, load_residual

TARGET = BinTarget(np.array([0.0, -0.85, 0.35]), np.pi / 2, (0.15, 0.2))


def test_inverse_ballistics_lands_on_the_target():
    rng = np.random.default_rng(0)
    for _ in range(50):
        p_R = rng.uniform([-0.5, -0.5, 0.8], [0.5, 0.5, 1.3])
        p_T = rng.uniform([-1.5, -1.5, 0.0], [1.5, 1.5, 0.5])
        theta = rng.uniform(np.radians(5), np.radians(75))
        v = release_velocity(p_R, p_T, theta)
        assert v is not None
        assert np.allclose(landing(p_R, v, p_T[2]), p_T, atol=1e-9)
        assert np.isclose(np.degrees(np.arcsin(v[2] / np.linalg.norm(v))), np.degrees(theta))


def test_no_throw_when_the_target_is_above_the_release_line():
    p_R = np.array([0.0, 0.0, 1.0])
    assert release_speed(p_R, np.array([1.0, 0.0, 1.5]), np.radians(20)) is None  # tan 20° < 0.5
    assert release_speed(p_R, np.array([1.0, 0.0, 1.5]), np.radians(40)) is not None
    assert release_speed(p_R, np.array([0.0, 0.0, 0.0]), np.radians(40)) is None  # straight below


def test_hit_probability_falls_with_noise_and_off_target():
    p_R = np.array([0.0, -0.4, 1.0])
    v = release_velocity(p_R, TARGET.p_W, np.radians(30))
    quiet = hit_probability(
        p_R, v, TARGET.p_W, TARGET.yaw, TARGET.half_opening, ReleaseNoise(0.005, 0.2, 0.2, 0.001)
    )
    loud = hit_probability(
        p_R, v, TARGET.p_W, TARGET.yaw, TARGET.half_opening, ReleaseNoise(0.15, 8, 8, 0.05)
    )
    miss = hit_probability(p_R, v, TARGET.p_W + [0.6, 0, 0], TARGET.yaw, TARGET.half_opening)
    assert quiet == 1.0 and 0.05 < loud < 0.9 and miss == 0.0


def test_release_plan_keeps_to_the_papers_limits():
    limits = TossLimits(reach_center_W=(0, 0, 0.66), reach_m=0.75)
    p_S = np.array([0.3, -0.45, 0.92])
    plans, sweep = best_toss(p_S, TARGET, limits)
    assert plans and len(sweep) == 61
    probs = [p.hit_probability for p in plans]
    assert probs == sorted(probs, reverse=True)
    for p in plans:
        p_stop = p.p_start_W + p.s_stop * p.u_W
        assert np.hypot(*p_stop[:2]) <= limits.boundary_m + 1e-9
        assert np.linalg.norm(p_stop - limits.reach_center_W) <= limits.reach_m + 1e-9
        assert p.s_open >= ramp_distance(p.speed, limits.a_max, limits.j_max) - 1e-12
        assert p.s_open < p.s_release < p.s_cruise_end < p.s_stop
        # The planned release really lands on the bin's centre.
        assert np.allclose(landing(p.p_release_W, p.v_release_W, TARGET.p_W[2]), TARGET.p_W)
    # A bin far out of reach of a slow arm has no toss.
    assert plan_release(p_S, TARGET, np.radians(40), TossLimits(v_max=0.3), ReleaseNoise()) is None
    assert line_length(np.array([0.8, 0.0, 1.0]), np.array([1.0, 0, 0]), limits) == 0.0


def test_a_residual_throws_faster_from_earlier_on_the_line():
    limits, noise = TossLimits(), ReleaseNoise()
    p_S = np.array([0.3, -0.45, 0.92])
    plan = plan_release(p_S, TARGET, np.radians(20), limits, noise)
    slowed = plan_release(p_S, TARGET, np.radians(20), limits, noise, flight_ratio=0.9)
    assert slowed.s_release < plan.s_release  # the faster throw needs more line to brake on
    v_fly = release_speed(slowed.p_release_W, TARGET.p_W, slowed.theta)
    assert slowed.speed == pytest.approx(v_fly / 0.9)
    assert plan_release(p_S, TARGET, np.radians(20), limits, noise, flight_ratio=0.2) is None


def test_toss_line_accelerates_cruises_and_stops():
    u = np.array([0.0, -1.0, 0.3])
    u /= np.linalg.norm(u)
    line, t_open = plan_toss_line(
        np.zeros(3), u, np.eye(3), np.eye(3), 1.0, 0.2, 0.25, 0.4, 12.0, 200.0
    )
    p, _, v = line.at(t_open)
    assert np.isclose(np.linalg.norm(v), 1.0, atol=1e-6) and np.allclose(p, 0.2 * u, atol=1e-6)
    p, _, v = line.at(t_open + 0.04)  # cruising while the gripper opens
    assert np.isclose(np.linalg.norm(v), 1.0, atol=1e-6)
    p, _, v = line.at(line.duration)
    assert np.allclose(v, 0.0, atol=1e-9) and np.allclose(p, 0.4 * u, atol=1e-6)


def test_residual_from_throws():
    p_R, p_T = np.array([0.0, -0.4, 1.0]), TARGET.p_W
    v = release_speed(p_R, p_T, np.radians(20))
    assert flight_ratio(p_R, np.radians(20), v, p_T) == pytest.approx(1.0)
    short = p_T + [0.0, 0.05, 0.0]  # came down 5 cm short of the bin's centre
    assert flight_ratio(p_R, np.radians(20), v, short) < 1.0
    rows = [{"kind": "plastic_bag", "ratio": r} for r in (0.8, 0.9, 0.85, 0.1)]
    rows += [{"kind": "drink_can", "ratio": 0.99}, {"kind": "drink_can", "ratio": None}]
    table, report = fit_residual(rows)
    assert table.ratios == {"plastic_bag": pytest.approx(0.825)}  # the median shrugs off 0.1
    assert report["drink_can"]["throws"] == 1
    assert table.ratio("plastic_bag") == pytest.approx(0.825)
    assert TossResidual().ratio("drink_can") == 1.0


def test_residual_file_errors(tmp_path):
    bad = tmp_path / "r.json"
    bad.write_text('{"ratios": {"drink_can": -1}}')
    with pytest.raises(WastesortError, match="r.json"):
        load_residual(bad)
    assert load_residual(tmp_path / "missing.json").ratios == {}
    cmd = [sys.executable, "-m", "wastesort.cli", "fit-toss-residual", "--data"]
    r = subprocess.run([*cmd, str(tmp_path / "none.jsonl")], capture_output=True, text=True)
    assert (
        r.returncode == 2 and "none.jsonl" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    )


def test_a_real_toss_lands_in_its_bin(tmp_path):
    """Pick one item off the stopped belt and throw it, in MuJoCo with air drag."""
    out = tmp_path / "tosses.jsonl"
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "bench", "toss", "--trials", "1", "--json",
         "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result["thrown"] == 1 and result["toss_accuracy"] == 1.0
    row = json.loads(out.read_text())
    assert row["landed_in"] == row["bin"] and np.hypot(*row["landing_error_m"]) < 0.1
    assert 0.0 < row["release_delay_s"] < 0.05  # the 2F-85 lets go within a few steps


def test_a_real_arc_throw_lands_in_its_bin(tmp_path):
    """The item let go at the end of one joint move, the base's turn carrying it."""
    out = tmp_path / "tosses.jsonl"
    r = subprocess.run(
        [sys.executable, "-m", "wastesort.cli", "bench", "toss", "--trials", "1", "--throw",
         "arc", "--json", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result["throw"] == "arc" and result["thrown"] == 1 and result["toss_accuracy"] == 1.0
    row = json.loads(out.read_text())
    # Inside the opening with an item's radius to spare on every side (the opening's half sides,
    # less the wall and 4 cm, are 0.148 and 0.198 m). This first throw is a drink carton; under
    # the per-joint acceleration limits it goes at 5° and comes down 0.116 m from the centre
    # (a 12-throw `bench toss --throw arc`, 2026-12-20; docs/design/toss.md).
    assert row["landed_in"] == row["bin"] and np.hypot(*row["landing_error_m"]) < 0.148
    # The item leaves at the planned velocity: the release state was reached on time.
    assert abs(row["release_speed"] / row["speed"] - 1) < 0.05 and abs(row["heading_error_deg"]) < 3


def test_arc_release_states_move_the_tool_as_ballistics_asks():
    from wastesort import stations
    from wastesort.motion.cartesian import tcp_jacobian
    from wastesort.skills.arc_throw import (
        ArcGrid,
        arc_trajectory,
        plan_bin_arcs,
        release_state,
    )
    from wastesort.skills.pick import SPEED_FRACTION
    from wastesort.skills.throw import bin_target, toss_limits
    from wastesort.world.config_file import station_layout

    st = stations.build("conveyor", station_layout("conveyor", items=1, items_on_belt=0), seed=0)
    target, limits = bin_target(st, st.scene.bins[2]), toss_limits(st)
    plans = plan_bin_arcs(st, target, limits, ReleaseNoise(), keep=3)
    assert len(plans) == 3 and all(p.hit_probability > 0.95 for p in plans)
    lim = st.drive.servo.limits.scaled(SPEED_FRACTION)
    q0 = np.asarray(st.layout.arm_ready, float)
    for plan in plans:
        # The drag-free flight from the release lands on the bin's centre.
        p = landing(plan.p_release_W, plan.v_flight_W, float(target.p_W[2]))
        assert np.hypot(*(p - target.p_W)[:2]) < 1e-6
        q_R, qd_R = release_state(st.drive, plan, q0, q0, np.asarray(lim.v_max))
        J = tcp_jacobian(st.drive.ik, q_R)
        np.testing.assert_allclose(J[:3] @ qd_R, plan.v_release_W, atol=1e-6)
        np.testing.assert_allclose(J[3:5] @ qd_R, 0.0, atol=1e-6)  # no pitch or roll: tool down
        assert plan.speed <= ArcGrid().max_speed
        np.testing.assert_allclose(st.drive.ik.fk(q_R)[:3, 3], plan.p_release_W, atol=2e-3)
        trajectory, t_release = arc_trajectory(st.drive, q0, q_R, qd_R, limits, SPEED_FRACTION)
        q, qd = trajectory.at(t_release)[:2]
        np.testing.assert_allclose(q, q_R, atol=1e-6)
        np.testing.assert_allclose(qd, qd_R, atol=1e-6)
        # On at the release velocity for the margin, then at rest.
        np.testing.assert_allclose(trajectory.at(t_release + limits.margin_s)[1], qd_R, atol=1e-6)
        np.testing.assert_allclose(trajectory.at(trajectory.duration)[1], 0.0, atol=1e-6)
    # A kind that flies short is thrown faster from the same release point.
    faster = replace(plans[0], flight_ratio=0.9)
    assert faster.speed == pytest.approx(plans[0].speed / 0.9)
    assert np.array_equal(faster.p_release_W, plans[0].p_release_W)


def test_the_bins_tosses_do_not_depend_on_where_the_arm_stands():
    # They are cached per process: a search made mid-run must find what a fresh one finds.
    import mujoco

    from wastesort import stations
    from wastesort.skills.throw import bin_target, plan_bin_tosses, toss_limits
    from wastesort.toss.ballistics import ReleaseNoise
    from wastesort.world.config_file import station_layout

    st = stations.build("conveyor", station_layout("conveyor", items=1, items_on_belt=0), seed=0)
    target = bin_target(st, st.scene.bins[1])

    def book():
        plans = plan_bin_tosses(st, target, toss_limits(st), ReleaseNoise(), keep=8)
        return [(p.p_start_W.round(6).tolist(), round(p.theta, 6)) for p in plans]

    at_ready = book()
    d = st.scene.data
    d.qpos[st.drive.state.qadr] = [-1.36, -1.44, 1.99, -0.7, -0.94, -0.99]  # as after a grasp
    mujoco.mj_forward(st.scene.model, d)
    assert at_ready and book() == at_ready


def test_toss_headings_keep_the_pads_level_and_turn_the_wrist_least():
    from wastesort.skills.throw import base_turned, toss_rotations

    u = np.array([0.0, -1.0, 0.0])  # thrown toward -y
    R_now = np.diag([1.0, -1.0, -1.0])  # tool down, closing axis (TCP y) along -y
    headings = toss_rotations(u, R_now, (0.0, 1.0, 0.0))
    assert len(headings) == 4
    across = np.array([1.0, 0.0, 0.0])
    for R in headings:
        assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(R[:, 2], [0.0, 0.0, -1.0])  # pointing down
        closing = R[:, 1]
        assert abs(closing[2]) < 1e-9 and min(abs(closing @ across), abs(closing @ u)) < 1e-9
    # The hand already closes along the throw: no turn of the wrist at all.
    assert np.allclose(headings[0], R_now)
    # After the base turns a quarter, the heading it carries the tool to is the nearest one.
    R_ref = base_turned(R_now, [0.0, 0.5, 0.0], [0.5, 0.0, 0.0])
    assert np.allclose(R_ref[:, 1], -across, atol=1e-9)  # a clockwise quarter turn
    assert np.allclose(toss_rotations(u, R_ref, (0.0, 1.0, 0.0))[0], R_ref, atol=1e-9)


def test_spread_release_rates_reach_the_velocity_with_the_busiest_joint_least_busy():
    from wastesort import stations
    from wastesort.motion.cartesian import tcp_jacobian
    from wastesort.skills.arc_throw import release_rates
    from wastesort.world.config_file import station_layout

    st = stations.build("pedestals", station_layout("pedestals"), 0)
    ik, q = st.drive.ik, np.asarray(st.layout.arm_ready, float)
    v_max = np.asarray(st.drive.servo.limits.v_max)
    v = np.array([1.5, 0.8, 1.2])
    J = tcp_jacobian(ik, q)
    for level in (True, False):
        rows = 5 if level else 3
        least = release_rates(ik, q, v, None, level)
        spread = release_rates(ik, q, v, v_max, level)
        np.testing.assert_allclose(J[:rows] @ spread, np.r_[v, 0, 0][:rows], atol=1e-6)
        share = lambda qd: np.max(np.abs(qd) / v_max)  # noqa: E731
        assert share(spread) <= share(least) + 1e-9
    # The seven-joint arm reaches more with the tool free to pitch than held level.
    free, level = (release_rates(ik, q, v, v_max, lv) for lv in (False, True))
    assert share(free) < share(level)
