"""ur_rtde uploads a different control program for each PolyScope version it detects (lines
tagged ``$5.4``, ``$5.23``, ``$3.15`` ... in its template are kept or dropped): the twin runs
the ones of the e-Series versions it may answer and of CB3.

Same set-up as test_sim_ur_rtde_control.py (fixed ports on 127.0.0.1, client subprocess).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

try:
    import voa_sim_bridge  # noqa: F401
except ImportError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

pytest.importorskip("rtde_control")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_sim_ur_rtde_control import Client, _ports_free

from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

pytestmark = pytest.mark.timeout(120)


@pytest.mark.parametrize("version", [(5, 23, 0, 0), (5, 15, 2, 0), (5, 9, 4, 0), (3, 15, 7, 0)])
def test_control_program_of_each_version_runs(version):
    if not _ports_free():
        pytest.skip("a fixed ur_rtde port on 127.0.0.1 is busy")
    ctl = SimulatedURController(
        KinematicArmBackend(UR5E_HOME_Q),
        script_port=30002,
        rtde_port=30004,
        dashboard_port=29999,
        extra_script_ports=(30001, 30003),
        controller_version=version,
    )
    with ctl:
        cl = Client()
        try:
            cl.new("c")
            q = np.array(UR5E_HOME_Q) + 0.1
            assert cl.call("c", "moveJ", q, 1.05, 1.4) is True
            np.testing.assert_allclose(ctl.state().actual_q, q, atol=1e-9)
            cl.call("c", "stopScript")
        finally:
            cl.close()
    (prog,) = [p for p in ctl.programs_received if p.startswith("def rtde_control():")]
    errors = [e.text for e in ctl.log_messages() if e.level == "ERROR"]
    assert not errors
    if version >= (5, 23, 0, 0):
        assert "jacobian_time_derivative[" in prog  # matrix indexing, 5.23 only
