"""What must hold at every moment of a run, checked as it goes (every `WATCH_S` of simulated
time) and counted in its summary as `invariant_violations`: 0 in every test and bench.

- `books`: every item is in one state at a time (one lot in play at most; a settled lot is out
  of play), and the books balance: lots fed = lots settled by fate + lots in play;
- `control_not_finite`: no NaN or infinity in any control or applied force;
- `joint_position`, `joint_speed`, `joint_torque`: the arm within its datasheet limits, past
  them by no more than the simulator's soft limits and tracking let a planned move go
  (`POSITION_SLACK_RAD`, `SPEED_SLACK`);
- `grip_on_nothing`: the gripper's own reading never says it holds while its pads touch no item.

The checks read the simulator's truth, as the books do; nothing here steers the robot.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from .ledger import FATES, every_watch

POSITION_SLACK_RAD = 0.02  # MuJoCo's soft joint limits give a little under load
SPEED_SLACK = 1.10  # a servo tracking a plan at the limit overshoots it by a few per cent
NAMES = ("books", "control_not_finite", "joint_position", "joint_speed", "joint_torque",
         "grip_on_nothing")  # fmt: skip
FIRST_LOGGED = 5  # violations of one kind written to the events, the rest only counted


class Invariants:
    def __init__(self, station, ledger, log):
        self.st, self.ledger, self.log = station, ledger, log
        self.counts: Counter[str] = Counter()
        self.limits = station.drive.servo.limits
        self.tau_max = np.asarray(self.limits.tau_max, float)
        self.item_bodies = {int(b) for b in station.scene.item_body}

    def keep_up(self) -> None:
        """Check every WATCH_S of the station's stepping from now on."""
        every_watch(self.st, self.check)

    def violated(self, name: str, **detail) -> None:
        self.counts[name] += 1
        if self.counts[name] <= FIRST_LOGGED:
            self.log.add(self.st.scene.data.time, "invariant_violated", invariant=name, **detail)

    def check(self) -> None:
        d = self.st.scene.data
        self._books()
        if not (np.isfinite(d.ctrl).all() and np.isfinite(d.qfrc_applied).all()):
            self.violated("control_not_finite")
        drive = self.st.drive
        q, qd = drive.state.q(d), drive.state.qd(d)
        lo, hi = np.asarray(self.limits.q_min), np.asarray(self.limits.q_max)
        out = (q < lo - POSITION_SLACK_RAD) | (q > hi + POSITION_SLACK_RAD)
        if out.any():
            j = int(np.argmax(out))
            self.violated("joint_position", joint=j, q=round(float(q[j]), 4))
        fast = np.abs(qd) > SPEED_SLACK * np.asarray(self.limits.v_max)
        if fast.any():
            j = int(np.argmax(fast))
            self.violated("joint_speed", joint=j, qd=round(float(qd[j]), 4))
        if drive.enabled:  # the whole-body controller writes its own, clipped, torques
            tau = d.ctrl[drive.state.act]
            if (np.abs(tau) > self.tau_max * (1 + 1e-9)).any():
                self.violated("joint_torque")
        g = drive.gripper
        fl, fr, left, right = g.pad_forces(d)
        if g.holds(d) and not (left | right) & self.item_bodies:
            self.violated("grip_on_nothing", left_n=round(fl, 2), right_n=round(fr, 2))

    def _books(self) -> None:
        lots = self.ledger.lots
        live = [lot for lot in lots if lot.fate is None]
        settled = sum(lot.fate in FATES for lot in lots)
        items = [lot.item for lot in live]
        if settled + len(live) != len(lots) or len(items) != len(set(items)):
            self.violated("books", lots=len(lots), settled=settled, live=len(live))

    def report(self) -> dict:
        return {"invariant_violations": sum(self.counts.values()),
                "invariants": {name: self.counts[name] for name in NAMES}}  # fmt: skip
