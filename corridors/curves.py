"""Impactor force-deflection curves and their CSV readers.

Two CSV layouts are read (units in the column names, converted to SI on reading):

- one file per vehicle and load case, columns ``deflection_mm,force_kN``; the vehicle and load case come from
  ``# vehicle: <name>`` and ``# load_case: <case>`` comment lines, or else from the file name
  ``<vehicle>_<load_case>.csv`` (for example ``fc1_bumper_CL.csv``);
- one long table, columns ``vehicle,load_case,deflection_mm,force_kN``, many vehicles and load cases.

Lines starting with ``#`` are comments. A curve holds the loading and the unloading branch in test order:
deflection grows to its maximum, then falls back while the force decreases.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from importlib.resources import as_file, files
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pedcert.arrays import read_only
from pedcert.corridors.errors import CorridorInputError
from pedcert.corridors.parameters import LOAD_CASES

__all__ = [
    "SYNTHETIC_NOTE",
    "ForceDeflectionCurve",
    "demo_fleet_curves",
    "read_curve_csv",
    "read_curves",
    "read_curves_table",
]

MIN_POINTS = 3


@dataclass(frozen=True)
class ForceDeflectionCurve:
    """One vehicle's impactor response at one load case, loading then unloading.

    Attributes
    ----------
    vehicle
        Vehicle name, unique within a load case.
    load_case
        One of :data:`pedcert.corridors.LOAD_CASES`.
    deflection
        Impactor deflection into the vehicle [m], read-only array, in test order.
    force
        Impactor force [N], read-only array, same shape.
    source
        File the curve was read from (empty when built in memory).
    lines
        Line number of every point in ``source`` (empty when built in memory).
    """

    vehicle: str
    load_case: str
    deflection: np.ndarray
    force: np.ndarray
    source: str = ""
    lines: tuple[int, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "deflection", read_only(self.deflection))
        object.__setattr__(self, "force", read_only(self.force))
        src = self.source or None
        first_line = self.lines[0] if self.lines else None
        if self.load_case not in LOAD_CASES:
            raise CorridorInputError(
                f"unknown load case for vehicle {self.vehicle!r}",
                value=self.load_case,
                fix=f"use one of {', '.join(LOAD_CASES)}",
                file=src,
                line=first_line,
            )
        if self.deflection.ndim != 1 or self.deflection.shape != self.force.shape:
            raise CorridorInputError(
                "deflection and force must be 1-D arrays of one length",
                value=(self.deflection.shape, self.force.shape),
                fix="pass one force per deflection",
                file=src,
            )
        if len(self.deflection) < MIN_POINTS:
            raise CorridorInputError(
                f"curve of {self.vehicle!r} at {self.load_case} has fewer than {MIN_POINTS} points",
                value=len(self.deflection),
                fix="give the whole loading and unloading curve, at least 3 points",
                file=src,
                line=first_line,
            )
        for name, values in (("deflection", self.deflection), ("force", self.force)):
            bad = np.flatnonzero(~np.isfinite(values) | (values < 0.0))
            if bad.size:
                i = int(bad[0])
                raise CorridorInputError(
                    f"{name} of {self.vehicle!r} at {self.load_case} must be finite and non-negative",
                    value=float(values[i]) * (1e3 if name == "deflection" else 1e-3),
                    fix=f"correct or remove the point (values in {'mm' if name == 'deflection' else 'kN'})",
                    file=src,
                    line=self.lines[i] if self.lines else None,
                )
        if float(self.deflection.max()) <= 0.0:
            raise CorridorInputError(
                f"curve of {self.vehicle!r} at {self.load_case} never deflects",
                value=0.0,
                fix="check the deflection column (deflection_mm)",
                file=src,
                line=first_line,
            )

    @property
    def max_deflection(self) -> float:
        """Largest deflection of the curve [m] (where loading turns into unloading)."""
        return float(self.deflection.max())

    @property
    def peak_force(self) -> float:
        """Largest force of the curve [N]."""
        return float(self.force.max())

    def split(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """Split at maximum deflection into the loading and unloading branches.

        Returns
        -------
        tuple
            ``((deflection, force), (deflection, force))`` [m, N]: the loading branch up to and including
            the point of maximum deflection, with deflection made increasing (points that do not advance are
            dropped), and the unloading branch from that point on, with deflection made decreasing.
        """
        turn = int(np.argmax(self.deflection))
        d_load, f_load = self.deflection[: turn + 1], self.force[: turn + 1]
        keep = np.concatenate([[True], d_load[1:] > np.maximum.accumulate(d_load)[:-1]])
        d_unload, f_unload = self.deflection[turn:], self.force[turn:]
        keep_u = np.concatenate([[True], d_unload[1:] < np.minimum.accumulate(d_unload)[:-1]])
        return (d_load[keep], f_load[keep]), (d_unload[keep_u], f_unload[keep_u])


def _number(cell: str, column: str, path: Path, line: int) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise CorridorInputError(
            f"non-numeric cell in column {column}",
            value=cell,
            fix=f"write a number in {column}",
            file=path,
            line=line,
        ) from None
    if not math.isfinite(value):
        raise CorridorInputError(
            f"{column} is not a finite number",
            value=cell,
            fix="remove the point or give its value",
            file=path,
            line=line,
        )
    return value


class _Table(NamedTuple):
    """A CSV file as read by :func:`_rows`."""

    header: list[str]
    header_line: int
    rows: list[tuple[int, list[str]]]
    meta: dict[str, str]
    comments: list[tuple[int, str]]


def _text(path: Path, kind: str) -> str:
    """Return the UTF-8 text of ``path``; a missing, unreadable or binary file is a CorridorInputError."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise CorridorInputError(
            f"cannot read the {kind}",
            value=str(path),
            fix=f"check the path ({error.strerror or error})",
            file=path,
        ) from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        raise CorridorInputError(
            f"cannot read the {kind} as text: byte 0x{data[error.start]:02x} is not UTF-8 "
            "(a binary file, a spreadsheet or another encoding?)",
            value=f"0x{data[error.start]:02x}",
            fix="save it as a CSV text file in UTF-8 (in a spreadsheet: Save as, CSV UTF-8)",
            file=path,
            line=line,
        ) from None
    if "\0" in text:
        raise CorridorInputError(
            f"cannot read the {kind} as text: it holds NUL bytes (a binary file or UTF-16 text?)",
            value="0x00",
            fix="save it as a CSV text file in UTF-8 (in a spreadsheet: Save as, CSV UTF-8)",
            file=path,
            line=text.count("\n", 0, text.index("\0")) + 1,
        )
    return text


def _rows(path: Path, kind: str = "curve file") -> _Table:
    """Return the header, the data rows with their line numbers, and ``# key: value`` comments."""
    text = _text(path, kind)
    header: list[str] | None = None
    header_line = 1
    rows: list[tuple[int, list[str]]] = []
    meta: dict[str, str] = {}
    comments: list[tuple[int, str]] = []
    lines = text.splitlines()
    try:
        for number, row in enumerate(csv.reader(lines), start=1):
            if not row or not "".join(row).strip():
                continue
            if row[0].lstrip().startswith("#"):
                comment = ",".join(row).lstrip()[1:]
                comments.append((number, lines[number - 1].lstrip()))
                if ":" in comment:
                    key, value = comment.split(":", 1)
                    meta[key.strip().lower()] = value.strip()
                continue
            cells = [cell.strip() for cell in row]
            if header is None:
                header, header_line = cells, number
            else:
                rows.append((number, cells))
    except csv.Error as error:
        raise CorridorInputError(
            f"not a readable CSV {kind}: {error}",
            value=str(path),
            fix="write plain comma-separated values, one point per line",
            file=path,
        ) from None
    if header is None:
        raise CorridorInputError(
            "the file has no header line",
            value=str(path),
            fix="start with deflection_mm,force_kN or vehicle,load_case,deflection_mm,force_kN",
            file=path,
        )
    return _Table(header, header_line, rows, meta, comments)


def _require_rows(table: _Table, path: Path, fix: str) -> None:
    """Raise when the file has a header but no data rows."""
    if not table.rows:
        raise CorridorInputError(
            "the file has a header but no data rows",
            value=",".join(table.header),
            fix=fix,
            file=path,
            line=table.header_line,
        )


def _columns(header: list[str], needed: Sequence[str], path: Path, line: int) -> dict[str, int]:
    missing = [name for name in needed if name not in header]
    if missing:
        raise CorridorInputError(
            f"missing column(s) {', '.join(missing)}",
            value=",".join(header),
            fix=f"name the columns {','.join(needed)} (units in the names: mm and kN)",
            file=path,
            line=line,
        )
    return {name: header.index(name) for name in needed}


def _cell(cells: list[str], index: int, column: str, path: Path, line: int) -> str:
    if index >= len(cells):
        raise CorridorInputError(
            f"row has no cell for column {column}",
            value=",".join(cells),
            fix="fill every column",
            file=path,
            line=line,
        )
    return cells[index]


_CURVE_ROWS_FIX = (
    "add the points below the header, one 'deflection_mm,force_kN' row each, loading then unloading "
    "(at least 3 points)"
)
_TABLE_ROWS_FIX = (
    "add the points below the header, one 'vehicle,load_case,deflection_mm,force_kN' row each "
    "(at least 3 points per vehicle and load case)"
)


def read_curve_csv(
    path: str | os.PathLike[str], vehicle: str | None = None, load_case: str | None = None
) -> ForceDeflectionCurve:
    """Read one vehicle's curve at one load case from a ``deflection_mm,force_kN`` CSV file.

    ``vehicle`` and ``load_case`` override the file's ``# vehicle:`` / ``# load_case:`` comments and its
    name ``<vehicle>_<load_case>.csv``.

    Raises
    ------
    CorridorInputError
        On a missing, unreadable or binary file, a missing column, a header without data rows, and on
        any invalid cell or curve (naming the file and the line).
    """
    path = Path(path)
    return _curve_from_table(path, _rows(path), vehicle, load_case)


def _curve_from_table(
    path: Path, table: _Table, vehicle: str | None, load_case: str | None
) -> ForceDeflectionCurve:
    columns = _columns(table.header, ("deflection_mm", "force_kN"), path, table.header_line)
    _require_rows(table, path, _CURVE_ROWS_FIX)
    rows, meta = table.rows, table.meta
    load_case = load_case or meta.get("load_case")
    vehicle = vehicle or meta.get("vehicle")
    if load_case is None:
        matches = [case for case in LOAD_CASES if path.stem.endswith("_" + case)]
        if not matches:
            raise CorridorInputError(
                "cannot tell the load case of the file",
                value=path.name,
                fix="add a '# load_case: bumper_CL' line or name the file <vehicle>_<load_case>.csv",
                file=path,
            )
        load_case = matches[0]
        vehicle = vehicle or path.stem[: -len(load_case) - 1]
    vehicle = vehicle or path.stem
    d = [
        _number(_cell(c, columns["deflection_mm"], "deflection_mm", path, n), "deflection_mm", path, n)
        for n, c in rows
    ]
    f = [_number(_cell(c, columns["force_kN"], "force_kN", path, n), "force_kN", path, n) for n, c in rows]
    return ForceDeflectionCurve(
        vehicle=vehicle,
        load_case=load_case,
        deflection=np.array(d) * 1e-3,
        force=np.array(f) * 1e3,
        source=str(path),
        lines=tuple(n for n, _ in rows),
    )


def read_curves_table(path: str | os.PathLike[str]) -> list[ForceDeflectionCurve]:
    """Read every curve of a long ``vehicle,load_case,deflection_mm,force_kN`` table, in file order.

    Raises
    ------
    CorridorInputError
        As :func:`read_curve_csv`, and on an unknown load case or a vehicle whose rows are split.
    """
    path = Path(path)
    return _curves_from_table(path, _rows(path))


def _curves_from_table(path: Path, table: _Table) -> list[ForceDeflectionCurve]:
    needed = ("vehicle", "load_case", "deflection_mm", "force_kN")
    columns = _columns(table.header, needed, path, table.header_line)
    _require_rows(table, path, _TABLE_ROWS_FIX)
    groups: dict[tuple[str, str], list[tuple[int, float, float]]] = {}
    last: tuple[str, str] | None = None
    for number, cells in table.rows:
        key = (
            _cell(cells, columns["vehicle"], "vehicle", path, number),
            _cell(cells, columns["load_case"], "load_case", path, number),
        )
        if key[1] not in LOAD_CASES:
            raise CorridorInputError(
                "unknown load case",
                value=key[1],
                fix=f"use one of {', '.join(LOAD_CASES)}",
                file=path,
                line=number,
            )
        if key in groups and key != last:
            raise CorridorInputError(
                f"duplicate vehicle {key[0]!r} at {key[1]}: its rows are not contiguous",
                value=key[0],
                fix="give each vehicle one contiguous block of rows per load case, or rename it",
                file=path,
                line=number,
            )
        d = _number(
            _cell(cells, columns["deflection_mm"], "deflection_mm", path, number),
            "deflection_mm",
            path,
            number,
        )
        f = _number(_cell(cells, columns["force_kN"], "force_kN", path, number), "force_kN", path, number)
        groups.setdefault(key, []).append((number, d, f))
        last = key
    curves = []
    for (vehicle, load_case), points in groups.items():
        lines, d, f = zip(*points, strict=True)
        curves.append(
            ForceDeflectionCurve(
                vehicle=vehicle,
                load_case=load_case,
                deflection=np.array(d) * 1e-3,
                force=np.array(f) * 1e3,
                source=str(path),
                lines=tuple(lines),
            )
        )
    return curves


def read_curves(
    paths: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
) -> list[ForceDeflectionCurve]:
    """Read curves from files of either layout; a vehicle may appear once per load case.

    Parameters
    ----------
    paths
        One curve file (``str`` or path-like) or several. A file whose header has a ``vehicle`` column is
        read as a long table (:func:`read_curves_table`), any other as one curve (:func:`read_curve_csv`).

    Returns
    -------
    list of ForceDeflectionCurve
        The curves in file order.

    Raises
    ------
    CorridorInputError
        On any invalid file, cell or curve, on a vehicle given twice for one load case, and when no file is
        given.
    """
    if isinstance(paths, str | os.PathLike):
        paths = [paths]
    curves: list[ForceDeflectionCurve] = []
    seen: dict[tuple[str, str], ForceDeflectionCurve] = {}
    for item in paths:
        if not isinstance(item, str | os.PathLike):
            raise CorridorInputError(
                "a curve file must be given by its path",
                value=item,
                fix="pass a path (str or pathlib.Path) or a list of paths",
            )
        path = Path(item)
        table = _rows(path)
        if "vehicle" in table.header:
            found = _curves_from_table(path, table)
        else:
            found = [_curve_from_table(path, table, None, None)]
        for curve in found:
            key = (curve.vehicle, curve.load_case)
            if key in seen:
                raise CorridorInputError(
                    f"duplicate vehicle {curve.vehicle!r} at {curve.load_case} (also in {seen[key].source})",
                    value=curve.vehicle,
                    fix="give each vehicle once per load case, or rename one of them",
                    file=curve.source,
                    line=curve.lines[0] if curve.lines else None,
                )
            seen[key] = curve
            curves.append(curve)
    if not curves:
        raise CorridorInputError("no curves given", value=[], fix="pass at least one curve file")
    return curves


#: How the demo fleet is labelled in every file and figure made from it.
SYNTHETIC_NOTE = "SYNTHETIC demo fleet (made-up vehicles, pedcert.corridors/data/make_demo_fleet.py)"


def demo_fleet_curves() -> list[ForceDeflectionCurve]:
    """Return the curves of the SYNTHETIC demo fleet shipped in ``data/demo_fleet.csv``."""
    with as_file(files("pedcert.corridors").joinpath("data", "demo_fleet.csv")) as path:
        return read_curves([path])
