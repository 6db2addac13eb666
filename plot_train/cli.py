"""The ``plot-train`` command.

Each subcommand lives in the package that owns the work, as a module with two functions:
``add_arguments(parser)`` and ``run(args) -> int``. Only modules that exist are listed, so
``plot-train --help`` shows the subcommands that exist and no others; a module is imported only
when its subcommand runs, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

# (name, module, one-line help). Order is the order of a user's work.
SUBCOMMANDS: list[tuple[str, str, str]] = [
    ("demo", "plot_train.demo", "end-to-end demo on the built-in synthetic world"),
    ("synth", "plot_train.data.synthetic.command", "write a synthetic driving world in KITTI layouts"),
    ("label", "plot_train.plot.command", "run PLOT on video windows and write KITTI pseudo-labels"),
    ("view", "plot_train.plot.command_view", "a Rerun recording (.rrd) of a finished label run"),
    ("train", "plot_train.train.command_train", "train the MonoDETR-style detector (--pseudo plot|gt|DIR)"),
    ("predict", "plot_train.train.command_predict", "write KITTI predictions of a trained detector"),
    ("selftrain", "plot_train.train.command_selftrain", "self-training rounds on PLOT labels"),
    ("standalone", "plot_train.train.command_standalone", "raw PLOT labels vs the trained detector"),
    ("evaluate", "plot_train.eval.command", "KITTI AP, label accuracy and tracking consistency"),
    ("ablate", "plot_train.ablate", "the paper's ablation tables on the synthetic bench"),
]


def available_subcommands() -> list[tuple[str, str, str]]:
    """The subcommands whose modules are installed."""
    out = []
    for name, module, help_text in SUBCOMMANDS:
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:
            found = False
        if found:
            out.append((name, module, help_text))
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="plot-train",
        description="PLOT pseudo-labels from monocular video, and a 3D detector trained on them.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module, help_text in available_subcommands():
        sp = sub.add_parser(name, help=help_text, description=help_text)
        sp.set_defaults(_module=module)
        # Argument definitions are light; the work itself is imported in run().
        importlib.import_module(module).add_arguments(sp)
    return parser


# Errors a user can fix (a missing file, a malformed line, a bad value): one line naming the file and
# field, not a traceback. PLOT_TRAIN_DEBUG=1 shows the traceback.
USER_ERRORS = (OSError, ValueError, KeyError)


def main(argv: list[str] | None = None) -> int:
    import os

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 0
    module = importlib.import_module(args._module)
    try:
        return int(module.run(args) or 0)
    except USER_ERRORS as exc:
        if os.environ.get("PLOT_TRAIN_DEBUG"):
            raise
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"plot-train {args.command}: error: {msg} ({type(exc).__name__}; PLOT_TRAIN_DEBUG=1 for the traceback)",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
