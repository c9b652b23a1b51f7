"""Reading the CSV tables the toolkit exchanges: comment headers (``#``), a ``run`` column.

Every check here runs before any computation and names the offending row and column, so a
bad export from EDEM, LIGGGHTS or our own simulator fails with a message a user can act on.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Table:
    """A numeric table: ``columns`` names, ``data`` (n_rows, n_cols), ``comments`` header lines.

    ``rows`` holds the 1-based line number each data row came from, for error messages.
    """

    columns: list[str]
    data: np.ndarray
    comments: list[str]
    rows: list[int]
    source: str = "<table>"

    def col(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise ValueError(f"{self.source}: no column {name!r} (columns: {self.columns})")
        return self.data[:, self.columns.index(name)]

    def __len__(self) -> int:
        return self.data.shape[0]


def read_table(path_or_text: str | Path, *, allow_empty: bool = False) -> Table:
    """Read a CSV with optional ``#`` comment lines. Empty cells are NaN only if ``allow_empty``.

    Non-numeric columns (such as ``model``) are not supported here; use :func:`read_records`.
    """
    text, source = _text(path_or_text)
    comments, lines, linenos = [], [], []
    for n, line in enumerate(text.splitlines(), start=1):
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            lines.append(line)
            linenos.append(n)
    if not lines:
        raise ValueError(f"{source}: no header row")
    reader = list(csv.reader(lines))
    columns = [c.strip() for c in reader[0]]
    data = np.empty((len(reader) - 1, len(columns)))
    for r, (cells, lineno) in enumerate(zip(reader[1:], linenos[1:], strict=True)):
        if len(cells) != len(columns):
            raise ValueError(
                f"{source} line {lineno}: {len(cells)} cells, header has {len(columns)}"
            )
        for c, cell in enumerate(cells):
            cell = cell.strip()
            if cell == "" or cell.lower() == "nan":
                if not allow_empty:
                    raise ValueError(
                        f"{source} line {lineno} (row {r + 1}), column {columns[c]!r}: "
                        f"missing or NaN value"
                    )
                data[r, c] = math.nan
                continue
            try:
                data[r, c] = float(cell)
            except ValueError:
                raise ValueError(
                    f"{source} line {lineno} (row {r + 1}), column {columns[c]!r}: "
                    f"{cell!r} is not a number"
                ) from None
    return Table(columns, data, comments, linenos[1:], source)


def read_records(path_or_text: str | Path) -> list[dict[str, str]]:
    """Rows of a CSV with ``#`` comments as string dicts (for mixed text/number tables)."""
    text, _ = _text(path_or_text)
    body = "\n".join(line for line in text.splitlines() if not line.startswith("#"))
    return [{k.strip(): v.strip() for k, v in row.items()} for row in csv.DictReader(
        io.StringIO(body))]


def _text(path_or_text: str | Path) -> tuple[str, str]:
    if isinstance(path_or_text, Path) or "\n" not in str(path_or_text):
        path = Path(path_or_text)
        return path.read_text(), str(path)
    return str(path_or_text), "<text>"


@dataclass
class Responses:
    """Responses aligned to a design: ``y[kpi]`` (n_obs,), ``run_index`` (n_obs,) into the design.

    With replicates, ``n_obs`` is the number of result rows; with run means it is the number of
    runs.
    """

    kpis: list[str]
    y: dict[str, np.ndarray]
    run_index: np.ndarray


def align_results(
    design_runs: Sequence[int],
    results: Table,
    kpis: Sequence[str] | None = None,
    *,
    allow_nan: bool = False,
) -> Responses:
    """Match a results table (``run`` column, one row per run or per replicate) to the design.

    Raises ValueError for results whose run is not in the design (mismatched ids), design runs
    without any result (missing runs) and NaN responses, naming the row and column.
    """
    runs = results.col("run")
    design_runs = [int(r) for r in design_runs]
    pos = {r: i for i, r in enumerate(design_runs)}
    if kpis is None:
        kpis = [c for c in results.columns if c not in ("run", "replicate")]
    for k in kpis:
        results.col(k)  # raises on an unknown column
    index = np.empty(len(results), dtype=int)
    for r, (run, line) in enumerate(zip(runs, results.rows, strict=True)):
        if not float(run).is_integer() or int(run) not in pos:
            raise ValueError(
                f"{results.source} line {line} (row {r + 1}), column 'run': run id {run:g} "
                f"is not in the design (design runs {design_runs[0]}..{design_runs[-1]})"
            )
        index[r] = pos[int(run)]
    _check_duplicates(results, runs)
    missing = sorted(set(range(len(design_runs))) - set(index.tolist()))
    if missing:
        names = ", ".join(str(design_runs[m]) for m in missing[:10])
        raise ValueError(
            f"{results.source}: column 'run': design runs without results: {names}"
            + (" ..." if len(missing) > 10 else "")
        )
    y = {}
    for k in kpis:
        v = results.col(k)
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size and not allow_nan:
            r = int(bad[0])
            raise ValueError(
                f"{results.source} line {results.rows[r]} (row {r + 1}, run "
                f"{int(runs[r])}), column {k!r}: response is NaN or missing"
            )
        y[k] = v.copy()
    return Responses(list(kpis), y, index)


def _check_duplicates(results: Table, runs: np.ndarray) -> None:
    """A run twice without a ``replicate`` column, or a (run, replicate) pair twice, is an
    export error: taken as a replicate it would invent pure error."""
    rep = "replicate" in results.columns
    keys = list(zip(runs.tolist(), results.col("replicate").tolist())) if rep else runs.tolist()
    first: dict[object, int] = {}
    for r, key in enumerate(keys):
        if key in first:
            a = first[key]
            what = (f"run {int(key[0])}, replicate {key[1]:g}" if rep else
                    f"run {int(key)} (no 'replicate' column, so one row per run)")
            raise ValueError(f"{results.source}: {what} appears twice, rows {a + 1} (line "
                             f"{results.rows[a]}) and {r + 1} (line {results.rows[r]})")
        first[key] = r
