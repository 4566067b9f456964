"""Tables for the terminal and for `--json`: one `Table` renders either way."""

from __future__ import annotations

from dataclasses import dataclass, field


def fmt(v: object, digits: int = 2) -> str:
    """A cell as text: None is '-', a float has `digits` decimals, a (mean, std) pair reads
    'mean +- std'."""
    if v is None:
        return "-"
    if isinstance(v, tuple) and len(v) == 2:
        return "-" if v[0] is None else f"{v[0]:.{digits}f} +- {v[1]:.{digits}f}"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def table(headers: list[str], rows: list[list[object]], digits: int = 2) -> str:
    cells = [headers] + [[fmt(v, digits) for v in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    line = lambda r: "  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths)))
    return "\n".join([line(cells[0]), "  ".join("-" * w for w in widths)] + [line(r) for r in cells[1:]])


def _json_cell(v: object) -> object:
    if isinstance(v, tuple) and len(v) == 2:
        return {"mean": v[0], "std": v[1]}
    if hasattr(v, "item"):  # numpy scalars
        return v.item()
    return v


@dataclass
class Table:
    """Headers and rows with an optional title; cells are numbers, text, None or (mean, std)."""

    headers: list[str]
    rows: list[list[object]]
    title: str = ""
    digits: int = 2
    notes: list[str] = field(default_factory=list)  # lines printed under the table

    def text(self) -> str:
        body = table(self.headers, self.rows, self.digits)
        return "\n".join(([self.title] if self.title else []) + [body] + self.notes)

    def as_json(self) -> dict:
        return {"title": self.title, "headers": self.headers,
                "rows": [[_json_cell(v) for v in r] for r in self.rows], "notes": self.notes}
