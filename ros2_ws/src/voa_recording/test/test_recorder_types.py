"""Which message types the recorder imports (#22): only messages of the interface packages it
knows; nothing a type string names otherwise is imported. And which write failures are a full
disk (exit code 3: a launch records no new bag). No ROS graph needed."""

from __future__ import annotations

import errno
import os
import sys
from pathlib import Path

import pytest

from voa_recording.recorder_node import (
    EXIT_DISK_FULL,
    KNOWN_INTERFACE_PACKAGES,
    KNOWN_TOPICS,
    UnknownMessageType,
    is_disk_full,
    message_class,
)


def _trap_package(root: Path, name: str) -> Path:
    """A package ``name`` with a ``msg`` module that writes a file when imported."""
    marker = root / f"{name}_imported"
    pkg = root / name
    pkg.mkdir()
    code = f"open({str(marker)!r}, 'w').close()\nclass Boom:\n    _TYPE_SUPPORT = None\n"
    (pkg / "__init__.py").write_text(code)
    (pkg / "msg.py").write_text(code)
    return marker


def test_a_type_of_an_unknown_package_is_not_imported(tmp_path: Path, monkeypatch) -> None:
    trap = "voa_trap_pkg"
    marker = _trap_package(tmp_path, trap)
    monkeypatch.syspath_prepend(str(tmp_path))
    for typ in (f"{trap}/msg/Boom", f"{trap}/Boom"):
        with pytest.raises(UnknownMessageType, match="not of an interface package"):
            message_class(typ)
    assert not marker.exists() and trap not in sys.modules
    import importlib

    try:  # the trap works: importing the module the type names would have run its code
        assert importlib.import_module(f"{trap}.msg").Boom and marker.exists()
    finally:
        for mod in (trap, f"{trap}.msg"):
            sys.modules.pop(mod, None)


@pytest.mark.parametrize(
    "typ",
    [
        "os/path/join",  # a module that is no interface package at all
        "voa_core/cli/main",
        "subprocess/msg/Popen",
        "std_msgs/srv/String",  # a known package, but not a message
        "std_msgs/msg/_string",  # private names
        "std_msgs/__init__/String",
        "std_msgs.msg/String",  # not identifiers
        "../std_msgs/msg/String",
        "std_msgs/msg/String/x",
        "",
    ],
)
def test_type_strings_naming_no_known_message_are_refused(typ: str) -> None:
    before = set(sys.modules)
    with pytest.raises(UnknownMessageType):
        message_class(typ)
    assert set(sys.modules) == before


def test_an_installed_interface_package_not_on_the_list_is_refused() -> None:
    assert "unique_identifier_msgs" not in KNOWN_INTERFACE_PACKAGES
    with pytest.raises(UnknownMessageType):
        message_class("unique_identifier_msgs/msg/UUID")


def test_a_known_package_without_the_type_is_not_installed() -> None:
    with pytest.raises(ValueError, match="not installed") as info:
        message_class("std_msgs/msg/NoSuchType")
    assert not isinstance(info.value, UnknownMessageType)


def test_every_topic_of_the_table_has_a_known_importable_type() -> None:
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage

    assert message_class("std_msgs/msg/String") is String
    assert message_class("tf2_msgs/TFMessage") is TFMessage
    for typ, _kind in KNOWN_TOPICS.values():
        assert typ.split("/")[0] in KNOWN_INTERFACE_PACKAGES
        assert message_class(typ).__name__ == typ.rsplit("/", 1)[1]


@pytest.mark.parametrize(
    "code, full",
    [
        (errno.ENOSPC, True),
        (errno.EDQUOT, True),
        (errno.EFBIG, True),
        (errno.EIO, False),
        (errno.ENOENT, False),
        (errno.EACCES, False),
    ],
)
def test_a_full_disk_is_told_by_the_errno_under_the_bag_write_error(code: int, full: bool) -> None:
    """EXIT_DISK_FULL (no new bag) only for want of space; other write errors are failures."""
    from voa_core.bags import BagWriteError

    try:
        try:
            raise OSError(code, os.strerror(code))
        except OSError as exc:
            raise BagWriteError(Path("bag"), "x", messages_lost=1, messages_written=0) from exc
    except BagWriteError as err:
        assert is_disk_full(err) is full
    assert is_disk_full(OSError(code, "direct")) is full
    assert EXIT_DISK_FULL not in (0, 1, 2)
