"""The report as a small document model, written out as Markdown and as one HTML page.

A :class:`Document` is a title and a list of blocks — :class:`Heading`,
:class:`Paragraph`, :class:`Note`, :class:`Bullets`, :class:`Table`, :class:`Figure` —
built once by :mod:`.report` and rendered twice: :func:`to_markdown` (``report.md``, the
pictures as files beside it) and :func:`to_html` (``report.html``, one page: the
pictures embedded as base64 ``data:`` URIs, the style inline).

Text inside blocks uses three inline marks only, the same in both outputs:
```code```, ``**bold**`` and ``[text](target)``; a link is a link in both, a relative
one (another page of the repository's docs) relative to the report's folder.

The page reads at a phone's width as on a desktop: it declares the viewport, a table
wider than the page scrolls sideways inside its own box (``div.table``), pictures scale
down to the width (never up), and long code words break. A picture wider than
:data:`WIDE_FIGURE` pixels (the damage strips, whose labels would be too small at a
third of their size) keeps 760 px at a phone's width and scrolls sideways in its box.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Document", "Heading", "Paragraph", "Note", "Bullets", "Table", "Figure", "to_markdown", "to_html",
           "inline_html", "anchor", "png_width", "WIDE_FIGURE"]


@dataclass
class Heading:
    level: int  # 1 = the title's level; sections use 2 and 3
    text: str


@dataclass
class Paragraph:
    text: str


@dataclass
class Note:
    """A remark set apart at its place (the quick plan's warning): a blockquote in the
    Markdown, a framed box in the HTML."""

    text: str


@dataclass
class Bullets:
    items: list[str]


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass
class Figure:
    """A picture: ``path`` (a PNG file; written into the Markdown relative to the
    report's folder), a caption, the largest width it takes in the HTML (CSS; the
    picture is never shown larger than its pixels)."""

    path: Path
    caption: str
    width: str = "100%"


@dataclass
class Document:
    title: str
    blocks: list = field(default_factory=list)

    def add(self, *blocks) -> "Document":
        self.blocks.extend(blocks)
        return self

    @property
    def tables(self) -> list[Table]:
        return [b for b in self.blocks if isinstance(b, Table)]

    @property
    def figures(self) -> list[Figure]:
        return [b for b in self.blocks if isinstance(b, Figure)]


def anchor(text: str) -> str:
    """GitHub's heading anchor: lower case, punctuation other than ``-`` and ``_``
    removed, spaces to ``-``."""
    return re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")


# ---------------------------------------------------------------- Markdown

def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def to_markdown(doc: Document, folder: Path) -> str:
    """The Markdown text of ``doc``; figure paths relative to ``folder`` (the report's)."""
    out = [f"# {doc.title}", ""]
    for b in doc.blocks:
        if isinstance(b, Heading):
            out += ["#" * b.level + " " + b.text, ""]
        elif isinstance(b, Paragraph):
            out += [b.text, ""]
        elif isinstance(b, Note):
            out += [f"> {b.text}", ""]
        elif isinstance(b, Bullets):
            out += [f"* {item}" for item in b.items] + [""]
        elif isinstance(b, Table):
            if b.caption:
                out += [b.caption, ""]
            out.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
            out.append("|" + "---|" * len(b.header))
            out += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows]
            out.append("")
        elif isinstance(b, Figure):
            rel = Path(b.path).resolve().relative_to(Path(folder).resolve()).as_posix()
            out += [f"![{b.caption}]({rel})", "", f"*{b.caption}*", ""]
        else:
            raise TypeError(f"unknown block {type(b).__name__}")
    return "\n".join(out).rstrip() + "\n"


# ---------------------------------------------------------------- HTML

_INLINE = re.compile(r"`([^`]+)`|\*\*(.+?)\*\*|\[([^\]]+)\]\(([^)\s]+)\)")


def inline_html(text: str) -> str:
    """``text`` with its inline marks as HTML, everything else escaped."""
    parts, pos = [], 0
    for m in _INLINE.finditer(text):
        parts.append(html.escape(text[pos:m.start()], quote=False))
        code, bold, label, target = m.groups()
        if code is not None:
            parts.append(f"<code>{html.escape(code, quote=False)}</code>")
        elif bold is not None:
            parts.append(f"<strong>{inline_html(bold)}</strong>")
        else:  # a web address, an anchor, or a page of the docs relative to the report's folder
            parts.append(f'<a href="{html.escape(target)}">{inline_html(label)}</a>')
        pos = m.end()
    parts.append(html.escape(text[pos:], quote=False))
    return "".join(parts)


_STYLE = """
*, *::before, *::after { box-sizing: border-box; }
html { -webkit-text-size-adjust: 100%; text-size-adjust: 100%; }
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; max-width: 1100px; margin: 2em auto;
       padding: 0 1em; line-height: 1.45; color: #222; overflow-wrap: break-word; }
h1 { border-bottom: 2px solid #ccc; padding-bottom: .2em; font-size: 1.9em; line-height: 1.2; }
h2 { border-bottom: 1px solid #ddd; padding-bottom: .15em; margin-top: 2em; }
a { color: #0b57a4; }
div.table { overflow-x: auto; -webkit-overflow-scrolling: touch; margin: 1em 0; max-width: 100%;
            border-left: 1px solid #ccc; border-right: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.88em; min-width: 100%; }
th, td { border: 1px solid #ccc; padding: 4px 7px; vertical-align: top; text-align: left; }
tr > :first-child { border-left: 0; }
tr > :last-child { border-right: 0; }
td { min-width: 4.5em; }
td:nth-child(1) { min-width: 0; }
th { background: #f3f3f3; }
tr:nth-child(even) td { background: #fafafa; }
code { background: #f2f2f2; padding: 0 3px; border-radius: 3px; font-size: 0.92em; overflow-wrap: anywhere; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; display: block; }
figcaption { font-size: 0.9em; color: #555; font-style: italic; }
p.caption { font-size: 0.9em; color: #444; margin-bottom: 0.2em; }
div.note { border: 1px solid #d9a400; background: #fff8e0; padding: .6em .9em; border-radius: 4px; margin: 1em 0; }
@media (max-width: 600px) {
  body { margin: 1em auto; padding: 0 .75em; font-size: 15px; }
  h1 { font-size: 1.45em; }
  h2 { font-size: 1.25em; }
  ul { padding-left: 1.2em; }
  table { font-size: 0.82em; }
  td { min-width: 7em; }
  figure.wide div.picture { overflow-x: auto; -webkit-overflow-scrolling: touch; }
  figure.wide img { max-width: none !important; width: 760px; }
}
"""


WIDE_FIGURE = 900  # px: a picture wider than this scrolls sideways at a phone's width instead of shrinking


def png_width(path: Path) -> int:
    """The width in pixels of a PNG file (its IHDR chunk); 0 when it is not a PNG."""
    head = Path(path).read_bytes()[:24]
    return int.from_bytes(head[16:20], "big") if head[:8] == b"\x89PNG\r\n\x1a\n" else 0


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def to_html(doc: Document) -> str:
    """One HTML page of ``doc``: pictures embedded, style inline, readable at any width."""
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{html.escape(doc.title)}</title>", f"<style>{_STYLE}</style>", "</head>", "<body>",
           f"<h1>{inline_html(doc.title)}</h1>"]
    for b in doc.blocks:
        if isinstance(b, Heading):
            out.append(f'<h{b.level} id="{anchor(b.text)}">{inline_html(b.text)}</h{b.level}>')
        elif isinstance(b, Paragraph):
            out.append(f"<p>{inline_html(b.text)}</p>")
        elif isinstance(b, Note):
            out.append(f'<div class="note"><p>{inline_html(b.text)}</p></div>')
        elif isinstance(b, Bullets):
            out.append("<ul>" + "".join(f"<li>{inline_html(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Table):
            if b.caption:
                out.append(f'<p class="caption">{inline_html(b.caption)}</p>')
            head = "".join(f"<th>{inline_html(h)}</th>" for h in b.header)
            body = "".join("<tr>" + "".join(f"<td>{inline_html(str(c))}</td>" for c in row) + "</tr>" for row in b.rows)
            out.append(f'<div class="table"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>')
        elif isinstance(b, Figure):
            wide = ' class="wide"' if png_width(b.path) > WIDE_FIGURE else ""
            out.append(f'<figure{wide}><div class="picture"><img src="{_data_uri(b.path)}" alt="{html.escape(b.caption)}" '
                       f'style="max-width: {html.escape(b.width)}"></div><figcaption>{inline_html(b.caption)}</figcaption></figure>')
        else:
            raise TypeError(f"unknown block {type(b).__name__}")
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"
