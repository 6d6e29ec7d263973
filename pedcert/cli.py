"""The ``pedcert`` command line.

Each subsystem registers its own subcommands: a subsystem's ``cli`` module defines
``register(subparsers) -> None``, which adds its parsers and sets ``handler`` (a function of the parsed
arguments returning the exit code) with ``set_defaults``. This module only assembles them, runs the demo
steps in order, and turns errors into one line on stderr:

- a :class:`~pedcert.errors.PedcertError` (bad input, failed solve) prints ``pedcert: error: <message>`` and
  exits with code 2; ``--debug`` shows the traceback instead;
- a usage error (unknown option, missing argument) prints one line and exits with code 2;
- Ctrl-C exits with code 130.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

from pedcert import __version__
from pedcert.errors import PedcertError

__all__ = ["DEMO_PLAN", "SUBSYSTEM_CLIS", "DemoStep", "build_parser", "main"]

#: Modules that register subcommands, in the order they appear in ``pedcert --help``.
SUBSYSTEM_CLIS: tuple[str, ...] = (
    "pedcert.corridors.cli",
    "pedcert.posture.cli",
    "pedcert.impact.cli",
    "pedcert.impact.procedure_cli",
)


@dataclass(frozen=True)
class DemoStep:
    """One step of ``pedcert demo``: ``module.function(out_dir, context) -> str`` (a one-line summary).

    ``context`` is a dict the steps share, so a later step can reuse what an earlier one computed.
    """

    name: str
    module: str
    function: str
    description: str

    def load(self) -> Callable[[Path, dict[str, object]], str] | None:
        """Return the step's function, or None while the module or function behind it does not exist."""
        if importlib.util.find_spec(self.module.rsplit(".", 1)[0]) is None:
            return None
        if importlib.util.find_spec(self.module) is None:
            return None
        return getattr(importlib.import_module(self.module), self.function, None)


#: The whole procedure on the embedded data, in order.
DEMO_PLAN: tuple[DemoStep, ...] = (
    DemoStep(
        "corridors",
        "pedcert.corridors.cli",
        "demo",
        "synthetic demo fleet -> stiffness corridors -> GV foam fit -> plots and LS-DYNA .k",
    ),
    DemoStep("posture", "pedcert.posture.cli", "demo", "THUMS posture 3 by inverse kinematics"),
    DemoStep("impact", "pedcert.impact.cli", "demo", "FC at 40 km/h: HCT, trajectories, contact forces"),
    DemoStep(
        "report",
        "pedcert.impact.procedure_cli",
        "demo",
        "12-case load-case matrix and the self-contained out/report.html",
    ),
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _run_demo(args: argparse.Namespace) -> int:
    out_dir = Path(args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    context: dict[str, object] = {}
    missing = []
    for step in DEMO_PLAN:
        function = step.load()
        if function is None:
            print(f"[{step.name}] not built yet: {step.description}")
            missing.append(step.name)
            continue
        start = time.perf_counter()
        summary = function(out_dir, context)
        print(f"[{step.name}] {summary} ({time.perf_counter() - start:.1f} s)")
    built = len(DEMO_PLAN) - len(missing)
    print(f"demo: {built} of {len(DEMO_PLAN)} steps ran, outputs in {out_dir.resolve()}")
    if missing:
        print(f"demo: steps not built yet: {', '.join(missing)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Build the ``pedcert`` parser with the subcommands of every subsystem that is installed."""
    parser = _Parser(
        prog="pedcert",
        description="Euro NCAP pedestrian human-body-model certification procedure "
        "(stiffness corridors, posture, impact). SI units inside; units at the edges are in option names.",
    )
    parser.add_argument("--version", action="version", version=f"pedcert {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    subparsers = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND")
    demo = subparsers.add_parser(
        "demo",
        help="run the whole procedure on the embedded data and write the outputs",
        description="Run every built step of the procedure on the embedded default data: "
        + "; ".join(f"{s.name}: {s.description}" for s in DEMO_PLAN),
    )
    demo.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    demo.set_defaults(handler=_run_demo)
    for module_name in SUBSYSTEM_CLIS:
        if importlib.util.find_spec(module_name) is None:
            continue
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with ``argv`` (default: ``sys.argv[1:]``) and return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.handler(args) or 0)
    except PedcertError as error:
        if args.debug:
            raise
        message = " ".join(str(error).split())
        print(f"pedcert: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pedcert: interrupted", file=sys.stderr)
        return 130
