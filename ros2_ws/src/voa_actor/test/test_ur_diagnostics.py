"""The UR driver's /diagnostics status against the simulated UR controller (over TCP)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from voa_actor.ur_diagnostics import ur_driver_status
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_drivers.ur import MotionTimeouts, URController
from voa_ros_common.diagnostics import Level, status_message
from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def arm() -> Iterator[tuple[SimulatedURController, URController]]:
    sim = SimulatedURController(
        KinematicArmBackend(np.array(UR5E_HOME_Q)),
        script_port=0,
        rtde_port=0,
        dashboard_port=0,
        dt=0.008,
    )
    sim.start()
    ctl = URController(
        "127.0.0.1",
        rtde_port=sim.rtde_port,
        script_port=sim.script_port,
        dashboard_port=sim.dashboard_port,
        timeouts=MotionTimeouts(stale=1.0, start=1.5, reconnect=1.5),
    )
    try:
        yield sim, ctl
    finally:
        ctl.close()
        sim.stop()


def test_status_follows_connection_safety_mode_and_rtde_age(arm) -> None:
    sim, ctl = arm
    assert ur_driver_status(ctl, connected=False).level is Level.WARN
    ctl.connect()
    ctl.state(timeout=2.0)  # a query refreshes last_state, as the actor's joint reader does
    ok = ur_driver_status(ctl, connected=True)
    assert ok.level is Level.OK, ok
    assert ok.values["robot_mode"] == "RUNNING" and ok.values["safety_mode"] == "NORMAL"
    assert ok.values["program_state"] in ("STOPPED", "PLAYING")
    assert 0.0 <= float(ok.values["rtde_age_s"]) < 2.0  # type: ignore[arg-type]
    stale = ur_driver_status(ctl, connected=True, max_rtde_age_s=0.0)
    assert stale.level is Level.WARN and "RTDE state is" in stale.message
    sim.trigger_protective_stop("test")
    st = ctl.state(timeout=2.0)
    deadline = 50
    while st.safety_mode != 3 and deadline:  # the stop reaches the next RTDE package
        st, deadline = ctl.state(timeout=2.0), deadline - 1
    err = ur_driver_status(ctl, connected=True)
    assert err.level is Level.ERROR and err.message == "safety mode PROTECTIVE_STOP", err
    msg = status_message("actor: UR arm", "127.0.0.1", err)
    kv = {k.key: k.value for k in msg.values}
    assert msg.level == bytes([2]) and kv["safety_mode"] == "PROTECTIVE_STOP"
