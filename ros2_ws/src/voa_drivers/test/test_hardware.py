"""Read-only checks against the real lab hardware (never moves anything).

Enabled with ``VOA_HARDWARE_TESTS=1``; addresses from ``VOA_UR_HOST`` (controller) and
``VOA_2FG7_HOST`` (Compute Box, optional). See ``docs/lab.md``.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from voa_drivers.twofg7 import TwoFG7Client
from voa_drivers.ur import DashboardClient, RTDEClient

pytestmark = [
    pytest.mark.hardware,
    pytest.mark.timeout(30),
    pytest.mark.skipif(
        os.environ.get("VOA_HARDWARE_TESTS") != "1", reason="set VOA_HARDWARE_TESTS=1 in the lab"
    ),
]


def _env(name: str) -> str:
    value = os.environ.get(name)
    if not value:
        pytest.skip(f"{name} not set")
    return value


def test_rtde_state_from_the_robot():
    with RTDEClient(_env("VOA_UR_HOST")) as c:
        st = c.read(timeout=1.0)
        assert st is not None
        assert np.all(np.isfinite(st.actual_q)) and np.all(np.isfinite(st.actual_tcp_pose))
        assert c.controller_version is not None and c.controller_version.major >= 5


def test_dashboard_reports_mode_and_remote_control():
    with DashboardClient(_env("VOA_UR_HOST")) as d:
        assert d.robotmode() in {"POWER_OFF", "POWER_ON", "IDLE", "RUNNING", "BACKDRIVE"}
        d.safetystatus()
        d.is_in_remote_control()


def test_2fg7_reports_its_width_range():
    with TwoFG7Client(_env("VOA_2FG7_HOST")) as g:
        assert g.model is not None and g.model.source == "device"
        assert g.model.min_width_mm <= g.width() <= g.model.max_width_mm + 1.0
