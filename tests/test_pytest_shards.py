"""`make pytest` runs the suite as shards (scripts/pytest_shards.sh): each shard in its own
loopback-only network namespace and ROS domain, every test run exactly once, and a failure in
any shard fails the whole run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "pytest_shards.sh"

PROBE_TEST = """
import json, os
from pathlib import Path

def _record(name):
    out = Path(os.environ["VOA_SHARD_PROBE_OUT"]) / f"{name}.json"
    interfaces = sorted(
        line.split(":", 1)[0].strip()
        for line in Path("/proc/self/net/dev").read_text().splitlines()[2:]
    )
    out.write_text(json.dumps({
        "domain": os.environ.get("ROS_DOMAIN_ID"),
        "netns": os.readlink("/proc/self/ns/net"),
        "interfaces": interfaces,
        "range": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"),
    }))

{tests}
"""


def _write_probe_tests(folder: Path, n: int, failing: int | None = None) -> None:
    tests = "\n".join(
        f"def test_probe_{i}():\n    _record('t{i}')\n"
        + ("    assert False, 'deliberate'\n" if i == failing else "")
        for i in range(n)
    )
    (folder / "test_probe_shards.py").write_text(PROBE_TEST.replace("{tests}", tests))


def _run_shards(tests: Path, out: Path, shards: int) -> subprocess.CompletedProcess[str]:
    # Its own log folder: the default build/pytest holds this very run's shards.
    env = dict(
        os.environ,
        VOA_TEST_SHARDS=str(shards),
        VOA_SHARD_PROBE_OUT=str(out),
        VOA_TEST_SHARD_DIR=str(out.parent / "shards"),
    )
    env.pop("ROS_DOMAIN_ID", None)
    return subprocess.run(
        ["bash", str(SCRIPT), sys.executable, "-q", str(tests)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.fixture
def probe_dirs(tmp_path: Path) -> tuple[Path, Path]:
    tests, out = tmp_path / "probe_tests", tmp_path / "probe_out"
    tests.mkdir()
    out.mkdir()
    return tests, out


def test_each_shard_has_its_own_loopback_namespace_and_domain(probe_dirs):
    tests, out = probe_dirs
    _write_probe_tests(tests, 6)
    run = _run_shards(tests, out, shards=2)
    assert run.returncode == 0, run.stdout + run.stderr
    seen = [json.loads(p.read_text()) for p in sorted(out.glob("t*.json"))]
    assert len(seen) == 6  # every test ran once, in some shard
    assert {s["domain"] for s in seen} == {"77", "78"}
    by_domain = {s["domain"]: s["netns"] for s in seen}
    assert all(s["netns"] == by_domain[s["domain"]] for s in seen)
    assert len(set(by_domain.values())) == 2  # a namespace a shard
    assert os.readlink("/proc/self/ns/net") not in by_domain.values()
    assert all(s["interfaces"] == ["lo"] and s["range"] == "LOCALHOST" for s in seen)
    assert "shard 1 of 2 (exit 0)" in run.stdout and "shard 2 of 2 (exit 0)" in run.stdout


def test_a_failure_in_one_shard_fails_the_run_and_names_it(probe_dirs):
    tests, out = probe_dirs
    _write_probe_tests(tests, 6, failing=5)  # the last test: in the second shard
    run = _run_shards(tests, out, shards=2)
    assert run.returncode == 1
    assert "failed shards: 2" in run.stderr
    assert "deliberate" in run.stdout
    assert len(list(out.glob("t*.json"))) == 6  # the other shard still ran to its end
