"""The ``hcbf-qp`` command."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hcbf-qp`` console command."""
    parser = argparse.ArgumentParser(prog="hcbf-qp", description=__doc__)
    parser.parse_args(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
