"""Every robot state used for a decision is the newest the controller sent.

After the RTDE link idles (nobody reads it between motions), the kernel holds seconds of
packages; the driver must drain the socket, not only its own buffer, before the ready check and
the IK start point of the next motion. Runs against the simulated controller in real time.
"""

from __future__ import annotations

import time

import pytest

from voa_drivers.errors import DriverTimeout
from voa_drivers.ur import RTDEClient, URController
from voa_drivers.ur.motion import MIN_STATE_AGE_S, STATE_AGE_PERIODS

sim_ur = pytest.importorskip("voa_sim_bridge.ur_controller")

pytestmark = pytest.mark.timeout(60)
#: How long the link idles: as long as a grasp plan or an operator pause takes.
IDLE_S = 10.0
#: Allowed lag of a drained state behind the controller (s): a few RTDE periods at 125 Hz.
FRESH_S = 0.1


@pytest.fixture(scope="module")
def sim():
    with sim_ur.SimulatedURController(script_port=0, rtde_port=0, dashboard_port=0) as ctl:
        yield ctl


def test_read_latest_after_an_idle_link_returns_the_newest_state(sim):
    with RTDEClient("127.0.0.1", sim.rtde_port, frequency=125.0) as client:
        assert client.read_latest(1.0) is not None
        time.sleep(IDLE_S)
        st = client.read_latest(1.0)
        behind = sim.state().timestamp - st.timestamp
        assert st is not None
        assert behind < FRESH_S, f"drained state is {behind:.3f} s behind the controller"
        assert client.age(st) < FRESH_S


def test_controller_state_after_an_idle_link_is_fresh(sim):
    with URController(
        "127.0.0.1", rtde_port=sim.rtde_port, script_port=sim.script_port, dashboard_port=None
    ) as ur:
        ur.state()
        time.sleep(IDLE_S)
        st = ur.state()
        assert sim.state().timestamp - st.timestamp < FRESH_S
        assert ur.rtde.age(st) <= ur.max_state_age


def test_a_stalled_stream_refuses_the_decision(sim, monkeypatch):
    """The newest state is older than max_state_age and no newer one comes: refused, nothing
    sent (a stream that stops after its last package was received)."""
    with URController(
        "127.0.0.1", rtde_port=sim.rtde_port, script_port=sim.script_port, dashboard_port=None
    ) as ur:
        last = ur.state()
        time.sleep(2 * ur.max_state_age)
        monkeypatch.setattr(ur.rtde, "read_latest", lambda timeout=0.5: last)
        monkeypatch.setattr(ur.rtde, "read", lambda timeout=0.1: None)
        with pytest.raises(DriverTimeout, match=r"s old \(max_state_age .*stream stalled"):
            ur.movej(last.actual_q + 0.05)
        assert ur.programs_sent == 0


def test_a_package_is_stamped_when_its_bytes_arrived_not_when_parsed():
    from voa_drivers.ur.rtde import MessageType, PacketReader, encode_packet

    reader = PacketReader()
    first, second = encode_packet(MessageType.TEXT_MESSAGE, b"a"), encode_packet(85, b"b")
    reader.feed(first + second[:2], received_at=10.0)
    reader.feed(second[2:], received_at=12.5)
    assert reader.pop() is not None and reader.last_received_at == 10.0
    assert reader.pop() is not None and reader.last_received_at == 12.5


def test_default_max_state_age_is_a_few_rtde_periods():
    ur = URController("127.0.0.1", rtde_frequency=125.0, dry_run=True)
    assert ur.max_state_age == pytest.approx(max(MIN_STATE_AGE_S, STATE_AGE_PERIODS / 125.0))
    with pytest.raises(ValueError, match="max_state_age"):
        URController("127.0.0.1", dry_run=True, max_state_age=0.0)
