"""The ``pedcert posture`` command.

::

    pedcert posture --posture THUMS:3 -o posture.json [--landmarks-csv landmarks.csv] [--plot posture.png]
    pedcert posture --model THUMS --id 3 ...    # the same row, older spelling
    pedcert posture --all -o postures/          # all 14 rows of the table, one line of worst residuals each
    pedcert posture --targets mine.csv -o out   # a user's table with the same columns (mm, deg)

Options ``--stature-m`` and ``--mass-kg`` rescale the model through example-robot-data-loaders; ``--fix-scale
GROUP=FACTOR`` holds a segment-length factor, ``--no-scaling`` holds them all at 1.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pedcert.posture.errors import PostureInputError, PostureSolverError, TargetsNotMetError
from pedcert.posture.pedestrian import SCALE_GROUPS, Pedestrian
from pedcert.posture.plot import plot_posture
from pedcert.posture.solver import SolverOptions, solve_posture
from pedcert.posture.targets import (
    PostureTargets,
    parse_posture_id,
    posture_table,
    posture_targets,
    read_targets_csv,
)

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``pedcert posture`` to the ``pedcert`` command line."""
    parser = subparsers.add_parser(
        "posture",
        help="position the pedestrian to a posture-table row by inverse kinematics",
        description="Solve the pedestrian's posture (free-flyer, 36 joint angles, segment-length factors) so "
        "that every target of a posture-table row is met (procedure section 3). Prints requested, achieved "
        "and residual of every target. Lengths in mm, angles in deg.",
    )
    which = parser.add_mutually_exclusive_group()
    which.add_argument(
        "--posture", metavar="MODEL:ID", help="posture-table row, as in every command (default THUMS:3)"
    )
    which.add_argument("--id", type=int, metavar="N", help="posture number in the table (with --model)")
    which.add_argument("--all", action="store_true", help="solve every row of the embedded table (14)")
    which.add_argument("--targets", type=Path, metavar="CSV", help="your own rows, columns of postures.csv")
    parser.add_argument(
        "--model", default=None, help="table rows of THUMS (default) or GHBMC (with --id or --all)"
    )
    parser.add_argument("--stature-m", type=float, metavar="M", help="rescale the pedestrian to this stature")
    parser.add_argument("--mass-kg", type=float, metavar="KG", help="rescale the pedestrian to this mass")
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="PATH",
        help="JSON file for one row (default posture.json); folder for several rows (default postures/)",
    )
    parser.add_argument(
        "--landmarks-csv", type=Path, metavar="CSV", help="landmark target list [mm] (one row)"
    )
    parser.add_argument("--plot", type=Path, metavar="PNG", help="side and front views (one row)")
    parser.add_argument(
        "--fix-scale",
        action="append",
        default=[],
        metavar="GROUP=FACTOR",
        help=f"hold a segment-length factor, groups {', '.join(SCALE_GROUPS)} (repeatable)",
    )
    parser.add_argument("--no-scaling", action="store_true", help="hold every segment-length factor at 1")
    parser.add_argument("--tolerance-mm", type=float, default=2.0, metavar="MM", help="length tolerance (2)")
    parser.add_argument(
        "--tolerance-deg", type=float, default=0.5, metavar="DEG", help="angle tolerance (0.5)"
    )
    parser.set_defaults(handler=_run)


def _fixed_scales(args: argparse.Namespace) -> dict[str, float]:
    fixed = dict.fromkeys(SCALE_GROUPS, 1.0) if args.no_scaling else {}
    for item in args.fix_scale:
        group, sep, value = item.partition("=")
        try:
            factor = float(value)
        except ValueError:
            factor = None
        if not sep or group not in SCALE_GROUPS or factor is None:
            raise PostureInputError(
                f"--fix-scale {item!r}: expected GROUP=FACTOR with GROUP one of {list(SCALE_GROUPS)}, "
                "e.g. --fix-scale thigh=1.0"
            )
        fixed[group] = factor
    return fixed


def _rows(args: argparse.Namespace) -> tuple[PostureTargets, ...]:
    if args.posture is not None and args.model is not None:
        raise PostureInputError(
            f"--posture {args.posture} already names the model: drop --model {args.model}"
        )
    if args.all:
        rows = posture_table()
        return rows if args.model is None else tuple(r for r in rows if r.model.upper() == args.model.upper())
    if args.targets is not None:
        return read_targets_csv(args.targets)
    if args.posture is not None:
        return (posture_targets(*parse_posture_id(args.posture)),)
    return (posture_targets(args.model or "THUMS", 3 if args.id is None else args.id),)


def _stem(targets: PostureTargets, index: int) -> str:
    number = targets.posture_id if targets.posture_id is not None else index + 1
    return f"{targets.model}_{number:02d}".replace(" ", "_")


def _run(args: argparse.Namespace) -> int:
    rows = _rows(args)
    pedestrian = Pedestrian.load(args.stature_m, args.mass_kg)
    options = SolverOptions(tolerance_mm=args.tolerance_mm, tolerance_deg=args.tolerance_deg)
    fixed = _fixed_scales(args)
    if len(rows) == 1:
        result = solve_posture(rows[0], pedestrian, fixed_scale_factors=fixed, options=options)
        print(result.table())
        out = result.save_json(args.output or Path("posture.json"))
        written = [str(out)]
        if args.landmarks_csv is not None:
            written.append(str(result.save_landmarks_csv(args.landmarks_csv)))
        if args.plot is not None:
            import matplotlib.pyplot as plt

            plt.close(plot_posture(result, args.plot))
            written.append(str(args.plot))
        print("wrote " + ", ".join(written))
        return 0
    if args.landmarks_csv is not None or args.plot is not None:
        raise PostureInputError(
            "--landmarks-csv and --plot name one file; with several rows each row's JSON and landmarks CSV "
            "are written into the output folder"
        )
    folder = args.output or Path("postures")
    header = (
        f"{'row':<18} {'worst mm':>9} {'worst deg':>9} {'iter':>5} {'ms':>6}  scale factors / missed targets"
    )
    print(header)
    print("-" * len(header))
    failed = []
    for index, row in enumerate(rows):
        try:
            result = solve_posture(row, pedestrian, fixed_scale_factors=fixed, options=options)
            status = " ".join(f"{k} {v:.3f}" for k, v in result.scale_factors.items())
        except TargetsNotMetError as error:
            result = error.result
            status = "MISSED " + ", ".join(
                f"{name} by {abs(res):.2f}" for name, (_, _, res) in error.shortfalls.items()
            )
            failed.append(row.label)
        stem = _stem(row, index)
        result.save_json(folder / f"{stem}.json")
        result.save_landmarks_csv(folder / f"{stem}_landmarks.csv")
        print(
            f"{row.label:<18} {result.worst_length_mm:>9.3f} {result.worst_angle_deg:>9.3f} "
            f"{result.iterations:>5d} {result.wall_time_s * 1000:>6.0f}  {status}"
        )
    print(f"wrote {len(rows)} postures (JSON and landmarks CSV) into {folder}")
    if failed:
        raise PostureSolverError(f"{len(failed)} of {len(rows)} rows missed targets: {', '.join(failed)}")
    return 0
