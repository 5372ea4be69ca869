"""The experiments' reports as one document model, written as Markdown and as HTML.

A report is a :class:`Document` of titled sections, each a list of blocks: a paragraph (a
string with Markdown's inline ``**bold**``, ``*italic*`` and ```code```), :class:`Bullets`,
a :class:`Table` or a :class:`Figure`. :meth:`Document.to_markdown` writes the README;
:meth:`Document.to_html` renders the self-contained page (figures inlined) from the jinja2
template ``templates/report.html.j2``. Both come from the same blocks, so the two files cannot
drift apart, and no Markdown is parsed back into HTML.
"""

from __future__ import annotations

import base64
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from demosift.data.atomic import atomic_file


@dataclass
class Table:
    """A table: a header row and rows of already formatted cells."""

    header: list[str]
    rows: list[list[str]]

    def to_markdown(self) -> str:
        return markdown_table(self.header, self.rows)


@dataclass
class Bullets:
    """A bulleted list of paragraphs."""

    items: list[str]


@dataclass
class Figure:
    """A PNG figure: ``path`` relative to the report folder, and its caption."""

    path: str
    caption: str


Block = str | Table | Bullets | Figure


@dataclass
class Section:
    """A titled part of a report."""

    title: str
    blocks: list[Block] = field(default_factory=list)


@dataclass
class Document:
    """A report: a title, blocks before the first section, and sections."""

    title: str
    sections: list[Section] = field(default_factory=list)
    intro: list[Block] = field(default_factory=list)

    def to_markdown(self) -> str:
        """The document as Markdown (the report folder's README.md)."""
        out = [f"# {self.title}", ""]
        for block in self.intro:
            out += [_markdown_block(block), ""]
        for section in self.sections:
            out += [f"## {section.title}", ""]
            for block in section.blocks:
                out += [_markdown_block(block), ""]
        return "\n".join(out).rstrip() + "\n"

    def to_html(self, root: str | Path) -> str:
        """The document as one self-contained HTML page; figures read from ``root`` inlined."""
        import jinja2

        env = jinja2.Environment(
            loader=jinja2.PackageLoader("demosift.experiments", "templates"),
            autoescape=True,
            trim_blocks=True,
            lstrip_blocks=True,
        )
        env.filters["inline"] = inline_html
        env.filters["png_data"] = lambda path: base64.b64encode(
            (Path(root) / path).read_bytes()
        ).decode("ascii")
        env.tests["table"] = lambda b: isinstance(b, Table)
        env.tests["bullets"] = lambda b: isinstance(b, Bullets)
        env.tests["figure"] = lambda b: isinstance(b, Figure)
        return env.get_template("report.html.j2").render(doc=self)

    def write(self, out: str | Path) -> tuple[Path, Path]:
        """Write ``README.md`` and ``index.html`` into ``out`` (atomically); their paths."""
        out = Path(out)
        paths = out / "README.md", out / "index.html"
        with atomic_file(paths[0]) as tmp:
            tmp.write_text(self.to_markdown())
        with atomic_file(paths[1]) as tmp:
            tmp.write_text(self.to_html(out))
        return paths


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _markdown_block(block: Block) -> str:
    if isinstance(block, Table):
        return block.to_markdown()
    if isinstance(block, Bullets):
        return "\n".join(f"- {item}" for item in block.items)
    if isinstance(block, Figure):
        return f"![{block.caption}]({block.path})\n\n*{block.caption}*"
    return str(block)


def inline_html(text: Any) -> Any:
    """Escape ``text`` and turn Markdown's inline ``**b**``, ``*i*`` and ```c``` into HTML."""
    from markupsafe import Markup, escape

    out = str(escape(str(text)))
    out = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", out)
    out = re.sub(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])", r"<i>\1</i>", out)
    out = re.sub(r"`(.+?)`", r"<code>\1</code>", out)
    return Markup(out)
