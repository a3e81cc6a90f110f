"""A tiny document model rendered both as Markdown and as self-contained HTML.

The report is built once as a list of blocks; writing it twice (``report.md`` with
relative image links, ``report.html`` with the images inlined as base64 data URIs)
keeps the two from drifting apart, and needs no template engine.
"""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path

import pandas as pd


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Alert:
    """A warning that must not be missed (failed or missing episodes)."""

    text: str


@dataclass(frozen=True)
class Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    frame: pd.DataFrame  # already formatted: every cell a string


@dataclass(frozen=True)
class Image:
    path: Path
    caption: str


Block = Heading | Paragraph | Alert | Bullets | Table | Image


def to_markdown(blocks: list[Block], base: Path) -> str:
    """Markdown with image links relative to ``base`` (the report folder)."""
    out: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            out.append("#" * block.level + " " + block.text)
        elif isinstance(block, Paragraph):
            out.append(block.text)
        elif isinstance(block, Alert):
            out.append("> **Warning.** " + block.text.replace("\n", "\n> "))
        elif isinstance(block, Bullets):
            out.append("\n".join(f"- {item}" for item in block.items))
        elif isinstance(block, Table):
            out.append(markdown_table(block.frame))
        else:
            rel = block.path.relative_to(base).as_posix()
            out.append(f"![{block.caption}]({rel})\n\n*{block.caption}*")
    return "\n\n".join(out) + "\n"


def markdown_table(frame: pd.DataFrame) -> str:
    """A pipe table; pipes inside cells are escaped."""

    def cell(value: object) -> str:
        """One cell on one line, with pipes that cannot end the cell."""
        return str(value).replace("|", "\\|").replace("\n", " ")

    header = "| " + " | ".join(cell(c) for c in frame.columns) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([header, rule, *body])


_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
table{border-collapse:collapse;margin:1em 0;font-size:0.88em}
th,td{border:1px solid #ccc;padding:0.25em 0.6em;text-align:right}
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}
.alert{border:2px solid #c0392b;background:#fdecea;padding:0.8em 1em;font-weight:600}
figure{margin:1.5em 0}img{max-width:100%;height:auto}figcaption{color:#555;font-style:italic}
.table{overflow-x:auto;max-width:100%}
code{background:#f4f4f4;padding:0 0.2em}
"""


def _inline(text: str) -> str:
    """Escape, then render the two Markdown marks the report uses: `code` and **bold**."""
    parts = html.escape(text).split("`")
    for i in range(1, len(parts), 2):
        parts[i] = f"<code>{parts[i]}</code>"
    joined = "".join(parts)
    bold = joined.split("**")
    for i in range(1, len(bold), 2):
        bold[i] = f"<strong>{bold[i]}</strong>"
    return "".join(bold)


def _html_table(frame: pd.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    rows = [
        "<tr>" + "".join(f"<td>{_inline(str(v))}</td>" for v in row) + "</tr>"
        for row in frame.itertuples(index=False)
    ]
    # In a box of its own that scrolls sideways: on a phone a wide table scrolls, not the page.
    table = f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
    return f'<div class="table">{table}</div>'


def _html_block(block: Block) -> str:
    if isinstance(block, Heading):
        return f"<h{block.level}>{_inline(block.text)}</h{block.level}>"
    if isinstance(block, Paragraph):
        return f"<p>{_inline(block.text)}</p>"
    if isinstance(block, Alert):
        return f'<div class="alert">Warning. {_inline(block.text)}</div>'
    if isinstance(block, Bullets):
        return "<ul>" + "".join(f"<li>{_inline(item)}</li>" for item in block.items) + "</ul>"
    if isinstance(block, Table):
        return _html_table(block.frame)
    data = base64.b64encode(block.path.read_bytes()).decode("ascii")
    alt = html.escape(block.caption, quote=True)
    mime = "image/gif" if block.path.suffix.lower() == ".gif" else "image/png"
    return (
        f'<figure><img alt="{alt}" src="data:{mime};base64,{data}">'
        f"<figcaption>{html.escape(block.caption)}</figcaption></figure>"
    )


def to_html(blocks: list[Block], title: str) -> str:
    """One HTML file with its style and every image inline; no external reference."""
    body = "\n".join(_html_block(block) for block in blocks)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>\n"
        f"<body>\n{body}\n</body></html>\n"
    )
