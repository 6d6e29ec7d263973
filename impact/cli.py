"""``pedcert impact``: one impact run from the command line, and the impact step of ``pedcert demo``.

::

    pedcert impact --vehicle FC --speed-kmh 40 [--posture THUMS:3 | --posture-file posture.json]
                   [--vehicle-file gv.toml] [--foam-fit REGION=fit.json ...] [--friction 0.3]
                   [--ground-friction 0.3] [--t-end-ms 250] [--dt-ms 0.2] -o run/ [--plot] [--animate]
                   [--isomme | --no-isomme]

prints HCT, head WAD and head impact speed and writes the run folder (schema: :mod:`pedcert.impact.result`),
with ``trajectories.png`` and ``contact_forces.png`` (``--plot``), ``animation.gif`` (``--animate``) and the
ISO-MME data set ``isomme/`` (by default when ``pyisomme`` is installed; ``--isomme`` insists on it).
"""

from __future__ import annotations

import argparse
import importlib.util
import warnings
from pathlib import Path
from typing import Any

from pedcert.impact.errors import ImpactInputError
from pedcert.impact.isomme import INSTALL_LINE, write_isomme
from pedcert.impact.plots import animate_run, plot_contact_forces, plot_trajectories
from pedcert.impact.result import ImpactResult
from pedcert.impact.simulation import HeadImpactWarning, simulate
from pedcert.impact.vehicle import CATEGORIES, FOAM_REGIONS, GenericVehicle

__all__ = ["demo", "register", "result_lines"]


def _parse_posture(spec: str) -> tuple[str, int]:
    model, sep, number = spec.partition(":")
    if not sep or not number.strip().isdigit():
        raise ImpactInputError(f"--posture {spec!r} must be MODEL:NUMBER, e.g. THUMS:3 or GHBMC:1")
    return model.strip(), int(number)


def _posture(args: argparse.Namespace) -> Any:
    from pedcert.posture import load_posture, posture_targets, solve_posture

    if args.posture_file is not None:
        return load_posture(args.posture_file)
    model, number = _parse_posture(args.posture)
    return solve_posture(posture_targets(model, number))


def _vehicle(args: argparse.Namespace) -> GenericVehicle:
    vehicle = (
        GenericVehicle.from_toml(args.vehicle_file, args.vehicle)
        if args.vehicle_file is not None
        else GenericVehicle.load(args.vehicle)
    )
    if args.foam_fit:
        from pedcert.corridors import load_fit

        fits = {}
        for item in args.foam_fit:
            region, sep, path = item.partition("=")
            if not sep or region not in FOAM_REGIONS:
                raise ImpactInputError(
                    f"--foam-fit {item!r} must be REGION=fit.json, REGION one of {', '.join(FOAM_REGIONS)}"
                )
            fits[region] = load_fit(path)
        vehicle = vehicle.with_foam(fits)
    return vehicle


def result_lines(result: ImpactResult) -> list[str]:
    """Human-readable lines: HCT (C, H), head WAD and head impact speed, energy balance, wall time."""
    head = (
        f"HCT {result.hct * 1e3:.1f} ms (C {result.c_time * 1e3:.1f} ms, H {result.h_time * 1e3:.1f} ms; "
        f"H from head acceleration {result.h_time_acceleration * 1e3:.1f} ms)"
        if result.hct is not None
        else f"no head impact within {result.t_end * 1e3:.0f} ms (no HCT)"
    )
    lines = [f"{result.vehicle} {result.speed * 3.6:.1f} km/h, posture {result.posture}: {head}"]
    if result.head_wad is not None:
        lines.append(
            f"head WAD {result.head_wad * 1e3:.0f} mm, "
            f"head impact speed {result.head_impact_speed * 3.6:.1f} km/h "
            f"(normal {result.head_impact_normal_speed * 3.6:.1f} km/h)"
        )
    lines.append(
        f"energy balance error {result.energy_balance_error:.1f} J "
        f"({100 * result.energy_error_fraction:.2f} % of "
        f"{result.pedestrian_relative_energy:.0f} J); {result.steps} steps of {result.dt * 1e3:g} ms in "
        f"{result.wall_time:.2f} s"
    )
    return lines


def _write_outputs(
    result: ImpactResult, out: Path, plot: bool, animate: bool, isomme: bool | None
) -> list[str]:
    result.save(out)
    notes = []
    if plot:
        plot_trajectories(result, out / "trajectories.png")
        plot_contact_forces(result, out / "contact_forces.png")
    if animate:
        animate_run(result, out / "animation.gif")
    available = importlib.util.find_spec("pyisomme") is not None
    if isomme or (isomme is None and available):
        write_isomme(result, out / "isomme")
    elif isomme is None:
        notes.append(f"ISO-MME not written (pyisomme missing; install: {INSTALL_LINE})")
    return notes


def _handler(args: argparse.Namespace) -> int:
    if not args.speed_kmh > 0:
        raise ImpactInputError(f"--speed-kmh must be > 0, got {args.speed_kmh}")
    vehicle = _vehicle(args)
    posture = _posture(args)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HeadImpactWarning)
        result = simulate(
            vehicle,
            posture,
            args.speed_kmh / 3.6,
            friction=args.friction,
            ground_friction=args.ground_friction,
            t_end=args.t_end_ms * 1e-3,
            dt=None if args.dt_ms is None else args.dt_ms * 1e-3,
            posture_label=args.posture if args.posture_file is None else Path(args.posture_file).name,
        )
    out = Path(args.output)
    notes = _write_outputs(result, out, args.plot, args.animate, args.isomme)
    for line in [*result_lines(result), *result.warnings, *notes]:
        print(line)
    print(f"run folder: {out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``pedcert impact``."""
    parser = subparsers.add_parser(
        "impact",
        help="strike the positioned pedestrian with a generic vehicle: HCT, trajectories, contact forces",
        description=__doc__.split("::")[0].strip() if __doc__ else None,
    )
    parser.add_argument(
        "--vehicle", default="FC", help=f"vehicle category ({', '.join(CATEGORIES)}; default FC)"
    )
    parser.add_argument(
        "--vehicle-file", help="TOML file of the gv_profiles.toml schema (then --vehicle names its table)"
    )
    parser.add_argument("--speed-kmh", type=float, default=40.0, help="impact speed [km/h] (default 40)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--posture", default="THUMS:3", help="posture-table row MODEL:NUMBER (default THUMS:3)"
    )
    group.add_argument(
        "--posture-file", help="posture JSON written by pedcert posture (PostureResult.save_json)"
    )
    parser.add_argument(
        "--foam-fit",
        action="append",
        default=[],
        metavar="REGION=FIT.json",
        help="use a fitted foam for a region",
    )
    parser.add_argument(
        "--friction", type=float, default=0.3, help="friction pedestrian-vehicle (default 0.3)"
    )
    parser.add_argument(
        "--ground-friction", type=float, default=0.3, help="friction pedestrian-ground (default 0.3)"
    )
    parser.add_argument("--t-end-ms", type=float, default=250.0, help="simulated time [ms] (default 250)")
    parser.add_argument("--dt-ms", type=float, default=None, help="integrator time step [ms] (default 0.2)")
    parser.add_argument("-o", "--output", default="run", help="run folder (default: run)")
    parser.add_argument("--plot", action="store_true", help="write trajectories.png and contact_forces.png")
    parser.add_argument("--animate", action="store_true", help="write a side-view animation.gif")
    iso = parser.add_mutually_exclusive_group()
    iso.add_argument(
        "--isomme", dest="isomme", action="store_true", default=None, help="write ISO-MME (needs pyisomme)"
    )
    iso.add_argument("--no-isomme", dest="isomme", action="store_false", help="do not write ISO-MME")
    parser.set_defaults(handler=_handler)


def demo(out_dir: Path, context: dict[str, object]) -> str:
    """Demo step: FC at 40 km/h on the demo posture (THUMS posture 3), run folder and plots in out_dir."""
    posture = context.get("posture")
    if posture is None:
        from pedcert.posture import posture_targets, solve_posture

        posture = solve_posture(posture_targets("THUMS", 3))
        context["posture"] = posture
    vehicle = GenericVehicle.load("FC")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HeadImpactWarning)
        result = simulate(vehicle, posture, 40 / 3.6, posture_label="THUMS:3")
    out = Path(out_dir) / "impact_FC_40kmh"
    notes = _write_outputs(result, out, plot=True, animate=False, isomme=None)
    context["impact_run"] = result
    hct = "no head impact" if result.hct is None else f"HCT {result.hct * 1e3:.1f} ms"
    wad = "" if result.head_wad is None else f", head WAD {result.head_wad * 1e3:.0f} mm"
    note = f" ({notes[0].split(';')[0]})" if notes else ""
    return f"FC 40 km/h THUMS:3: {hct}{wad} -> {out}{note}"
