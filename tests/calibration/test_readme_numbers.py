"""The tables of numbers in calibration/README.md are what the code produces now."""

import re

from calibration import readme_numbers

_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
_OPTIMUM = 5  # the desirability table's column "our optimum (physical)"


def _close(a: str, b: str) -> bool:
    """Equal to the last printed digit of ``a``, or within 1 %."""
    digits = len(a.split(".")[1].split("e")[0]) if "." in a else 0
    step = 10.0 ** -digits * (10.0 ** int(a.split("e")[1]) if "e" in a else 1.0)
    return abs(float(a) - float(b)) <= max(step, 0.01 * abs(float(a)))


def _table(text: str, name: str) -> list[list[str]]:
    block = text.split(f"<!-- generated:{name} -->")[1].split(f"<!-- end:{name} -->")[0]
    return [[c.strip() for c in line.strip("|").split("|")]
            for line in block.strip().splitlines()[2:]]


def test_readme_tables_are_current():
    """The text must match exactly and each number to its last printed digit or 1 %, except the
    optimum's location: along a direction where D is nearly flat the optimiser ends anywhere in
    the solution set (measured: mu_r_PW 0.514 in one process, 0.675 in a test worker whose XLA
    flags differed), so a location, the code's and the README's, must lie inside the solution
    set's spread printed in the README instead."""
    text = readme_numbers.README.read_text()
    fresh = readme_numbers.render(text, readme_numbers.generated())
    assert _NUMBER.sub("#", fresh) == _NUMBER.sub("#", text), (
        "stale: run python -m calibration.readme_numbers --write")
    located = {}
    for name in ("desirability", "solution-set", "selection"):
        for new, old in zip(_table(fresh, name), _table(text, name), strict=True):
            for k, (a_cell, b_cell) in enumerate(zip(new, old, strict=True)):
                if name == "desirability" and k == _OPTIMUM:
                    for cell in (a_cell, b_cell):  # the code's and the README's
                        located.setdefault(new[0].split()[0], []).append(dict(
                            (p, float(v)) for p, v in (kv.split() for kv in cell.split(", "))))
                    continue
                for a, b in zip(_NUMBER.findall(a_cell), _NUMBER.findall(b_cell), strict=True):
                    assert _close(a, b), (f"stale: {b} in the README ({name}), {a} now; run "
                                          "python -m calibration.readme_numbers --write")
    spreads = {row[0]: row[2] for row in _table(text, "solution-set")}
    for model, points in located.items():
        for p, v in ((p, v) for point in points for p, v in point.items()):
            lo, hi = re.search(rf"{p} (-?[\d.e+-]+?)-(-?[\d.]+(?:e[-+]?\d+)?)",
                               spreads[model]).groups()
            assert float(lo) - 0.01 <= v <= float(hi) + 0.01, (model, p, v, lo, hi)
