"""A report that figures, tables and text are added to, saved as one HTML file and a PDF.

The HTML file is self-contained (figures are embedded PNG data URIs, the style
sheet is inline, no script), so it reads offline and can be mailed to a
client. The PDF is produced by matplotlib alone (:class:`PdfPages`): text and
tables are typeset on A4 pages, figures get a page each.
"""

from __future__ import annotations

import base64
import html
import io
import textwrap
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Literal

import sys

import numpy as np
import pandas as pd
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

__all__ = ["Report"]

_A4 = (8.27, 11.69)

_CSS = """
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; max-width: 62em; margin: 2em auto;
       color: #111; line-height: 1.4; padding: 0 1em; }
h1 { border-bottom: 2px solid #333; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #999; margin-top: 2em; }
table { border-collapse: collapse; margin: 1em 0; font-size: 90%; }
th, td { border: 1px solid #999; padding: .25em .6em; text-align: right; }
th { background: #e8e8e8; }
td.text, th.text { text-align: left; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #ccc; }
figcaption { font-size: 90%; color: #333; }
.meta { color: #555; font-size: 90%; }
.warning { background: #f3f3f3; border-left: 4px solid #333; padding: .5em 1em; }
"""


@dataclass
class _Block:
    kind: Literal["heading", "text", "table", "figure"]
    title: str = ""
    text: str = ""
    table: pd.DataFrame | None = None
    png: bytes = b""
    figure: Figure | None = None
    level: int = 2
    css_class: str = ""


@dataclass
class Report:
    """An ordered list of headings, paragraphs, tables and figures.

    Parameters
    ----------
    title : str
        Report title (first heading, PDF title page).
    subtitle : str
        One line under the title (e.g. the acquisition name).

    Examples
    --------
    >>> rep = Report("Tower 5")
    >>> rep.add_heading("Modes")
    >>> rep.add_table(frame, caption="Identified modes")  # doctest: +SKIP
    >>> rep.add_figure(fig, caption="First singular value")  # doctest: +SKIP
    >>> rep.save_html("report.html"); rep.save_pdf("report.pdf")  # doctest: +SKIP
    """

    title: str
    subtitle: str = ""
    blocks: list[_Block] = field(default_factory=list)
    created: datetime = field(default_factory=lambda: datetime.now(timezone.utc))

    def add_heading(self, title: str, level: int = 2) -> None:
        """Start a section (``level`` 2) or subsection (3)."""
        self.blocks.append(_Block("heading", title=title, level=level))

    def add_text(self, text: str, *, warning: bool = False) -> None:
        """Add a paragraph of plain text (escaped in HTML); ``warning`` highlights it."""
        self.blocks.append(_Block("text", text=text, css_class="warning" if warning else ""))

    def add_table(self, frame: pd.DataFrame, caption: str = "", float_format: str = "{:.4g}") -> None:
        """Add a table; floats are written with ``float_format``."""
        formatted = frame.copy()
        for col in formatted.columns:
            if pd.api.types.is_float_dtype(formatted[col]):
                formatted[col] = formatted[col].map(lambda v: "" if pd.isna(v) else float_format.format(v))
        self.blocks.append(_Block("table", title=caption, table=formatted.astype(str)))

    def add_figure(self, fig: Figure, caption: str = "", dpi: int = 110) -> None:
        """Add a matplotlib figure; it is rendered to PNG at once and closed after saving."""
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
        self.blocks.append(_Block("figure", title=caption, png=buf.getvalue(), figure=fig))

    # -- HTML ---------------------------------------------------------------------------------

    def to_html(self) -> str:
        """The whole report as one self-contained HTML document."""
        parts = [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{html.escape(self.title)}</title>",
            f"<style>{_CSS}</style></head><body>",
            f"<h1>{html.escape(self.title)}</h1>",
        ]
        if self.subtitle:
            parts.append(f'<p class="meta">{html.escape(self.subtitle)}</p>')
        parts.append(f'<p class="meta">Generated {self.created:%Y-%m-%d %H:%M} UTC by ropeway-oma.</p>')
        n_fig = n_tab = 0
        for b in self.blocks:
            if b.kind == "heading":
                lvl = min(max(b.level, 2), 4)
                parts.append(f"<h{lvl}>{html.escape(b.title)}</h{lvl}>")
            elif b.kind == "text":
                cls = f' class="{b.css_class}"' if b.css_class else ""
                for para in b.text.split("\n\n"):
                    parts.append(f"<p{cls}>{html.escape(para)}</p>")
            elif b.kind == "table":
                n_tab += 1
                parts.append(_html_table(b.table, f"Table {n_tab}. {b.title}" if b.title else ""))
            elif b.kind == "figure":
                n_fig += 1
                data = base64.b64encode(b.png).decode("ascii")
                cap = html.escape(f"Figure {n_fig}. {b.title}" if b.title else f"Figure {n_fig}")
                parts.append(
                    f'<figure><img src="data:image/png;base64,{data}" alt="{cap}">'
                    f"<figcaption>{cap}</figcaption></figure>"
                )
        parts.append("</body></html>")
        return "\n".join(parts)

    def save_html(self, path: str | Path) -> Path:
        """Write :meth:`to_html` to ``path`` (UTF-8) and return the path."""
        path = Path(path)
        path.write_text(self.to_html(), encoding="utf-8")
        return path

    # -- PDF ----------------------------------------------------------------------------------

    def save_pdf(self, path: str | Path) -> Path:
        """Write the report as a PDF (text and tables typeset, one page per figure)."""
        path = Path(path)
        with PdfPages(path, metadata={"Title": self.title, "Creator": "ropeway-oma"}) as pdf:
            page = _PdfPage(pdf)
            page.write(self.title, size=18, weight="bold")
            if self.subtitle:
                page.write(self.subtitle, size=11)
            page.write(f"Generated {self.created:%Y-%m-%d %H:%M} UTC by ropeway-oma.", size=9)
            page.skip(0.2)
            n_fig = n_tab = 0
            for b in self.blocks:
                if b.kind == "heading":
                    page.skip(0.15)
                    page.write(b.title, size=14 if b.level <= 2 else 12, weight="bold")
                elif b.kind == "text":
                    for para in b.text.split("\n\n"):
                        page.write(para, size=10, wrap=95)
                elif b.kind == "table":
                    n_tab += 1
                    page.table(b.table, f"Table {n_tab}. {b.title}" if b.title else "")
                elif b.kind == "figure":
                    n_fig += 1
                    page.flush()
                    fig = b.figure
                    if fig is not None:
                        if b.title:
                            # below the axes: bbox_inches="tight" grows the page to include it
                            fig.text(0.5, -0.02, textwrap.fill(f"Figure {n_fig}. {b.title}", 100),
                                     ha="center", va="top", fontsize=8)
                        pdf.savefig(fig, bbox_inches="tight")
            page.flush()
        return path

    def close_figures(self) -> None:
        """Close every matplotlib figure held by the report (frees memory)."""
        for b in self.blocks:
            if b.figure is not None:
                _close(b.figure)


def _close(fig: Figure) -> None:
    """Release ``fig`` from pyplot if pyplot made it (free-standing figures need nothing)."""
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close(fig)


def _html_table(frame: pd.DataFrame, caption: str) -> str:
    def cls(v: str) -> str:
        try:
            float(v)
            return ""
        except ValueError:
            return ' class="text"'

    rows = ["<table>"]
    if caption:
        rows.append(f"<caption>{html.escape(caption)}</caption>")
    rows.append("<thead><tr>" + "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns) + "</tr></thead>")
    rows.append("<tbody>")
    for _, r in frame.iterrows():
        rows.append("<tr>" + "".join(f"<td{cls(str(v))}>{html.escape(str(v))}</td>" for v in r.values) + "</tr>")
    rows.append("</tbody></table>")
    return "\n".join(rows)


class _PdfPage:
    """Flowing text on A4 pages of a :class:`PdfPages`, in inches from the top."""

    _top = 0.8
    _bottom = 0.8
    _left = 0.8

    def __init__(self, pdf: PdfPages) -> None:
        self.pdf = pdf
        self.fig: Figure | None = None
        self.y = self._top

    def _ensure(self, height: float) -> None:
        if self.fig is None or self.y + height > _A4[1] - self._bottom:
            self.flush()
            self.fig = Figure(figsize=_A4)  # without pyplot: no backend forced on the importer
            self.y = self._top

    def skip(self, inches: float) -> None:
        self.y += inches

    def write(self, text: str, size: float = 10, weight: str = "normal", wrap: int | None = None) -> None:
        lines = textwrap.wrap(text, wrap) if wrap else [text]
        for line in lines or [""]:
            h = size / 72 * 1.45
            self._ensure(h)
            self.fig.text(self._left / _A4[0], 1 - (self.y + h * 0.8) / _A4[1], line,
                          fontsize=size, weight=weight, family="DejaVu Sans")
            self.y += h
        self.y += 0.06

    def table(self, frame: pd.DataFrame, caption: str) -> None:
        if caption:
            self.write(caption, size=9, weight="bold", wrap=100)
        n_cols = max(len(frame.columns), 1)
        font = 8 if n_cols <= 7 else max(5.5, 8 - (n_cols - 7) * 0.5)
        width = _A4[0] - 2 * self._left
        # column widths follow the longest text (wrapped at a cap), so long messages do not overlap
        cap = 38
        texts = [[str(c) for c in frame.columns]] + [[str(v) for v in row] for row in frame.values.tolist()]
        lens = np.array([[min(len(t), cap) for t in row] for row in texts], float)
        col_w = np.maximum(lens.max(axis=0), 3.0) + 2.0
        col_w = col_w / col_w.sum()
        wrap_at = np.maximum((col_w * width * 72 / (font * 0.6)).astype(int), 4)
        wrapped = [[textwrap.fill(t, int(w)) for t, w in zip(row, wrap_at)] for row in texts]
        lines = [max(cell.count("\n") + 1 for cell in row) for row in wrapped]
        line_h = font / 72 * 1.5
        header, body, body_lines = wrapped[0], wrapped[1:], lines[1:]
        start = 0
        while start < max(len(body), 1):
            avail = _A4[1] - self._bottom - max(self.y, self._top) - (lines[0] + 0.6) * line_h
            if self.fig is None or avail < 3 * line_h:
                self.flush()
                self._ensure(0)
                avail = _A4[1] - self._bottom - self._top - (lines[0] + 0.6) * line_h
            stop, used = start, 0.0
            while stop < len(body) and used + (body_lines[stop] + 0.6) * line_h <= avail:
                used += (body_lines[stop] + 0.6) * line_h
                stop += 1
            stop = max(stop, start + 1) if body else 0
            part_lines = [lines[0]] + body_lines[start:stop]
            heights = [(n + 0.6) * line_h for n in part_lines]
            height = float(sum(heights))
            self._ensure(height + 0.1)
            ax = self.fig.add_axes([self._left / _A4[0], 1 - (self.y + height) / _A4[1],
                                    width / _A4[0], height / _A4[1]])
            ax.axis("off")
            cells = body[start:stop]
            if cells:
                tab = ax.table(cellText=cells, colLabels=header, loc="upper left", cellLoc="right",
                               colWidths=list(col_w), bbox=[0, 0, 1, 1])
                tab.auto_set_font_size(False)
                tab.set_fontsize(font)
                for (r, c), cell in tab.get_celld().items():
                    cell.set_linewidth(0.4)
                    cell.set_height(heights[r] / height)
                    if r == 0:
                        cell.set_facecolor("#e8e8e8")
            self.y += height + 0.15
            start = stop
            if not body:
                break

    def flush(self) -> None:
        if self.fig is not None:
            self.pdf.savefig(self.fig)
            _close(self.fig)
            self.fig = None
