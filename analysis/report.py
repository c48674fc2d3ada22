"""The report page: sections of plain blocks, rendered as one self-contained HTML page and as
its Markdown twin.

A section (:class:`Section`) is a title and a sequence of blocks: :class:`Text` (a paragraph, a
note, a note that an input is missing, or the banner), :class:`Heading`, :class:`Table` and
:class:`Figure`. Blocks hold plain text and PNG bytes, never markup: the renderers below are the
only code that writes HTML or Markdown, and they escape every string they are given, so no
string of the data (subject ids, joint names, failure causes, parameters, file names) can inject
markup or a reference. The HTML embeds its figures as base64 PNG ``<img>`` elements and its
style inline, and loads nothing from the network; the Markdown lists the figures' captions.

The section builders live in :mod:`analysis.report_sections`.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

TITLE = "Eye-arm-hand coordination: one report of everything"


@dataclass(frozen=True)
class Text:
    """A paragraph. ``kind``: ``p`` (text), ``note`` (small print: methods, caveats),
    ``missing`` (an input that is absent: what, where, which stage makes it) or ``banner``."""

    text: str
    kind: Literal["p", "note", "missing", "banner"] = "p"


@dataclass(frozen=True)
class Heading:
    """A sub-heading inside a section."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table of strings; the first ``left`` columns are left-aligned (labels)."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    left: int = 1
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    """A PNG figure with its caption; ``name`` becomes the element id ``fig-<name>``."""

    name: str
    png: bytes
    caption: str


Block = Text | Heading | Table | Figure


@dataclass(frozen=True)
class Section:
    """One section of the page: ``id`` (anchor), ``title`` and its blocks in order."""

    id: str
    title: str
    blocks: tuple[Block, ...]


def table(header: Sequence[str], rows: Sequence[Sequence[object]], **kw) -> Table:
    """A :class:`Table` from any sequences; cells become strings."""
    return Table(tuple(map(str, header)), tuple(tuple(map(str, r)) for r in rows), **kw)


def missing(what: str, path: object, stage: str) -> Text:
    """The note of an absent input: ``what`` is not shown, ``path`` is missing, run ``stage``."""
    return Text(f"No {what}: {path} is missing (run the {stage} stage).", "missing")


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px auto;
max-width:1180px;color:#222;line-height:1.4;padding:0 12px}
h1{font-size:1.6em;margin-bottom:0}h2{border-bottom:1px solid #ccc;padding-bottom:2px;
margin-top:1.8em}h3{margin-top:1.2em}.sub{color:#666;margin-top:2px}
table{border-collapse:collapse;margin:8px 0 16px 0;font-size:0.92em}
caption{caption-side:top;text-align:left;color:#555;font-size:0.9em;padding-bottom:2px}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right;vertical-align:top}
th{background:#f2f2f2}td.l,th.l{text-align:left}
.figs{display:flex;flex-wrap:wrap;gap:12px;margin:8px 0}.figs figure{margin:0;flex:1 1 340px;
min-width:0}.figs figure.wide{flex-basis:100%}
.figs img{width:100%;height:auto;border:1px solid #eee;display:block}
figcaption{font-size:0.85em;color:#555}.note{color:#555;font-size:0.9em}
.missing{color:#8a5a00;background:#fff7e6;border-left:4px solid #e0a030;padding:4px 8px}
.banner{background:#fdecea;border:2px solid #c0392b;color:#5b1a13;padding:10px 14px;
border-radius:4px;font-size:0.95em}
nav ol{columns:2;font-size:0.92em}
"""


def _e(x: object) -> str:
    return html.escape(str(x), quote=True)


def _html_table(t: Table) -> str:
    def cells(row: tuple[str, ...], tag: str) -> str:
        return "".join(
            f'<{tag} class="l">{_e(c)}</{tag}>' if i < t.left else f"<{tag}>{_e(c)}</{tag}>"
            for i, c in enumerate(row)
        )

    cap = f"<caption>{_e(t.caption)}</caption>" if t.caption else ""
    body = "".join(f"<tr>{cells(r, 'td')}</tr>" for r in t.rows)
    return (
        f"<table>{cap}<thead><tr>{cells(t.header, 'th')}</tr></thead><tbody>{body}</tbody></table>"
    )


def png_width(png: bytes) -> int | None:
    """Pixel width from a PNG's IHDR chunk (None if the bytes are not a PNG)."""
    if len(png) < 24 or png[:8] != b"\x89PNG\r\n\x1a\n" or png[12:16] != b"IHDR":
        return None
    return int.from_bytes(png[16:20], "big")


def _html_figure(f: Figure) -> str:
    """A figure at most its natural width; one wider than two columns gets a row of its own."""
    b64 = base64.b64encode(f.png).decode("ascii")
    w = png_width(f.png)
    attrs = "" if w is None else f' style="max-width:{w}px"' + (' class="wide"' if w > 800 else "")
    return (
        f'<figure id="fig-{_e(f.name)}"{attrs}><img alt="{_e(f.caption)}" '
        f'src="data:image/png;base64,{b64}"><figcaption>{_e(f.caption)}</figcaption></figure>'
    )


def _html_blocks(blocks: Sequence[Block]) -> list[str]:
    out, figs = [], []
    for b in (*blocks, None):
        if isinstance(b, Figure):
            figs.append(_html_figure(b))
            continue
        if figs:
            out.append('<div class="figs">' + "".join(figs) + "</div>")
            figs = []
        if isinstance(b, Text):
            cls = "" if b.kind == "p" else f' class="{b.kind}"'
            out.append(f"<p{cls}>{_e(b.text)}</p>")
        elif isinstance(b, Heading):
            out.append(f"<h3>{_e(b.text)}</h3>")
        elif isinstance(b, Table):
            out.append(_html_table(b))
    return out


def _anchor(section_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]", "-", section_id)


def render_html(
    sections: Sequence[Section], title: str = TITLE, subtitle: str = "", banner: Sequence[Text] = ()
) -> str:
    """The self-contained page: title, banner, contents, then every section."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
    ]
    if subtitle:
        parts.append(f'<p class="sub">{_e(subtitle)}</p>')
    parts += [f'<div class="banner" id="banner">{_e(b.text)}</div>' for b in banner]
    parts.append(
        "<nav><ol>"
        + "".join(f'<li><a href="#{_anchor(s.id)}">{_e(s.title)}</a></li>' for s in sections)
        + "</ol></nav>"
    )
    for s in sections:
        parts.append(f'<section id="{_anchor(s.id)}"><h2>{_e(s.title)}</h2>')
        parts += _html_blocks(s.blocks)
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


_MD_SPECIAL = re.compile(r"([\\`*_\[\]|#])")


def md_escape(x: object) -> str:
    """Plain text for Markdown: no raw HTML, links, images or emphasis from the data."""
    text = html.escape(str(x), quote=False).replace("\r", " ").replace("\n", " ")
    return _MD_SPECIAL.sub(r"\\\1", text)


def _md_table(t: Table) -> str:
    lines = [f"*{md_escape(t.caption)}*", ""] if t.caption else []
    lines += [
        "| " + " | ".join(md_escape(h) for h in t.header) + " |",
        "|" + "|".join("---" for _ in t.header) + "|",
    ]
    lines += ["| " + " | ".join(md_escape(c) for c in r) + " |" for r in t.rows]
    return "\n".join(lines)


def _md_block(b: Block) -> str:
    if isinstance(b, Text):
        prefix = {"p": "", "note": "", "missing": "**Missing:** ", "banner": "> **Note:** "}
        return prefix[b.kind] + md_escape(b.text)
    if isinstance(b, Heading):
        return f"### {md_escape(b.text)}"
    if isinstance(b, Table):
        return _md_table(b)
    return f"- Figure (in report.html): {md_escape(b.caption)}"


def render_markdown(
    sections: Sequence[Section], title: str = TITLE, subtitle: str = "", banner: Sequence[Text] = ()
) -> str:
    """The Markdown twin: the same sections and tables; figures as captions."""
    out = [f"# {md_escape(title)}", ""]
    if subtitle:
        out += [md_escape(subtitle), ""]
    for b in banner:
        out += [_md_block(Text(b.text, "banner")), ""]
    for s in sections:
        out += [f"## {md_escape(s.title)}", ""]
        for b in s.blocks:
            out += [_md_block(b), ""]
    return "\n".join(out)
