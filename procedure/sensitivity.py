"""Sensitivity study: HCT and trajectories when one setting at a time departs from the baseline case.

``--vary NAME=VALUES`` (repeatable) names what varies; every other setting stays at the baseline (one at a
time). Supported names and their values:

- ``posture=THUMS:1-11`` (also ``THUMS:1,3,5`` or ``GHBMC:1-3``): rows of the posture table;
- ``friction=0.2,0.3,0.4,0.5``: pedestrian-vehicle Coulomb friction [-];
- ``ground-friction=0.3,0.6,0.9``: pedestrian-ground friction [-];
- ``dt-ms=0.1,0.05``: the integrator's time step [ms] (numerical sensitivity);
- ``option.NAME=v1,v2``: any further keyword of :func:`pedcert.impact.simulate` (the contact-model variants
  the impact subsystem offers), values parsed as numbers, true/false, or kept as text.

Outputs in the study folder: ``sensitivity.csv`` and ``sensitivity.md`` (one row per case, with the HCT change
from the baseline), ``hct_bars.png`` (bar chart) and ``trajectories_<name>.png`` (head trajectory overlays per
varied setting); the run folders under ``cases/``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pedcert.atomic import atomic_path, write_text
from pedcert.impact.errors import ImpactInputError
from pedcert.impact.matrix import (
    CaseSettings,
    PostureSpec,
    _row_from_summary,
    case_key,
    check_options,
    impact_case,
    run_impact_sweep,
)
from pedcert.impact.sweep import Case, SweepResult

__all__ = ["SensitivityResult", "SensitivityRow", "Variation", "parse_variation", "run_sensitivity"]

SENSITIVITY_COLUMNS = (
    "parameter",
    "value",
    "hct_ms",
    "delta_hct_ms",
    "head_wad_mm",
    "head_impact_speed_kmh",
    "status",
)
_NUMERIC = {"friction": "friction", "ground-friction": "ground_friction", "dt-ms": "dt_ms"}


@dataclass(frozen=True)
class Variation:
    """One varied setting and its values.

    Attributes
    ----------
    name : str
        ``posture``, ``friction``, ``ground-friction``, ``dt-ms`` or ``option.<simulate keyword>``.
    values : tuple
        The values: :class:`~pedcert.impact.matrix.PostureSpec` for posture, numbers or text otherwise.
    """

    name: str
    values: tuple[Any, ...]

    def label(self, value: Any) -> str:
        """Text of one value for tables and case keys (``THUMS:5``, ``0.2``)."""
        return (
            value.label
            if isinstance(value, PostureSpec)
            else f"{value:g}"
            if isinstance(value, float)
            else str(value)
        )


def _parse_option_value(text: str) -> Any:
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        return float(text)
    except ValueError:
        return text.strip()


def parse_variation(text: str) -> Variation:
    """Parse one ``--vary NAME=VALUES`` argument (see the module docstring for the names)."""
    if "=" not in text:
        raise ImpactInputError(
            f"--vary {text!r} is not NAME=VALUES; for example posture=THUMS:1-11 or friction=0.2,0.3,0.4"
        )
    name, _, values_text = text.partition("=")
    name = name.strip()
    if name == "posture":
        match = re.fullmatch(r"\s*([A-Za-z][\w-]*)\s*:\s*([\d,\s-]+)", values_text)
        if match is None:
            raise ImpactInputError(
                f"--vary posture={values_text!r}: give MODEL:IDS, for example THUMS:1-11 or THUMS:1,3,5"
            )
        ids: list[int] = []
        for part in match.group(2).split(","):
            part = part.strip()
            if re.fullmatch(r"\d+-\d+", part):
                first, last = (int(x) for x in part.split("-"))
                if last < first:
                    raise ImpactInputError(
                        f"--vary posture: range {part} runs backwards; write {last}-{first}"
                    )
                ids.extend(range(first, last + 1))
            elif part.isdigit():
                ids.append(int(part))
            else:
                raise ImpactInputError(f"--vary posture: {part!r} is not a posture number or range like 1-11")
        return Variation("posture", tuple(PostureSpec(match.group(1), i) for i in dict.fromkeys(ids)))
    values = [v for v in (s.strip() for s in values_text.split(",")) if v]
    if not values:
        raise ImpactInputError(f"--vary {name}= has no values; list them separated by commas")
    if name in _NUMERIC:
        try:
            return Variation(name, tuple(float(v) for v in values))
        except ValueError:
            raise ImpactInputError(
                f"--vary {name}: values {values} must be numbers, e.g. {name}=0.2,0.3"
            ) from None
    if name.startswith("option.") and re.fullmatch(r"option\.[A-Za-z_]\w*", name):
        parsed = tuple(_parse_option_value(v) for v in values)
        for value in parsed:
            check_options({name.split(".", 1)[1]: value}, f"--vary {name}:")
        return Variation(name, parsed)
    raise ImpactInputError(
        f"--vary {name!r} is not a known setting: use posture, friction, ground-friction, dt-ms or "
        "option.<simulate keyword>"
    )


@dataclass(frozen=True)
class SensitivityRow:
    """One case of the study (edge units)."""

    parameter: str
    value: str
    hct_ms: float | None
    delta_hct_ms: float | None
    head_wad_mm: float | None
    head_impact_speed_kmh: float | None
    status: str
    key: str

    def cells(self) -> tuple[Any, ...]:
        """Return the row in the order of the table's columns."""
        return tuple(getattr(self, c) for c in SENSITIVITY_COLUMNS)


@dataclass(frozen=True)
class SensitivityResult:
    """The study: the baseline row first, then one row per varied value."""

    out_dir: Path
    rows: tuple[SensitivityRow, ...]
    sweep: SweepResult

    def table(self) -> Any:
        """Return the table as a :class:`pedcert.impact.report.Table`."""
        from pedcert.impact.report import Table

        return Table(
            SENSITIVITY_COLUMNS, [r.cells() for r in self.rows], caption="sensitivity study", digits=2
        )


def _varied(base: Case, key: str, variation: Variation, value: Any) -> Case:
    params = json.loads(json.dumps(dict(base.params)))
    payload = dict(base.payload)
    if variation.name == "posture":
        params["posture"] = value.to_params()
        params["posture_label"] = value.label
        payload = value.payload()
    elif variation.name in _NUMERIC:
        params[_NUMERIC[variation.name]] = float(value)
    else:
        params["options"][variation.name.split(".", 1)[1]] = value
    return Case(key, params, payload)


def run_sensitivity(
    out_dir: str | os.PathLike[str],
    variations: Sequence[Variation],
    *,
    vehicle: str = "FC",
    speed_kmh: float = 40.0,
    posture: PostureSpec | None = None,
    settings: CaseSettings | None = None,
    executor: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    plots: bool = True,
) -> SensitivityResult:
    """Run the baseline case and every varied case (resumable sweep), then write the table and plots."""
    from pedcert.impact.result import read_summary

    if not variations:
        raise ImpactInputError("nothing to vary: give at least one --vary NAME=VALUES")
    out = Path(out_dir)
    base_posture = (posture or PostureSpec()).validate()
    base_settings = settings or CaseSettings()
    for variation in variations:
        for value in variation.values:
            if isinstance(value, PostureSpec):
                value.validate()
            elif variation.name in _NUMERIC:  # the settings' own checks, before any case runs
                try:
                    dataclasses.replace(base_settings, **{_NUMERIC[variation.name]: float(value)})
                except ImpactInputError as error:
                    raise ImpactInputError(f"--vary {variation.name}={value:g}: {error}") from None
    base = impact_case(
        case_key(vehicle, speed_kmh, "baseline"),
        vehicle,
        speed_kmh,
        base_posture,
        settings,
    )
    by_params: dict[str, str] = {}
    cases: list[Case] = []
    plan: list[tuple[str, str, str]] = []  # (parameter, value label, case key)

    def add(parameter: str, label: str, case: Case) -> None:
        identity = json.dumps(dict(case.params), sort_keys=True)
        if identity not in by_params:
            by_params[identity] = case.key
            cases.append(case)
        plan.append((parameter, label, by_params[identity]))

    add("baseline", base_posture.label, base)
    for variation in variations:
        for value in variation.values:
            label = variation.label(value)
            suffix = re.sub(r"[^A-Za-z0-9._=+-]", "-", f"{variation.name}={label}")
            add(variation.name, label, _varied(base, case_key(vehicle, speed_kmh, suffix), variation, value))
    sweep = run_impact_sweep(
        cases,
        out,
        description="sensitivity cases",
        executor=executor,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
    )
    failures = {o.key: o.error for o in sweep.failures}
    rows: list[SensitivityRow] = []
    baseline_hct = None
    for parameter, label, key in plan:
        folder = out / "cases" / key
        if key in failures or not folder.is_dir():
            rows.append(
                SensitivityRow(parameter, label, None, None, None, None, f"failed: {failures.get(key)}", key)
            )
            continue
        row = _row_from_summary(vehicle, speed_kmh, read_summary(folder))
        if parameter == "baseline":
            baseline_hct = row.hct_ms
        delta = None if row.hct_ms is None or baseline_hct is None else row.hct_ms - baseline_hct
        rows.append(
            SensitivityRow(
                parameter,
                label,
                row.hct_ms,
                delta,
                row.head_wad_mm,
                row.head_impact_speed_kmh,
                row.status,
                key,
            )
        )
    result = SensitivityResult(out, tuple(rows), sweep)
    _write_outputs(result, plots)
    return result


def _write_outputs(result: SensitivityResult, plots: bool) -> None:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(SENSITIVITY_COLUMNS)
    for row in result.rows:
        writer.writerow(
            ["" if v is None else (f"{v:.4f}" if isinstance(v, float) else v) for v in row.cells()]
        )
    write_text(result.out_dir / "sensitivity.csv", buffer.getvalue())
    write_text(result.out_dir / "sensitivity.md", result.table().markdown())
    if plots:
        plot_hct_bars(result.rows, result.out_dir / "hct_bars.png")
        for parameter in dict.fromkeys(r.parameter for r in result.rows if r.parameter != "baseline"):
            plot_trajectory_overlay(
                result, parameter, result.out_dir / f"trajectories_{_safe(parameter)}.png"
            )


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]", "_", name)


def plot_hct_bars(rows: Sequence[SensitivityRow], path: str | os.PathLike[str]) -> Path:
    """Bar chart of HCT [ms] per case, grouped by varied setting, the baseline as a dashed line."""
    import matplotlib.pyplot as plt

    labels = [f"{r.parameter}\n{r.value}" if r.parameter != "baseline" else "baseline" for r in rows]
    values = [r.hct_ms if r.hct_ms is not None else 0.0 for r in rows]
    groups = list(dict.fromkeys(r.parameter for r in rows))
    colours = [f"C{groups.index(r.parameter) % 10}" for r in rows]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.55 * len(rows) + 2), 4.4), constrained_layout=True)
    bars = ax.bar(range(len(rows)), values, color=colours)
    for bar, row in zip(bars, rows, strict=True):
        if row.hct_ms is None:
            bar.set_hatch("//")
            ax.text(
                bar.get_x() + bar.get_width() / 2,
                0,
                row.status.split(":")[0],
                rotation=90,
                ha="center",
                va="bottom",
                fontsize=7,
            )
    if rows and rows[0].hct_ms is not None:
        ax.axhline(rows[0].hct_ms, ls="--", color="k", lw=0.8)
        finite = [v for v in values if v > 0]
        ax.set_ylim(0.9 * min(finite), 1.05 * max(finite))
    ax.set_xticks(range(len(rows)), labels, rotation=60, ha="right", fontsize=7)
    ax.set(ylabel="HCT [ms]", title="HCT per varied setting (dashed: baseline)")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return Path(path)


def plot_trajectory_overlay(result: SensitivityResult, parameter: str, path: str | os.PathLike[str]) -> Path:
    """Overlay of the head (HC) trajectories of the baseline and every value of one varied setting."""
    import matplotlib.pyplot as plt

    from pedcert.impact.compare import load_response

    fig, ax = plt.subplots(figsize=(6.5, 4.8), constrained_layout=True)
    selected = [r for r in result.rows if r.parameter in ("baseline", parameter) and r.hct_ms is not None]
    for k, row in enumerate(selected):
        response = load_response(result.out_dir / "cases" / row.key)
        if k == 0 and response.outline is not None:
            ax.plot(1e3 * response.outline[:, 0], 1e3 * response.outline[:, 1], color="0.6", lw=1.2)
        if "HC" not in response.trajectories:
            continue
        hc = response.trajectories["HC"]
        style = (
            {"color": "k", "lw": 2.0, "ls": "--"} if row.parameter == "baseline" else {"color": f"C{k % 10}"}
        )
        ax.plot(1e3 * hc[:, 0], 1e3 * hc[:, 2], label=f"{row.value} (HCT {row.hct_ms:.1f} ms)", **style)
        head = response.head_position_at_impact()
        if head is not None:
            ax.plot(1e3 * head[0], 1e3 * head[2], "o", mfc="none", color=style["color"])
    ax.set(
        xlabel="x, stationary vehicle [mm]", ylabel="z [mm]", title=f"head trajectories, varying {parameter}"
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return Path(path)
