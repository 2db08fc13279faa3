import mujoco
import pytest

from wastesort.errors import RobotModelMissing
from wastesort.world.robots import (
    IIWA14,
    PANDA,
    ROBOTIQ_2F85,
    UR5E,
    attach_ur5e_robotiq,
    load_spec,
)
from wastesort.world.scene import new_world_spec


@pytest.mark.parametrize(
    "robot, nq, nu",
    [(UR5E, 6, 6), (PANDA, 9, 8), (IIWA14, 7, 7), (ROBOTIQ_2F85, 8, 1)],
)
def test_menagerie_robots_load(robot, nq, nu):
    m = load_spec(robot).compile()  # the Panda's two fingers and the 2F-85's linkage: one actuator
    assert (m.nq, m.nu) == (nq, nu)


def test_missing_model_is_one_line_saying_how_to_get_it(tmp_path, monkeypatch):
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    with pytest.raises(RobotModelMissing) as e:
        load_spec(UR5E)
    msg = str(e.value)
    assert "\n" not in msg
    assert "MENAGERIE_ROOT" in msg and "universal_robots_ur5e" in msg


def test_gripper_keeps_its_solver_options_on_the_world():
    world = new_world_spec("t")
    unit = attach_ur5e_robotiq(world, world.worldbody.add_frame())
    m = world.compile()
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio == 10.0
    assert m.actuator(unit.gripper_actuator).id >= 0
    assert m.site(unit.tcp_site).id >= 0
    assert len(unit.joints) == 6
