"""The ``voa`` command line.

Built-in subcommands:

- ``voa prepare SPEC --out DIR``: build an object-model artifact from a spec YAML (a path, or
  the name of a shipped spec such as ``mug_lidar``), with a progress bar.
- ``voa show DIR``: print a summary of an artifact and write PNG plots (``--plots DIR``,
  default ``DIR/plots``).

Exit status: 0 on success; 2 for bad input (a spec, mesh or malformed artifact: one line
``voa COMMAND: error: FILE: FIELD: problem`` on stderr); 1 for other value errors.

Adding a subcommand: create a module ``voa_core/cli_<name>.py`` that defines
``add_parser(subparsers) -> None``; it must call ``subparsers.add_parser(...)`` and
``set_defaults(func=handler)`` where ``handler(args) -> int`` returns the exit code. Such
modules are discovered automatically (``pkgutil`` over ``voa_core``), and other installed
packages can add commands through the ``voa_core.cli`` entry-point group (the entry point is
the module or an ``add_parser`` callable). Import errors in a plugin are reported on stderr and
the remaining commands still work.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import time
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

__all__ = ["main", "build_parser", "register_builtin"]

AddParser = Callable[[Any], None]


def _cmd_prepare(args: argparse.Namespace) -> int:
    from .artifact import build_model, save_artifact
    from .spec import load_spec

    t0 = time.perf_counter()
    spec = load_spec(args.spec)
    model = build_model(spec, progress=not args.quiet)
    out = save_artifact(args.out, model)
    if not args.quiet:
        print(
            f"wrote {out}: {model.object_id} / {model.sensor_type}: C={len(model.stable)} "
            f"P={model.n_poses} G={model.n_grasps} X={model.n_configs} "
            f"similarity={','.join(model.similarity)} in {time.perf_counter() - t0:.1f} s"
        )
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from .artifact import load_artifact
    from .plots import summary, write_plots

    model = load_artifact(args.dir)
    print(summary(model))
    if not args.no_plots:
        out = Path(args.plots) if args.plots else Path(args.dir) / "plots"
        for p in write_plots(model, out):
            print(f"plot: {p}")
    return 0


def register_builtin(subparsers: Any) -> None:
    """Add ``prepare`` and ``show``."""
    p = subparsers.add_parser("prepare", help="build an object-model artifact from a spec")
    p.add_argument("spec", help="spec YAML path or shipped spec name (e.g. mug_lidar)")
    p.add_argument("--out", required=True, help="artifact directory to write")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary line")
    p.set_defaults(func=_cmd_prepare)
    s = subparsers.add_parser("show", help="summarise an artifact and write PNG plots")
    s.add_argument("dir", help="artifact directory")
    s.add_argument("--plots", help="where to write the PNGs (default DIR/plots)")
    s.add_argument("--no-plots", action="store_true", help="only print the summary")
    s.set_defaults(func=_cmd_show)


def _plugins() -> list[tuple[str, AddParser]]:
    found: list[tuple[str, AddParser]] = []
    pkg = importlib.import_module("voa_core")
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
        if info.name.startswith("cli_"):
            try:
                mod = importlib.import_module(f"voa_core.{info.name}")
                found.append((info.name, mod.add_parser))
            except Exception as exc:  # a broken plugin must not break the other commands
                print(f"voa: cannot load command module {info.name}: {exc}", file=sys.stderr)
    for ep in entry_points(group="voa_core.cli"):
        try:
            obj = ep.load()
            found.append((ep.name, obj if callable(obj) else obj.add_parser))
        except Exception as exc:
            print(f"voa: cannot load command entry point {ep.name}: {exc}", file=sys.stderr)
    return found


def build_parser() -> argparse.ArgumentParser:
    """The ``voa`` argument parser with the built-in and discovered subcommands."""
    parser = argparse.ArgumentParser(prog="voa", description="Value of Assistance for grasping")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    register_builtin(sub)
    for _, add in _plugins():
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``voa`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from .artifact import ArtifactError
    from .objects import MeshError
    from .spec import SpecError

    try:
        return int(args.func(args))
    except (SpecError, MeshError, ArtifactError) as exc:
        # Bad input files: one line naming the file (and the field), exit status 2.
        print(f"voa {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError) as exc:
        print(f"voa {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
