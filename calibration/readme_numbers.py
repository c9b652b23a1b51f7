"""The tables of numbers that ``calibration/README.md`` quotes from the code.

Each table sits between ``<!-- generated:NAME -->`` and ``<!-- end:NAME -->`` in the README.
``python -m calibration.readme_numbers --write`` regenerates them (``make readme-numbers``);
``--check`` exits 1 when the README is stale, and a test does the same check.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from . import paper, workflow
from .design import box_behnken
from .rsm import fit_rsm

README = Path(__file__).resolve().parent / "README.md"
_LABELS = {"pellet": "pellet (Table 7 as printed)", "sinter": "sinter (Table 7)",
           "mixture": "mixture (refit of C.3, paper terms)"}


def _point(names, values) -> str:
    return ", ".join(f"{p} {v:.3g}" for p, v in zip(names, values, strict=True))


def desirability_tables() -> dict[str, str]:
    """The desirability table and the solution-set table, from the three-step workflow."""
    out = workflow.run_workflow()
    d_rows = ["| model | KPIs in D | D at Table 9 (d_i) | grid D | D at our optimum | "
              "our optimum (physical) | paper D |", "|---|---|---|---|---|---|---|"]
    s_rows = ["| model | points (D >= 0.9 max) | spread of each parameter over the set |",
              "|---|---|---|"]
    for name, step in out.items():
        res, t9 = step["result"], step["at_table9"]
        d9 = ", ".join(f"{k} {v:.3f}" for k, v in t9["d"].items())
        d_rows.append(f"| {_LABELS[name]} | {', '.join(res.d)} | {t9['D']:.3f} ({d9}) | "
                      f"{res.grid_best_D:.3f} | {res.D:.4f} | "
                      f"{_point(res.parameters, res.best_physical)} | "
                      f"{paper.table9(name)['overall_desirability']:g} |")
        spread = ", ".join(f"{p} {s['min']:.3g}-{s['max']:.3g}"
                           for p, s in res.solution_set.spread.items())
        s_rows.append(f"| {name} | {res.solution_set.size} | {spread} |")
    return {"desirability": "\n".join(d_rows), "solution-set": "\n".join(s_rows)}


def selection_table() -> str:
    """Automatic selection on Table C.3 against the paper's term sets."""
    cfg = workflow.load_step("mixture")
    d = box_behnken(3, factors=cfg.factors)
    c3 = paper.table("dem_results_table_c3.csv")
    rows = ["| KPI | paper | stepwise | backward | AICc | stepwise at alpha 0.05 |",
            "|---|---|---|---|---|---|"]
    for kpi in ("t_d", "m_h", "MSE"):
        tr = cfg.transforms.get(kpi, 1.0)
        cells = [", ".join(t for t in paper.table7_terms("mixture", kpi, cfg.factors) if t != "1")]
        for method, alpha in (("stepwise", None), ("backward", None), ("aicc", None),
                              ("stepwise", 0.05)):
            m = fit_rsm(d.x, c3.col(kpi), factors=cfg.factors, response=kpi, select=method,
                        alpha_enter=alpha, transform=tr)
            cells.append(", ".join(t for t in m.names if t != "1")
                         + f" (adj R² {m.rsquared_adj:.3f})")
        label = kpi if tr == 1.0 else f"{kpi}^{tr:g}"
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def generated() -> dict[str, str]:
    return {**desirability_tables(), "selection": selection_table()}


def render(text: str, blocks: dict[str, str]) -> str:
    """``text`` with every generated block replaced; a block the text lacks is an error."""
    for name, body in blocks.items():
        pat = re.compile(rf"(<!-- generated:{name} -->\n).*?(<!-- end:{name} -->)", re.S)
        if not pat.search(text):
            raise ValueError(f"README has no '<!-- generated:{name} -->' block")
        text = pat.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="regenerate or check the README's numbers")
    ap.add_argument("--write", action="store_true", help="rewrite the README's blocks")
    ap.add_argument("--check", action="store_true", help="exit 1 if they are stale")
    args = ap.parse_args(argv)
    text = README.read_text()
    new = render(text, generated())
    if args.write:
        README.write_text(new)
    elif new != text:
        print(f"{README}: generated tables are stale; run python -m calibration.readme_numbers "
              f"--write", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
