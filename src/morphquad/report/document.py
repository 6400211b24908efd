"""A tiny report document: headings, paragraphs, tables and figures, rendered to Markdown and to
a self-contained HTML page (figures embedded as base64)."""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Document:
    """Blocks in order: ("h", level, text) | ("p", text) | ("table", header, rows) | ("img", path, caption)."""

    title: str
    blocks: list = field(default_factory=list)

    def heading(self, text: str, level: int = 2) -> None:
        """Add a heading."""
        self.blocks.append(("h", level, text))

    def para(self, text: str) -> None:
        """Add a paragraph."""
        self.blocks.append(("p", text))

    def table(self, header: list[str], rows: list[list]) -> None:
        """Add a table (cells are converted with ``str``)."""
        self.blocks.append(("table", [str(h) for h in header], [[str(c) for c in r] for r in rows]))

    def link(self, text: str, href: str, label: str) -> None:
        """Add a paragraph ``text`` followed by a link to ``href`` (relative) shown as ``label``."""
        self.blocks.append(("a", text, href, label))

    def image(self, path: Path, caption: str) -> None:
        """Add a figure (PNG path, relative links in Markdown)."""
        self.blocks.append(("img", Path(path), caption))

    def markdown(self, base: Path) -> str:
        """Markdown with figures linked relative to ``base``."""
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            if b[0] == "h":
                out += ["#" * b[1] + " " + b[2], ""]
            elif b[0] == "p":
                out += [b[1], ""]
            elif b[0] == "a":
                out += [f"{b[1]} [{b[3]}]({b[2]})", ""]
            elif b[0] == "table":
                out.append("| " + " | ".join(b[1]) + " |")
                out.append("| " + " | ".join("---" for _ in b[1]) + " |")
                out += ["| " + " | ".join(r) + " |" for r in b[2]]
                out.append("")
            else:
                rel = b[1].relative_to(base) if b[1].is_relative_to(base) else b[1]
                out += [f"![{b[2]}]({rel.as_posix()})", f"*{b[2]}*", ""]
        return "\n".join(out)

    def html(self) -> str:
        """One self-contained HTML page."""
        esc = html.escape
        out = [
            "<!DOCTYPE html><html><head><meta charset='utf-8'>",
            f"<title>{esc(self.title)}</title>",
            "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
            "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #999;padding:3px 8px;"
            "text-align:right}th{background:#eee}img{max-width:100%}figcaption{font-style:italic}</style>",
            "</head><body>",
            f"<h1>{esc(self.title)}</h1>",
        ]
        for b in self.blocks:
            if b[0] == "h":
                out.append(f"<h{b[1]}>{esc(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                out.append(f"<p>{esc(b[1])}</p>")
            elif b[0] == "a":
                out.append(f"<p>{esc(b[1])} <a href='{esc(b[2])}'>{esc(b[3])}</a></p>")
            elif b[0] == "table":
                out.append("<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in b[1]) + "</tr>")
                out += ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in b[2]]
                out.append("</table>")
            else:
                data = base64.b64encode(b[1].read_bytes()).decode("ascii")
                out.append(
                    f"<figure><img src='data:image/png;base64,{data}' alt='{esc(b[2])}'>"
                    f"<figcaption>{esc(b[2])}</figcaption></figure>"
                )
        out.append("</body></html>")
        return "\n".join(out)
