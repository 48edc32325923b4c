""" "Target reached but program still running" (#22 part 2, item 4b; docs/reliability.md
finding 4): under load the simulator's program outlived the driver's settle wait, and the next
motion was refused as "another program is running". Now the next motion waits, bounded by
``MotionTimeouts.own_program``, for the driver's own last program to end; another client's
program is still refused at once."""

from __future__ import annotations

import contextlib
import logging
import threading
import time

import numpy as np
import pytest

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_drivers.errors import MotionCancelled, RobotNotReady
from voa_drivers.ur import MotionTimeouts, URController
from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

pytestmark = pytest.mark.timeout(60)
HOME = np.array(UR5E_HOME_Q)
QUICK = 8.0  # simulated seconds per wall second
SETTLE = 0.3  # s (wall): the driver returns this long after the target with the program on


def _sim(end_delay_wall: float, realtime_factor: float = QUICK) -> SimulatedURController:
    return SimulatedURController(
        KinematicArmBackend(HOME), script_port=0, rtde_port=0, dashboard_port=0, dt=0.008,
        realtime_factor=realtime_factor, program_end_delay=end_delay_wall * realtime_factor,
    )  # fmt: skip


def _controller(sim: SimulatedURController, **timeouts: float) -> URController:
    t = MotionTimeouts(stale=1.0, start=1.5, reconnect=1.5, settle=SETTLE, **timeouts)
    return URController(
        "127.0.0.1", rtde_port=sim.rtde_port, script_port=sim.script_port,
        dashboard_port=sim.dashboard_port, timeouts=t, clock_drift=1.0,
    )  # fmt: skip


def test_the_next_motion_waits_for_the_drivers_own_last_program(caplog):
    with _sim(end_delay_wall=1.2) as sim, _controller(sim) as ur:
        with caplog.at_level(logging.WARNING, logger="voa_drivers.ur.motion"):
            first = ur.movej(HOME + 0.1)
        assert first.final_state.runtime_state == 2  # returned with its program still PLAYING
        assert "target reached but program still running" in caplog.text
        t0 = time.monotonic()
        second = ur.movej(HOME)  # before: RobotNotReady "another program is running"
        waited = time.monotonic() - t0
        assert second.sent and len(sim.programs_received) == 2
        assert waited >= 0.5  # it did wait for the first program's end


def test_the_wait_for_the_own_program_is_bounded():
    with _sim(end_delay_wall=20.0) as sim, _controller(sim, own_program=0.5) as ur:
        ur.movej(HOME + 0.1)
        t0 = time.monotonic()
        with pytest.raises(RobotNotReady, match=r"own last program voa_movej_1 is still running"):
            ur.movej(HOME)
        assert 0.5 <= time.monotonic() - t0 < 2.0
        assert len(sim.programs_received) == 1  # nothing replaced it


def test_another_clients_program_is_still_refused_at_once():
    with _sim(end_delay_wall=0.0, realtime_factor=0.25) as sim:
        with _controller(sim) as other, _controller(sim) as ur:

            def move() -> None:
                with contextlib.suppress(MotionCancelled):  # the cancel at the end
                    other.movej(HOME + 0.3)

            mover = threading.Thread(target=move)
            mover.start()
            try:
                deadline = time.monotonic() + 3.0
                while ur.state().runtime_state != 2 and time.monotonic() < deadline:
                    time.sleep(0.02)
                t0 = time.monotonic()
                with pytest.raises(RobotNotReady, match="another program is running"):
                    ur.movej(HOME)
                assert time.monotonic() - t0 < 0.5  # no wait: not this driver's program
            finally:
                other.cancel_motion("test over")
                mover.join(timeout=20.0)
