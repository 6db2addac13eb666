"""Thin wrapper: the ablation tables without the installed entry point.

    OMP_NUM_THREADS=2 .venv/bin/python tools/ablate.py --table gom [--quick] [--out DIR] [--config FILE]

Same arguments as ``plot-train ablate`` (plot_train/ablate.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plot_train import ablate  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tools/ablate.py", description=__doc__.splitlines()[0])
    ablate.add_arguments(parser)
    return ablate.run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
