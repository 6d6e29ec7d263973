"""``pedcert demo``: the whole procedure on the embedded data, step by step, and its HTML report.

The steps run in the order of :data:`DEMO_PLAN`, each a function of one :class:`DemoContext`: it reads what
earlier steps left there (typed fields, not a dict with magic keys), writes its files into the output folder,
records its figures, and returns a one-line summary.

1. ``corridors``: the SYNTHETIC demo fleet -> stiffness corridors -> GV foam fit of every region with load
   cases -> ``corridors.csv``, ``fit_<region>.json``, ``corridors_fit.png``, ``gv_foam.k`` (LS-DYNA);
2. ``posture``: THUMS posture 3 by inverse kinematics -> ``posture.json``, ``posture_landmarks.csv``,
   ``posture.png``;
3. ``impact``: FC at 40 km/h on that posture -> ``impact_FC_40kmh/`` (run folder and plots);
4. ``report``: the load-case matrix (4 vehicles x 30/40/50 km/h) -> ``matrix/`` and ``report.html``.
"""

from __future__ import annotations

import importlib.util
import os
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt

from pedcert.corridors import (
    REGION_LOAD_CASES,
    REGIONS,
    SYNTHETIC_NOTE,
    FitResult,
    FoamParameters,
    build_corridors,
    demo_fleet_curves,
    fit_region,
    published_parameters,
    write_corridors_csv,
)
from pedcert.corridors.dyna import write_deck
from pedcert.corridors.plots import plot_corridors, save_figure
from pedcert.impact import (
    CATEGORIES,
    GenericVehicle,
    HeadImpactWarning,
    ImpactResult,
    reference_hct,
    simulate,
)
from pedcert.impact.cli import write_run_outputs
from pedcert.posture import PostureResult, posture_targets, solve_posture
from pedcert.posture.plot import plot_posture
from pedcert.procedure.cases import CaseSettings, PostureSpec
from pedcert.procedure.matrix import SPEEDS_KMH, MatrixResult, run_matrix
from pedcert.procedure.report import Block, Image, Section, Table, Text, write_report
from pedcert.procedure.sweep import ExecutionSettings

__all__ = ["DEMO_PLAN", "DemoContext", "DemoSettings", "DemoStep", "run_demo"]


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs: the matrix's vehicles and speeds, its case settings, where its cases run.

    Attributes
    ----------
    vehicles : tuple[str, ...]
        Vehicle categories of the matrix (default all four).
    speeds_kmh : tuple[float, ...]
        Impact speeds of the matrix [km/h] (default 30, 40, 50).
    matrix_settings : CaseSettings | None
        Case settings of the matrix (None: procedure section 4 defaults, full 250 ms runs).
    execution : ExecutionSettings
        Where the matrix cases run (default: a local pool on all cores, no progress bar).
    """

    vehicles: tuple[str, ...] = CATEGORIES
    speeds_kmh: tuple[float, ...] = SPEEDS_KMH
    matrix_settings: CaseSettings | None = None
    execution: ExecutionSettings = field(
        default_factory=lambda: ExecutionSettings(workers=os.cpu_count(), progress=False)
    )


@dataclass
class DemoContext:
    """What the demo steps share: the output folder, the settings, and what each step produced.

    Mutable on purpose: each step fills its own fields for the steps after it.

    Attributes
    ----------
    out_dir : pathlib.Path
        The demo's output folder.
    settings : DemoSettings
        What the demo runs.
    foam_fits : dict[str, FitResult]
        Corridors step: the fit of every region with load cases.
    foam_parameters : dict[str, FoamParameters]
        Corridors step: the foam of every region (the grill, without load cases, keeps its published set).
    posture : PostureResult | None
        Posture step: the solved posture.
    impact_run : ImpactResult | None
        Impact step: the FC 40 km/h run.
    matrix : MatrixResult | None
        Report step: the load-case matrix.
    figures : dict[str, list[tuple[pathlib.Path, str]]]
        Per step, the PNGs it wrote with their captions, for the report.
    skipped : list[str]
        What a step left out because an optional dependency is missing, with the extra that enables it
        (printed as one line and stated in the report).
    """

    out_dir: Path
    settings: DemoSettings = field(default_factory=DemoSettings)
    foam_fits: dict[str, FitResult] = field(default_factory=dict)
    foam_parameters: dict[str, FoamParameters] = field(default_factory=dict)
    posture: PostureResult | None = None
    impact_run: ImpactResult | None = None
    matrix: MatrixResult | None = None
    figures: dict[str, list[tuple[Path, str]]] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)

    def add_figure(self, step: str, path: Path, caption: str) -> None:
        """Record a PNG a step wrote, with the caption the report shows under it."""
        self.figures.setdefault(step, []).append((Path(path), caption))


@dataclass(frozen=True)
class DemoStep:
    """One step of ``pedcert demo``: ``run(context) -> one-line summary``."""

    name: str
    description: str
    run: Callable[[DemoContext], str]


def has_module(name: str) -> bool:
    """Tell whether an optional dependency is installed (``ansys.dyna.core``, ``pyisomme``)."""
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # a parent package is missing
        return False


def corridors_step(context: DemoContext) -> str:
    """Demo fleet -> corridors -> foam fits -> corridors CSV, fit JSONs, plot and the LS-DYNA deck."""
    out = context.out_dir
    curves = demo_fleet_curves()
    corridors = build_corridors(curves)
    write_corridors_csv(out / "corridors.csv", corridors, note=SYNTHETIC_NOTE)
    fits: dict[str, FitResult] = {}
    for region in REGIONS:
        if REGION_LOAD_CASES[region]:
            fits[region] = fit_region(region, corridors)
            fits[region].save_json(out / f"fit_{region}.json")
    figure = plot_corridors(corridors, curves, fits, title="GV foam fit to the SYNTHETIC demo fleet")
    save_figure(figure, out / "corridors_fit.png")
    context.add_figure(
        "corridors",
        out / "corridors_fit.png",
        "Impactor force against deflection: corridors (min/max) and median of the synthetic demo fleet, "
        "with the fitted GV layer model of each region",
    )
    parameters = {
        region: fits[region].parameters if region in fits else published_parameters(region)
        for region in REGIONS
    }
    if has_module("ansys.dyna.core"):
        write_deck([parameters[r] for r in REGIONS], out / "gv_foam.k")
        deck = "gv_foam.k"
    else:
        deck = "no gv_foam.k"
        context.skipped.append(
            "corridors: the LS-DYNA deck gv_foam.k was not written: it needs ansys-dyna-core "
            "(pip install 'pedcert[dyna]')"
        )
    context.foam_fits = fits
    context.foam_parameters = parameters
    worst = max(f.rms_relative for f in fits.values())
    inside = min(f.inside_fraction for f in fits.values())
    seconds = sum(f.wall_time for f in fits.values())
    return (
        f"{len(corridors)} corridors of the synthetic demo fleet, {len(fits)} regions fitted in "
        f"{seconds:.1f} s (worst RMS {worst:.1%} of peak, worst inside fraction {inside:.0%}); "
        f"{deck}, corridors_fit.png"
    )


def posture_step(context: DemoContext) -> str:
    """THUMS posture 3 by inverse kinematics -> posture JSON, landmarks CSV, side and front views."""
    out = context.out_dir
    result = solve_posture(posture_targets("THUMS", 3))
    result.save_json(out / "posture.json")
    result.save_landmarks_csv(out / "posture_landmarks.csv")
    plt.close(plot_posture(result, out / "posture.png"))
    context.add_figure(
        "posture", out / "posture.png", "THUMS posture 3: side and front views, targets annotated"
    )
    context.posture = result
    factors = ", ".join(f"{k} {v:.3f}" for k, v in result.scale_factors.items())
    return (
        f"THUMS posture 3: {len(result.residuals)} targets met (worst {result.worst_length_mm:.3f} mm, "
        f"{result.worst_angle_deg:.3f} deg), scale factors {factors} -> posture.json, posture.png"
    )


def impact_step(context: DemoContext) -> str:
    """FC at 40 km/h on the demo posture -> run folder with trajectories and contact-force plots."""
    posture = context.posture or solve_posture(posture_targets("THUMS", 3))
    context.posture = posture
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HeadImpactWarning)
        result = simulate(GenericVehicle.load("FC"), posture, 40 / 3.6, posture_label="THUMS:3")
    out = context.out_dir / "impact_FC_40kmh"
    notes = write_run_outputs(result, out, plot=True, animate=False, isomme=None)
    context.skipped += [f"impact: {note}" for note in notes]
    context.add_figure(
        "impact", out / "trajectories.png", "FC 40 km/h: sensor trajectories in the stationary-vehicle view"
    )
    context.add_figure(
        "impact",
        out / "contact_forces.png",
        "FC 40 km/h: contact forces per region (raw, one-step impulses of the rigid contacts; peaks depend "
        "on the time step) and head acceleration",
    )
    context.impact_run = result
    hct = "no head impact" if result.hct is None else f"HCT {result.hct * 1e3:.1f} ms"
    wad = "" if result.head_wad is None else f", head WAD {result.head_wad * 1e3:.0f} mm"
    note = f" ({notes[0].split(';')[0]})" if notes else ""
    return f"FC 40 km/h THUMS:3: {hct}{wad} -> {out}{note}"


def _foam_table(fits: dict[str, FitResult]) -> Table:
    rows = []
    for region, fit in fits.items():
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


def _reference_table(matrix: MatrixResult, model: str) -> Table | None:
    rows = []
    for row in matrix.rows:
        reference = reference_hct(model, row.vehicle, row.speed_kmh)
        if reference is not None:
            reference_ms = 1e3 * reference
            delta = None if row.hct_ms is None else 100.0 * (row.hct_ms - reference_ms) / reference_ms
            rows.append((row.vehicle, row.speed_kmh, row.hct_ms, reference_ms, delta))
    if not rows:
        return None
    return Table(
        ("vehicle", "speed_kmh", "hct_ms", "reference_hct_ms", "difference_percent"),
        rows,
        caption=f"against the full-FE {model} HCT of procedure section 6 (the calibration data)",
    )


def _images(context: DemoContext, step: str) -> list[Block]:
    return [
        Image.from_file(path, caption) for path, caption in context.figures.get(step, []) if path.is_file()
    ]


def report_step(context: DemoContext) -> str:
    """Run the load-case matrix, then write ``report.html`` with every step's tables and figures."""
    out = context.out_dir
    settings = context.settings
    start = time.perf_counter()
    spec = PostureSpec.from_result(context.posture) if context.posture is not None else PostureSpec()
    matrix = run_matrix(
        out / "matrix",
        vehicles=settings.vehicles,
        speeds_kmh=settings.speeds_kmh,
        posture=spec,
        settings=settings.matrix_settings,
        mismatch="recompute",
        execution=settings.execution,
    )
    context.matrix = matrix
    seconds = time.perf_counter() - start
    ok = [r for r in matrix.rows if r.hct_ms is not None]
    executor = matrix.sweep.executor if matrix.sweep is not None else "no executor"
    intro = (
        "The whole procedure on the embedded data: demo-fleet stiffness corridors and GV foam fit, the "
        f"{spec.label} posture by inverse kinematics, and the load-case matrix of {len(matrix.rows)} cases "
        f"({len(ok)} with head impact) run on {executor} in {seconds:.1f} s. Units: mm, ms, km/h."
    )
    summary_blocks: list[Block] = [Text(intro)]
    if context.skipped:
        summary_blocks.append(
            Text("Left out of this run: " + "; ".join(context.skipped) + ".", css_class="warn")
        )
    sections = [Section("Summary", summary_blocks)]
    corridor_blocks: list[Block] = [_foam_table(context.foam_fits)] if context.foam_fits else []
    corridor_blocks += _images(context, "corridors")
    if not corridor_blocks:
        corridor_blocks.append(Text("The corridors step wrote no results in this run.", css_class="warn"))
    sections.append(Section("Stiffness corridors and GV foam fit", corridor_blocks))
    posture_blocks: list[Block] = [Text(f"Posture {spec.label}.")]
    if context.posture is not None:
        posture_blocks.append(Text(str(context.posture.table()), preformatted=True))
    sections.append(Section("Posture", posture_blocks + _images(context, "posture")))
    matrix_blocks: list[Block] = [matrix.table()]
    reference = _reference_table(matrix, spec.model)
    if reference is not None:
        matrix_blocks.append(reference)
    matrix_blocks.append(Image.from_file(out / "matrix" / "hct_vs_speed.png", "HCT against impact speed"))
    matrix_blocks.append(
        Image.from_file(out / "matrix" / "trajectories.png", "sensor trajectories per case (HC red)")
    )
    sections.append(Section("Load-case matrix", matrix_blocks))
    impact_images = _images(context, "impact")
    if impact_images:
        sections.append(Section("Single run: FC at 40 km/h", impact_images))
    if matrix.sweep is not None and matrix.sweep.failures:
        sections.append(Section("Failures", [Text(matrix.sweep.summary(), css_class="warn")]))
    report = write_report(out / "report.html", "pedcert: pedestrian HBM certification procedure", sections)
    failed = matrix.sweep.failures if matrix.sweep is not None else ()
    failures = f", {len(failed)} failed" if failed else ""
    return (
        f"{len(ok)} of {len(matrix.rows)} load cases with head impact{failures}; report: {report.resolve()}"
    )


#: The whole procedure on the embedded data, in order.
DEMO_PLAN: tuple[DemoStep, ...] = (
    DemoStep(
        "corridors",
        "synthetic demo fleet -> stiffness corridors -> GV foam fit -> plots and LS-DYNA .k",
        corridors_step,
    ),
    DemoStep("posture", "THUMS posture 3 by inverse kinematics", posture_step),
    DemoStep("impact", "FC at 40 km/h: HCT, trajectories, contact forces", impact_step),
    DemoStep("report", "12-case load-case matrix and the self-contained out/report.html", report_step),
)


def run_demo(
    out_dir: str | os.PathLike[str],
    settings: DemoSettings | None = None,
    steps: Sequence[DemoStep] | None = None,
    context: DemoContext | None = None,
) -> Iterator[tuple[DemoStep, str, float]]:
    """Run the demo steps in order into ``out_dir``; yield (step, summary, wall time [s]) as each finishes.

    ``steps`` defaults to :data:`DEMO_PLAN`. The steps share ``context`` (a new one by default; pass your
    own to read what the steps produced, e.g. ``context.skipped``); a step's error stops the demo (the
    command line prints it as one line).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if context is None:
        context = DemoContext(out, settings or DemoSettings())
    for step in DEMO_PLAN if steps is None else steps:
        start = time.perf_counter()
        summary = step.run(context)
        yield step, summary, time.perf_counter() - start
