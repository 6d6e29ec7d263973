"""One self-contained HTML page: text, tables and plots (PNG embedded as base64), nothing fetched.

The page opens from a mail attachment or an archive without its folder: no external style sheet, script, font
or image. Build it from :class:`Section` objects holding :class:`Text`, :class:`Table` and :class:`Image`
blocks, then :func:`write_report` (atomic).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pedcert.atomic import write_text
from pedcert.procedure.errors import ReportInputError

__all__ = ["Image", "Section", "Table", "Text", "render_report", "write_report"]

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 72em;
       color: #222; line-height: 1.45; padding: 0 1em; }
h1 { border-bottom: 2px solid #444; padding-bottom: .2em; }
h2 { margin-top: 2em; border-bottom: 1px solid #bbb; }
table { border-collapse: collapse; margin: .8em 0; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: right; }
th { background: #f0f0f0; } td:first-child, th:first-child { text-align: left; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption, .caption { color: #555; font-size: .9em; }
.meta { color: #666; font-size: .85em; } .warn { color: #a40; }
pre { background: #f7f7f7; padding: .6em; overflow-x: auto; font-size: .85em; }
"""


@dataclass(frozen=True)
class Text:
    """A paragraph of plain text (escaped).

    ``css_class="warn"`` highlights it; ``preformatted`` keeps line breaks and alignment (terminal tables).
    """

    text: str
    css_class: str = ""
    preformatted: bool = False

    def html(self) -> str:
        """Render as HTML."""
        cls = f' class="{html.escape(self.css_class)}"' if self.css_class else ""
        tag = "pre" if self.preformatted else "p"
        return f"<{tag}{cls}>{html.escape(self.text)}</{tag}>"


@dataclass(frozen=True)
class Table:
    """A table: column headers (with units, ``hct_ms``) and rows of cells; floats shown with ``digits``."""

    columns: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]
    caption: str = ""
    digits: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "columns", tuple(self.columns))
        object.__setattr__(self, "rows", tuple(tuple(r) for r in self.rows))
        for k, row in enumerate(self.rows):
            if len(row) != len(self.columns):
                raise ReportInputError(
                    f"table row {k} has {len(row)} cells but there are {len(self.columns)} columns "
                    f"{list(self.columns)}: give one cell per column"
                )

    def _cell(self, value: Any) -> str:
        if value is None:
            return "&ndash;"
        if isinstance(value, float):
            return f"{value:.{self.digits}f}"
        return html.escape(str(value))

    def html(self) -> str:
        """Render as HTML."""
        head = "".join(f"<th>{html.escape(c)}</th>" for c in self.columns)
        body = "".join(
            "<tr>" + "".join(f"<td>{self._cell(v)}</td>" for v in row) + "</tr>" for row in self.rows
        )
        caption = f"<caption class='caption'>{html.escape(self.caption)}</caption>" if self.caption else ""
        return f"<table>{caption}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"

    def markdown(self) -> str:
        """Render as a GitHub Markdown table."""

        def cell(value: Any) -> str:
            if value is None:
                return "-"
            return f"{value:.{self.digits}f}" if isinstance(value, float) else str(value)

        lines = ["| " + " | ".join(self.columns) + " |", "|" + "---|" * len(self.columns)]
        lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in self.rows]
        return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Image:
    """A PNG image embedded in the page as base64."""

    png: bytes
    caption: str = ""

    def __post_init__(self) -> None:
        if not bytes(self.png[:8]) == _PNG_MAGIC:
            raise ReportInputError(
                f"image {self.caption!r} is not PNG data (starts with {bytes(self.png[:8])!r}): save "
                "figures with format='png'"
            )

    @classmethod
    def from_file(cls, path: str | Path, caption: str = "") -> Image:
        """Embed a PNG file."""
        path = Path(path)
        if not path.is_file():
            raise ReportInputError(
                f"image file {path} does not exist: write the plot before building the report"
            )
        return cls(path.read_bytes(), caption)

    @classmethod
    def from_figure(cls, figure: Any, caption: str = "", dpi: int = 100) -> Image:
        """Embed a matplotlib figure (rendered to PNG in memory)."""
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=dpi)
        return cls(buffer.getvalue(), caption)

    def html(self) -> str:
        """Render as HTML."""
        data = base64.b64encode(self.png).decode("ascii")
        alt = html.escape(self.caption or "plot")
        caption = f"<figcaption>{html.escape(self.caption)}</figcaption>" if self.caption else ""
        return f'<figure><img alt="{alt}" src="data:image/png;base64,{data}">{caption}</figure>'


Block = Text | Table | Image


@dataclass(frozen=True)
class Section:
    """A titled section of the report: a sequence of blocks."""

    title: str
    blocks: tuple[Block, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        object.__setattr__(self, "blocks", tuple(self.blocks))
        for block in self.blocks:
            if not isinstance(block, Text | Table | Image):
                raise ReportInputError(
                    f"section {self.title!r} holds a {type(block).__name__}; "
                    "blocks must be Text, Table or Image"
                )


def _anchor(title: str, k: int) -> str:
    return f"s{k}-" + "".join(ch if ch.isalnum() else "-" for ch in title.lower()).strip("-")


def render_report(title: str, sections: Sequence[Section], subtitle: str = "") -> str:
    """Render the whole page as one HTML string (no external resources)."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    toc = "".join(
        f'<li><a href="#{_anchor(s.title, k)}">{html.escape(s.title)}</a></li>'
        for k, s in enumerate(sections)
    )
    body = "".join(
        f'<section id="{_anchor(s.title, k)}"><h2>{html.escape(s.title)}</h2>'
        + "".join(block.html() for block in s.blocks)
        + "</section>"
        for k, s in enumerate(sections)
    )
    sub = f"<p>{html.escape(subtitle)}</p>" if subtitle else ""
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>{html.escape(title)}</title>"
        f"<style>{_STYLE}</style></head><body><h1>{html.escape(title)}</h1>{sub}"
        f"<p class='meta'>generated {stamp} by pedcert</p><nav><ol>{toc}</ol></nav>{body}</body></html>\n"
    )


def write_report(path: str | Path, title: str, sections: Sequence[Section], subtitle: str = "") -> Path:
    """Write the page atomically to ``path`` (for example ``out/report.html``) and return the path."""
    return write_text(path, render_report(title, sections, subtitle))
