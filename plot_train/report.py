"""Run reports: every command that does real work leaves ``report.md`` in its output folder.

A report is a title, the configuration as YAML, markdown tables and a timing table; pictures sit
beside it as PNG files and are linked from it.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from plot_train.data.atomic import atomic_write_text


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]], floatfmt: str = "{:.2f}") -> str:
    """A GitHub markdown table; floats are formatted with ``floatfmt``."""

    def cell(v: Any) -> str:
        if isinstance(v, float):
            return floatfmt.format(v)
        return str(v)

    lines = ["| " + " | ".join(map(str, header)) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


@dataclass
class Report:
    """Collects sections and timings of one run, then writes ``OUT/report.md``."""

    title: str
    out_dir: Path
    config: dict | None = None
    sections: list[tuple[str, str]] = field(default_factory=list)
    timings: list[tuple[str, float]] = field(default_factory=list)
    images: list[tuple[str, str]] = field(default_factory=list)
    _t0: float = field(default_factory=time.perf_counter)  # start of the run (see ``started_seconds_ago``)

    def started_seconds_ago(self, seconds: float) -> None:
        """Date the run's start back (a report made after the work it reports)."""
        self._t0 = time.perf_counter() - float(seconds)

    def add(self, heading: str, markdown: str) -> None:
        self.sections.append((heading, markdown))

    def add_image(self, caption: str, path: str | Path) -> None:
        self.images.append((caption, Path(path).name))

    def time(self, stage: str, seconds: float) -> None:
        self.timings.append((stage, float(seconds)))

    def render(self) -> str:
        import yaml

        parts = [f"# {self.title}", "", f"Machine: {platform.node()} ({platform.machine()}, Python {platform.python_version()})", ""]
        if self.config is not None:
            parts += ["## Configuration", "", "```yaml", yaml.safe_dump(self.config, sort_keys=False).rstrip(), "```", ""]
        for heading, md in self.sections:
            parts += [f"## {heading}", "", md.rstrip(), ""]
        for caption, name in self.images:
            parts += [f"![{caption}]({name})", ""]
        if self.timings:
            total = time.perf_counter() - self._t0
            rows = [(s, f"{t:.1f}") for s, t in self.timings] + [("total (wall)", f"{total:.1f}")]
            parts += ["## Timings (s)", "", markdown_table(["stage", "seconds"], rows), ""]
        return "\n".join(parts)

    def write(self) -> Path:
        return atomic_write_text(Path(self.out_dir) / "report.md", self.render())
