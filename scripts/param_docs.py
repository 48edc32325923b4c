#!/usr/bin/env python3
"""The generated part of docs/parameters.md: every node's parameter table.

    python scripts/param_docs.py            # rewrite the tables in docs/parameters.md
    python scripts/param_docs.py --check    # exit 1 if they differ from the nodes' tables

Source: each node module's ``PARAMETERS`` (``voa_bringup.parameter_docs.NODES`` lists them).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from voa_bringup.parameter_docs import parameters_markdown, update_document

ROOT = Path(__file__).resolve().parents[1]
PARAMETERS_MD = ROOT / "docs" / "parameters.md"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the page is stale")
    args = ap.parse_args(argv)
    text = PARAMETERS_MD.read_text()
    new = update_document(text, parameters_markdown())
    if args.check:
        if new != text:
            print(f"{PARAMETERS_MD} is stale: run python scripts/param_docs.py", file=sys.stderr)
            return 1
        return 0
    if new != text:
        PARAMETERS_MD.write_text(new)
        print(f"wrote {PARAMETERS_MD}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
