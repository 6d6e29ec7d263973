"""The procedure commands: ``pedcert matrix``, ``sensitivity``, ``compare``, ``uncertainty``; the demo report.

Every multi-case command runs its cases through :mod:`pedcert.impact.sweep`: a local process pool on all
cores (``--workers N`` to change), or a Dask cluster with ``--scheduler tcp://HOST:PORT``. Rerunning a command
on the same output folder skips the finished cases; a damaged case folder (corrupt ``case.json`` or
``summary.json``, missing ``run.npz``) is computed again, like a failed case, with one
``pedcert: warning: ...`` line naming it. Exit code 0 when every case ran, 1 when some failed (they are
listed), 2 for bad input (options, posture or vehicle files, folders that ``load_matrix`` or ``compare``
cannot read), checked before any case runs where possible, one line naming the input and the fix.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

__all__ = ["demo", "register"]

#: The demo's load-case matrix (all four vehicles at the procedure's three speeds).
DEMO_VEHICLES: tuple[str, ...] = ("FC", "MPV", "RDS", "SUV")
DEMO_SPEEDS_KMH: tuple[float, ...] = (30.0, 40.0, 50.0)
#: Settings of the demo's cases (None: procedure section 4 defaults, full 250 ms runs).
DEMO_SETTINGS: Any = None
#: Procedure section 6: full-FE HCT [ms] of THUMS, posture 3, friction 0.3, family car (the calibration data).
REFERENCE_HCT_MS = {("FC", 30.0): 173.3, ("FC", 40.0): 139.0, ("FC", 50.0): 115.0}


def _add_case_options(parser: argparse.ArgumentParser, *, posture: bool = True) -> None:
    group = parser.add_argument_group("case settings (procedure section 4 defaults)")
    if posture:
        group.add_argument("--model", default="THUMS", help="posture-table model (default THUMS)")
        group.add_argument("--posture", type=int, default=3, help="posture-table row (default 3)")
        group.add_argument("--posture-file", help="a solved posture (JSON of 'pedcert posture') instead")
    group.add_argument("--vehicle-file", help="a TOML file of GV profiles (schema of gv_profiles.toml)")
    group.add_argument(
        "--friction", type=float, default=0.3, help="pedestrian-vehicle friction (default 0.3)"
    )
    group.add_argument("--ground-friction", type=float, default=0.3, help="pedestrian-ground friction (0.3)")
    group.add_argument("--t-end-ms", type=float, default=250.0, help="simulated time [ms] (default 250)")
    group.add_argument("--dt-ms", type=float, default=None, help="time step [ms] (default: the integrator's)")
    group.add_argument(
        "--stop-after-head-impact-ms",
        type=float,
        default=None,
        help="end each run this long [ms] after the first head contact (faster HCT-only studies)",
    )
    run = parser.add_argument_group("execution")
    run.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    run.add_argument("--scheduler", help="run on a Dask cluster: tcp://HOST:PORT of its scheduler")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")


def _posture(args: argparse.Namespace) -> Any:
    from pedcert.impact.matrix import PostureSpec

    if getattr(args, "posture_file", None):
        return PostureSpec.from_file(args.posture_file)
    return PostureSpec(args.model, args.posture)


def _case_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    from pedcert.impact.errors import ImpactInputError
    from pedcert.impact.matrix import CaseSettings

    options = {}
    stop_ms = args.stop_after_head_impact_ms
    if stop_ms is not None and not (math.isfinite(stop_ms) and stop_ms >= 0):
        raise ImpactInputError(
            f"--stop-after-head-impact-ms {stop_ms:g} must be >= 0 [ms], e.g. 5 (HCT is complete then)"
        )
    if args.stop_after_head_impact_ms is not None:
        options["stop_after_head_impact"] = 1e-3 * args.stop_after_head_impact_ms
    settings = CaseSettings(
        args.vehicle_file, args.friction, args.ground_friction, args.t_end_ms, args.dt_ms, options
    )
    return {
        "settings": settings,
        "scheduler": args.scheduler,
        "workers": args.workers,
        "progress": not args.no_progress,
    }


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Show the sweep's warnings (a damaged case folder computed again) as one line each on stderr."""
    from pedcert.impact.sweep import DamagedCaseWarning

    def show(message: Any, category: Any, *_: Any, **__: Any) -> None:
        print(f"pedcert: warning: {' '.join(str(message).split())}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.simplefilter("always", DamagedCaseWarning)
        previous, warnings.showwarning = warnings.showwarning, show
        try:
            yield
        finally:
            warnings.showwarning = previous


def _with_warnings(handler: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    @functools.wraps(handler)
    def run(args: argparse.Namespace) -> int:
        with _one_line_warnings():
            return handler(args)

    return run


def _finish(sweep: Any, outputs: str) -> int:
    print(sweep.summary())
    print(outputs)
    return 1 if sweep.failures else 0


def _run_matrix(args: argparse.Namespace) -> int:
    from pedcert.impact.matrix import run_matrix

    result = run_matrix(
        args.output,
        vehicles=args.vehicles,
        speeds_kmh=args.speeds_kmh,
        posture=_posture(args),
        **_case_kwargs(args),
    )
    print(result.table().markdown())
    return _finish(
        result.sweep, f"matrix.csv, matrix.md, hct_vs_speed.png, trajectories.png in {args.output}"
    )


def _run_sensitivity(args: argparse.Namespace) -> int:
    from pedcert.impact.sensitivity import parse_variation, run_sensitivity

    variations = [parse_variation(text) for text in args.vary]
    result = run_sensitivity(
        args.output,
        variations,
        vehicle=args.vehicle,
        speed_kmh=args.speed_kmh,
        posture=_posture(args),
        **_case_kwargs(args),
    )
    print(result.table().markdown())
    return _finish(
        result.sweep, f"sensitivity.csv, sensitivity.md, hct_bars.png, trajectories_*.png in {args.output}"
    )


def _run_uncertainty(args: argparse.Namespace) -> int:
    from pedcert.impact.uncertainty import run_uncertainty

    result = run_uncertainty(
        args.output,
        args.n,
        vehicle=args.vehicle,
        speed_kmh=args.speed_kmh,
        posture=_posture(args),
        seed=args.seed,
        **_case_kwargs(args),
    )
    print(result.distribution.line())
    return _finish(result.sweep, f"uncertainty.csv, uncertainty.json, hct_histogram.png in {args.output}")


def _run_compare(args: argparse.Namespace) -> int:
    from pedcert.impact.compare import compare_sources, comparison_table

    comparisons = compare_sources(
        args.reference, args.other, args.output, rate=not args.no_iso, align_on_contact=args.align_on_contact
    )
    for comparison in comparisons.values():
        print("\n".join(comparison.lines()))
    print(comparison_table(comparisons).markdown())
    print(f"comparison.json, comparison.md, overlay_*.png in {args.output}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``matrix``, ``sensitivity``, ``compare`` and ``uncertainty`` to the ``pedcert`` command line."""
    from pedcert.impact.matrix import SPEEDS_KMH, VEHICLES

    matrix = subparsers.add_parser(
        "matrix",
        help="load-case matrix: every vehicle at every speed (HCT, head WAD, head impact speed)",
        description="Run the load-case matrix (procedure section 4): table (CSV, Markdown) of HCT, head WAD "
        "and head impact speed per vehicle and speed, HCT against speed, grid of trajectories. Resumable.",
    )
    matrix.add_argument("--vehicles", nargs="+", default=list(VEHICLES), help="categories (default all four)")
    matrix.add_argument(
        "--speeds-kmh",
        nargs="+",
        type=float,
        default=list(SPEEDS_KMH),
        help="speeds [km/h] (default 30 40 50)",
    )
    matrix.add_argument("-o", "--output", default="matrix", help="output folder (default matrix/)")
    _add_case_options(matrix)
    matrix.set_defaults(handler=_with_warnings(_run_matrix))

    sensitivity = subparsers.add_parser(
        "sensitivity",
        help="sensitivity study: HCT and trajectories when one setting at a time varies",
        description="Vary one setting at a time about a baseline case. --vary NAME=VALUES, repeatable: "
        "posture=THUMS:1-11, friction=0.2,0.3,0.4,0.5, ground-friction=0.3,0.6,0.9, dt-ms=0.1,0.05, "
        "option.<simulate keyword>=v1,v2.",
    )
    sensitivity.add_argument("--vehicle", default="FC", help="vehicle category (default FC)")
    sensitivity.add_argument("--speed-kmh", type=float, default=40.0, help="impact speed [km/h] (default 40)")
    sensitivity.add_argument(
        "--vary", action="append", required=True, metavar="NAME=VALUES", help="what varies"
    )
    sensitivity.add_argument(
        "-o", "--output", default="sensitivity", help="output folder (default sensitivity/)"
    )
    _add_case_options(sensitivity)
    sensitivity.set_defaults(handler=_with_warnings(_run_sensitivity))

    compare = subparsers.add_parser(
        "compare",
        help="objective comparison of two models (HCT, head position vs SAE J2868, ISO/TS 18571)",
        description="Compare B against the reference A. Each is a pedcert run folder, a matrix folder, an FE "
        "result CSV (schema in pedcert.impact.compare) or a folder of CSVs named by case (FC_40kmh.csv).",
    )
    compare.add_argument("reference", help="reference model A (run folder, matrix folder or CSV)")
    compare.add_argument("other", help="model B, compared against A")
    compare.add_argument("-o", "--output", default="compare", help="output folder (default compare/)")
    compare.add_argument("--no-iso", action="store_true", help="skip the ISO/TS 18571 ratings (faster)")
    compare.add_argument(
        "--align-on-contact",
        action="store_true",
        help="shift B in time so that its first bumper contact falls on A's (FE clocks that start earlier)",
    )
    compare.set_defaults(handler=_run_compare)

    uncertainty = subparsers.add_parser(
        "uncertainty",
        help="HCT distribution over postures sampled within the procedure's tolerances",
        description="Sample postures about the row (heel-to-heel 300-320 mm with the thigh angles following, "
        "knee and arm angles +/- 2 deg), solve and simulate each, report HCT mean, SD and 5-95 %% range with "
        "a histogram. Resumable.",
    )
    uncertainty.add_argument("--vehicle", default="FC", help="vehicle category (default FC)")
    uncertainty.add_argument("--speed-kmh", type=float, default=40.0, help="impact speed [km/h] (default 40)")
    uncertainty.add_argument("--n", type=int, default=200, help="number of sampled postures (default 200)")
    uncertainty.add_argument("--seed", type=int, default=0, help="seed of the Latin hypercube (default 0)")
    uncertainty.add_argument(
        "-o", "--output", default="uncertainty", help="output folder (default uncertainty/)"
    )
    _add_case_options(uncertainty)
    uncertainty.set_defaults(handler=_with_warnings(_run_uncertainty))


# ----------------------------------------------------------------------------------------------------------
# pedcert demo: the load-case matrix and the report
# ----------------------------------------------------------------------------------------------------------


def _step_images(out_dir: Path, exclude: Path) -> dict[str, list[Path]]:
    """PNGs the earlier demo steps wrote, by step: in a folder named after it or with its name in the file."""
    steps = {"corridors": ("corridor", "foam", "fit"), "posture": ("posture",), "impact": ("impact", "run")}
    found: dict[str, list[Path]] = {step: [] for step in (*steps, "other")}
    for path in sorted(out_dir.rglob("*.png")):
        if path.name.startswith(".") or exclude in path.parents:
            continue
        parts = [p.lower() for p in path.relative_to(out_dir).parts]
        step = next(
            (s for s, keys in steps.items() if any(k in part for part in parts for k in keys)), "other"
        )
        found[step].append(path)
    return found


def _foam_table(fits: Any) -> Any:
    from pedcert.impact.report import Table

    rows = []
    for region, fit in dict(fits).items():
        p = fit.parameters
        rows.append(
            (
                region,
                p.density,
                1e3 * p.thickness,
                1e-3 * p.t1,
                1e-3 * p.t2,
                1e-3 * p.t3,
                p.e1,
                p.e2,
                p.absorption,
                1e3 * p.offset,
            )
        )
    columns = (
        "region",
        "density_kg_m3",
        "thickness_mm",
        "t1_kPa",
        "t2_kPa",
        "t3_kPa",
        "e1",
        "e2",
        "absorption",
        "offset_mm",
    )
    return Table(columns, rows, caption="fitted GV foam parameters (corridors step)", digits=3)


def demo(out_dir: Path, context: dict[str, object]) -> str:
    """Run the 12-case load-case matrix and write the self-contained ``out/report.html``.

    Reuses the posture of the posture step (``context["posture"]``, else THUMS posture 3) and shows the
    corridor fits (``context["foam_fits"]`` and the corridors step's plots), the posture figure, the HCT table
    against the calibration reference and the trajectory plots. Cases run on the local process pool.
    """
    from pedcert.impact.matrix import PostureSpec, run_matrix
    from pedcert.impact.report import Image, Section, Table, Text, write_report

    out_dir = Path(out_dir)
    start = time.perf_counter()
    posture = context.get("posture")
    spec = PostureSpec.from_result(posture) if posture is not None else PostureSpec()
    matrix_dir = out_dir / "matrix"
    matrix = run_matrix(
        matrix_dir,
        vehicles=DEMO_VEHICLES,
        speeds_kmh=DEMO_SPEEDS_KMH,
        posture=spec,
        settings=DEMO_SETTINGS,
        mismatch="recompute",
        workers=os.cpu_count(),
        progress=False,
    )
    context["matrix"] = matrix
    matrix_time = time.perf_counter() - start

    sections = []
    ok = [r for r in matrix.rows if r.hct_ms is not None]
    intro = (
        f"The whole procedure on the embedded data: demo-fleet stiffness corridors and GV foam fit, the "
        f"{spec.label} posture by inverse kinematics, and the load-case matrix of {len(matrix.rows)} cases "
        f"({len(ok)} with head impact) run on {matrix.sweep.executor} in {matrix_time:.1f} s. "
        "Units: mm, ms, km/h."
    )
    sections.append(Section("Summary", [Text(intro)]))

    corridor_blocks: list[Any] = []
    if context.get("foam_fits"):
        corridor_blocks.append(_foam_table(context["foam_fits"]))
    images = _step_images(out_dir, matrix_dir)
    for path in images["corridors"]:
        corridor_blocks.append(Image.from_file(path, f"corridors: {path.stem.replace('_', ' ')}"))
    if not corridor_blocks:
        corridor_blocks.append(Text("The corridors step wrote no plots in this run.", css_class="warn"))
    sections.append(Section("Stiffness corridors and GV foam fit", corridor_blocks))

    posture_blocks: list[Any] = [Text(f"Posture {spec.label}.")]
    if posture is not None and hasattr(posture, "table"):
        posture_blocks.append(Text(str(posture.table()), preformatted=True))
    for path in images["posture"]:
        posture_blocks.append(Image.from_file(path, f"posture: {path.stem.replace('_', ' ')}"))
    sections.append(Section("Posture", posture_blocks))

    reference_rows = []
    for row in matrix.rows:
        reference = REFERENCE_HCT_MS.get((row.vehicle, row.speed_kmh))
        if reference is not None:
            delta = None if row.hct_ms is None else 100.0 * (row.hct_ms - reference) / reference
            reference_rows.append((row.vehicle, row.speed_kmh, row.hct_ms, reference, delta))
    matrix_blocks: list[Any] = [matrix.table()]
    if reference_rows:
        matrix_blocks.append(
            Table(
                ("vehicle", "speed_kmh", "hct_ms", "reference_hct_ms", "difference_percent"),
                reference_rows,
                caption="against the full-FE THUMS HCT of procedure section 6 (the calibration data)",
            )
        )
    matrix_blocks.append(Image.from_file(matrix_dir / "hct_vs_speed.png", "HCT against impact speed"))
    matrix_blocks.append(Image.from_file(matrix_dir / "trajectories.png", "sensor trajectories per case"))
    sections.append(Section("Load-case matrix", matrix_blocks))

    if images["impact"]:
        blocks = [Image.from_file(p, p.stem.replace("_", " ")) for p in images["impact"]]
        sections.append(Section("Single run: FC at 40 km/h", blocks))
    if images["other"]:
        blocks = [Image.from_file(p, str(p.relative_to(out_dir))) for p in images["other"]]
        sections.append(Section("Further plots of the demo", blocks))
    if matrix.sweep.failures:
        sections.append(Section("Failures", [Text(matrix.sweep.summary(), css_class="warn")]))
    report = write_report(
        out_dir / "report.html", "pedcert: pedestrian HBM certification procedure", sections
    )
    failed = f", {len(matrix.sweep.failures)} failed" if matrix.sweep.failures else ""
    return f"{len(ok)} of {len(matrix.rows)} load cases with head impact{failed}; report: {report.resolve()}"
