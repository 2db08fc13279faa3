"""The invariants a run checks as it goes do fire when broken: a joint past its speed, a control
that is not finite, the books with an item in play twice, a grip reading on nothing."""

import numpy as np

from wastesort import stations
from wastesort.runs.invariants import Invariants
from wastesort.runs.ledger import EventLog, Ledger, PedestalFlow
from wastesort.world.config_file import station_layout


def _checked():
    st = stations.build("pedestals", station_layout("pedestals"), 1)
    log = EventLog()
    ledger = Ledger(st, log, PedestalFlow(st))
    return st, ledger, log, Invariants(st, ledger, log)


def test_a_settled_station_breaks_no_invariant_and_each_broken_one_is_counted():
    st, ledger, log, inv = _checked()
    st.run(0.2)
    inv.check()
    assert inv.report()["invariant_violations"] == 0, inv.counts
    d = st.scene.data
    d.qvel[st.drive.state.dof[1]] = 10.0  # the shoulder far past its 1.48 rad/s
    inv.check()
    assert inv.counts["joint_speed"] == 1
    d.qvel[st.drive.state.dof[1]] = 0.0
    d.ctrl[st.drive.state.act[0]] = np.nan
    inv.check()
    assert inv.counts["control_not_finite"] == 1
    d.ctrl[st.drive.state.act[0]] = 0.0
    d.qpos[st.drive.state.qadr[0]] = 10.0  # past every joint's range
    inv.check()
    assert inv.counts["joint_position"] == 1
    twin = ledger.lots[0].__class__(**{**ledger.lots[0].__dict__, "lot": len(ledger.lots)})
    ledger.lots.append(twin)  # the same item in play in two lots
    inv.check()
    assert inv.counts["books"] >= 1
    report = inv.report()
    assert report["invariant_violations"] == sum(report["invariants"].values()) >= 4
    logged = [e for e in log.events if e["event"] == "invariant_violated"]
    assert {e["invariant"] for e in logged} >= {"joint_speed", "control_not_finite", "books"}


def test_an_item_returned_to_the_pool_twice_is_in_it_once():
    """The catch bin's drain and the books may both return an item dropped into the catch bin;
    twice in the pool, it would be fed as two lots at once."""
    st = stations.build("conveyor", station_layout("conveyor"), 1)
    item = next(i for i in range(len(st.scene.items)) if i not in st.parked)
    st.park(item)
    st.park(item)
    assert st.parked.count(item) == 1


def test_an_item_let_go_of_but_still_in_the_hand_is_not_booked_until_it_comes_down():
    """Released (the open command out) while the pads still hold it, at rest with the floor
    robot's hand at its ready pose, an item is in no bin and off the floor: it is not booked
    missed until it has left the hand and come to rest."""
    from wastesort.bench.throw_grid import hand_over
    from wastesort.runs.ledger import FloorFlow

    st = stations.build("floor", station_layout("floor"), 1)
    ledger = Ledger(st, EventLog(), FloorFlow(st))
    item = st.scene.items[0].id
    assert hand_over(st, item, 3.0)
    lot = ledger.lot_of(item)
    ledger.released(lot, ledger.sorting_bins[0].name, lot.bin)
    for _ in range(10):
        st.run(0.05)
        ledger.watch()
    assert ledger._touches_hand(item) and lot.fate is None
    st.drive.gripper.open(st.scene.data)
    for _ in range(round(7.0 / 0.05)):  # past FLIGHT_MOST_S, it comes to some fate
        st.run(0.05)
        ledger.watch()
    assert not ledger._touches_hand(item) and lot.fate is not None
