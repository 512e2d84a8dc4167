"""One self-contained HTML page: sections with a table of contents, tables,
the figures' divs, and plotly.js embedded once in the head, so that the page
opens offline (it loads nothing: no script, style, font or image from
elsewhere)."""
from __future__ import annotations

import html
import re
from pathlib import Path

import plotly.io as pio
import plotly.offline

from ..results import write_text

__all__ = ["Page", "FIGURE_CLASS"]

#: the class plotly gives each figure's div (what a test counts)
FIGURE_CLASS = "plotly-graph-div"
#: the figures' buttons: no link to plotly's site, PNG export of the figure
_CONFIG = {"displaylogo": False, "responsive": True,
           "toImageButtonOptions": {"format": "png", "scale": 2}}
_STYLE = """
body { font-family: system-ui, sans-serif; margin: 0 auto; max-width: 1200px; padding: 0 1em;
       color: #222; }
h1 { margin-bottom: 0.2em; } .sub { color: #666; margin-top: 0; }
nav ul { columns: 3; font-size: 0.9em; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
caption { text-align: left; font-style: italic; padding: 0.3em 0; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25em 0.6em; }
th { background: #f4f4f4; } td.n { text-align: right; font-variant-numeric: tabular-nums; }
tbody tr:hover { background: #f8f8ff; }
.figure { margin: 1em 0 2em; border: 1px solid #eee; }
.note { color: #555; font-size: 0.9em; } pre { background: #f8f8f8; padding: 0.5em;
overflow-x: auto; font-size: 0.8em; }
"""


def _anchor(title: str, taken: set[str]) -> str:
    base = re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-") or "section"
    name, k = base, 1
    while name in taken:
        k += 1
        name = f"{base}-{k}"
    taken.add(name)
    return name


class Page:
    """A report page built in order: :meth:`section`, :meth:`text`,
    :meth:`html`, :meth:`figure`; :meth:`write` writes it whole."""

    def __init__(self, title: str, subtitle: str = ""):
        self.title = title
        self.subtitle = subtitle
        self._body: list[str] = []
        self._toc: list[tuple[int, str, str]] = []
        self._anchors: set[str] = set()
        self.figures = 0

    def section(self, title: str, level: int = 2) -> None:
        """A heading (``level`` 2 or 3) listed in the table of contents."""
        name = _anchor(title, self._anchors)
        self._toc.append((level, name, title))
        self._body.append(f'<h{level} id="{name}">{html.escape(title)}</h{level}>')

    def text(self, text: str, css: str = "") -> None:
        """A paragraph of plain text (escaped)."""
        cls = f' class="{css}"' if css else ""
        self._body.append(f"<p{cls}>{html.escape(text)}</p>")

    def html(self, fragment: str) -> None:
        """Markup made by this package (tables, lists)."""
        self._body.append(fragment)

    def figure(self, fig) -> None:
        """A plotly figure: its div and the call that draws it (plotly.js is
        in the head, once for the page)."""
        self.figures += 1
        div = pio.to_html(fig, full_html=False, include_plotlyjs=False, config=_CONFIG,
                          div_id=f"figure-{self.figures}", default_width="100%",
                          default_height=f"{fig.layout.height or 450}px")
        self._body.append(f'<div class="figure">{div}</div>')

    def render(self) -> str:
        """The page's HTML."""
        toc = "".join(f'<li style="margin-left:{(lvl - 2) * 1.2}em"><a href="#{name}">'
                      f"{html.escape(title)}</a></li>" for lvl, name, title in self._toc)
        sub = f'<p class="sub">{html.escape(self.subtitle)}</p>' if self.subtitle else ""
        return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
                f"<title>{html.escape(self.title)}</title>\n<style>{_STYLE}</style>\n"
                f'<script type="text/javascript">{plotly.offline.get_plotlyjs()}</script>\n'
                f"</head>\n<body>\n<h1>{html.escape(self.title)}</h1>{sub}\n"
                f"<nav><ul>{toc}</ul></nav>\n" + "\n".join(self._body) + "\n</body>\n</html>\n")

    def write(self, path: Path) -> Path:
        """The page into ``path``, under a temporary name first."""
        write_text(path, self.render())
        return path
