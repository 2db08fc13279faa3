"""The pedestals station sorting closed-loop: three views fused, antipodal grasps on the fused
cloud, picks with the iiwa 14, throws into the bins of the labels (or places into the collection
bin), back to ready; and a robot whose decisions come from its sensors alone."""

import subprocess
import sys

import pytest

from wastesort.runs.pedestals import PedestalsRunConfig, run

SEED = 1  # three items, two of which the antipodal sampler finds pairs on


@pytest.fixture(scope="module")
def place_run():
    return run(PedestalsRunConfig("place", masks="truth", seed=SEED, minutes=0.5, stream_pool=0))


@pytest.fixture(scope="module")
def toss_run():
    return run(PedestalsRunConfig("toss", "arc", masks="truth", classifier="oracle", seed=SEED,
                                  items=4, picker="gpd"))  # fmt: skip


def _decisions(result) -> list[tuple]:
    """What the robot did and when: its looks, reaches, grasps and returns, not the books."""
    acts = ("look", "reach", "grasped", "grasp_failed", "ready", "no_grasp")
    return [(e["event"], e["t"]) for e in result.events if e["event"] in acts]


def test_the_pedestals_run_picks_items_and_puts_each_in_the_bin_it_aims_at(place_run):
    s = place_run.summary
    assert s["station"] == "pedestals" and s["placement"] == "place" and s["throw"] is None
    assert s["items_total"] == 3 and s["released"] >= 2
    assert s["grasps_succeeded"] == s["released"] + s["dropped"]
    # Every released item rests in the collection bin, where it was placed.
    assert s["landed_in_target"] == s["released"] and s["s2_in_target"] == 1.0
    assert s["purity_by_bin"]["bin_collect"] is not None
    assert s["unstable_after_release"] == 0 and s["torque_clipped_seconds"] == 0.0
    assert s["invariant_violations"] == 0, s["invariants"]
    readies = [e for e in place_run.events if e["event"] == "ready"]
    assert readies and all(e["reached"] and e["seconds"] < 3.0 for e in readies)
    keys = ("items_attempted", "s1_retention", "landing_error_m_median", "sorted_per_hour",
            "time_budget_s", "wall_seconds", "sim_seconds", "picker", "classifier")  # fmt: skip
    assert all(k in s for k in keys)
    assert abs(sum(s["time_budget_s"].values()) - s["sim_seconds"]) < 0.05


def test_the_robots_decisions_do_not_change_when_the_simulators_truth_is_hidden(
    place_run, monkeypatch
):
    """The truth channels the books read — which body the pads hold, which item a mask shows —
    cut off: the robot looks, reaches, grasps and returns exactly as before, step for step."""
    import wastesort.runs.eyes as eyes
    from wastesort.motion.gripper import Gripper

    monkeypatch.setattr(Gripper, "held_body", lambda self, data, min_force_n=0.5: None)
    monkeypatch.setattr(eyes, "observed_item", lambda obs, frames: -1)
    blind = run(PedestalsRunConfig("place", masks="truth", seed=SEED, minutes=0.5, stream_pool=0))
    assert _decisions(blind) == _decisions(place_run)
    assert blind.summary["grasps_succeeded"] == place_run.summary["grasps_succeeded"]
    assert blind.summary["items_seen"] == 0  # the books, blinded, know nothing of the items


def test_arc_throws_land_the_items_in_the_bins_of_their_labels_and_the_arm_comes_back(toss_run):
    s = toss_run.summary
    assert s["placement"] == "toss" and s["throw"] == "arc"
    thrown = [e for e in toss_run.events
              if e["event"] == "released" and e["target"] != "bin_collect"]  # fmt: skip
    assert len(thrown) >= 3  # the oracle's labels: every metal, paper and plastic item thrown
    lots = {row["lot"]: row for row in toss_run.lots}
    for e in thrown:
        lot = lots[e["lot"]]
        assert lot["target"] == f"bin_{lot['label']}" and lot["landed_in"] == lot["target"]
        # Came down through the rim's height inside the opening (half of 0.5 m, less the wall).
        assert lot["landing_error_m"] is not None and lot["landing_error_m"] < 0.22
    assert s["unstable_after_release"] == 0 and s["torque_clipped_seconds"] == 0.0
    assert s["landing_error_m_median"] < 0.15 and s["sort_accuracy"] == 1.0
    assert s["invariant_violations"] == 0, s["invariants"]
    readies = [e for e in toss_run.events if e["event"] == "ready"]
    assert all(e["reached"] and e["seconds"] < 3.0 for e in readies)


def test_a_thrown_items_decisions_do_not_change_when_the_simulators_truth_is_hidden(
    toss_run, monkeypatch
):
    import wastesort.runs.eyes as eyes
    from wastesort.motion.gripper import Gripper

    monkeypatch.setattr(Gripper, "held_body", lambda self, data, min_force_n=0.5: None)
    monkeypatch.setattr(eyes, "observed_item", lambda obs, frames: -1)
    minutes = toss_run.summary["sim_seconds"] / 60
    blind = run(PedestalsRunConfig("toss", "arc", masks="truth", classifier="oracle", seed=SEED,
                                   minutes=minutes, picker="gpd"))  # fmt: skip
    acts = ("look", "reach", "grasped", "released", "place_instead", "ready")
    assert [(e["event"], e["t"]) for e in blind.events if e["event"] in acts][:12] == [
        (e["event"], e["t"]) for e in toss_run.events if e["event"] in acts][:12]  # fmt: skip


def test_the_stream_sets_pool_items_on_emptied_pedestals_only():
    from dataclasses import replace

    from wastesort import stations
    from wastesort.world.config_file import station_layout

    st = stations.build("pedestals", replace(station_layout("pedestals"), pool=2), SEED)
    sc = st.scene
    assert len(sc.items) == 5 and st.parked == [3, 4]
    assert st.refill() == 0  # every pedestal still holds its item
    assert not st.all_empty()
    st.park(0)  # the item on the first pedestal taken away
    assert st.on_pedestal(sc.p_W(0)) is None
    assert st.refill() == 1 and st.parked == [4, 0]
    st.run(0.5)
    assert st.on_pedestal(sc.p_W(3)) == 0 and st.fed == [(st.fed[0][0], 3)]
    assert [st.on_pedestal(sc.p_W(i)) for i in (1, 2)] == [1, 2]
    for i in (1, 2, 3):
        st.park(i)
    assert st.all_empty()


def test_with_the_stream_the_run_goes_on_past_the_first_three_items():
    r = run(PedestalsRunConfig("place", masks="truth", seed=SEED, minutes=0.75, picker="gpd"))
    s = r.summary
    # Fed while the arm is away after the last item's release, or on a look that finds nothing.
    feeds = [e for e in r.events if e["event"] in ("fed", "restock")]
    assert feeds and feeds[0]["items"] >= 1
    assert s["items_total"] > 3 and s["released"] > 3
    assert s["landed_in_target"] == s["released"]


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "wastesort.cli", *args], capture_output=True,
                          text=True, timeout=300)  # fmt: skip


@pytest.mark.parametrize(
    "args,field",
    [
        (["--station", "pedestals", "--picker", "suction"], "picker"),
        (["--station", "pedestals", "--placement", "fling"], "placement"),
        (["--station", "pedestals", "--throw", "line"], "throw"),
        (["--station", "moon"], "station"),
    ],
)
def test_bad_pedestal_run_options_are_one_line_naming_the_field(args, field):
    r = _cli("run", *args, "--minutes", "0.1", "--json")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and r.stdout == ""


def test_an_item_whose_bin_is_beyond_every_throw_goes_to_the_collection_bin(tmp_path):
    layout = tmp_path / "far.toml"
    layout.write_text(
        'kinds = ["food_can"]\nmax_throw_m = 3.0\n'
        '[[throw_bins]]\nbin = "metal"\nx = 2.3\ny = 1.2\nsize = [0.5, 0.5, 0.3]\n'
    )
    r = run(PedestalsRunConfig("toss", "arc", masks="truth", classifier="oracle", seed=SEED,
                               items=1, picker="gpd", stream_pool=0,
                               layout_file=str(layout)))  # fmt: skip
    instead = [e for e in r.events if e["event"] == "place_instead"]
    assert instead and instead[0]["reason"].startswith("beyond the joint speed limits")
    released = [e for e in r.events if e["event"] == "released"]
    assert released and released[0]["target"] == "bin_collect"
    lot = next(row for row in r.lots if row["lot"] == released[0]["lot"])
    # Placed, not sorted: a can belongs in the metal bin the arm could not throw to.
    assert lot["landed_in"] == "bin_collect" and lot["fate"] == "wrong_bin"


def test_a_joint_at_its_position_limit_after_a_release_is_seen():
    import mujoco

    from wastesort.runs.pedestals import PedestalsRun

    r = PedestalsRun(PedestalsRunConfig("toss", masks="truth", classifier="oracle", seed=SEED),
                     None, None)  # fmt: skip
    r.at_limit = False  # as from a throw
    r.st.run(0.05)
    assert r.at_limit is False  # at rest at ready, every joint well inside its range
    lim, drive = r.st.drive.servo.limits, r.st.drive
    r.d.qpos[drive.state.qadr[6]] = lim.q_max[6] - 0.005
    mujoco.mj_forward(r.st.scene.model, r.d)
    r.st.step()
    assert r.at_limit is True
    r.eyes.close()
    r.log.close()
