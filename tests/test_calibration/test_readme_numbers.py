"""The tables of numbers in calibration/README.md are what the code produces now."""

import re

from calibration import readme_numbers

_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def test_readme_tables_are_current():
    """The text must match exactly and each number to its last printed digit or 1 %: an
    optimum found by Nelder-Mead along a direction where D is nearly flat can move in its last
    digits with the round-off of another machine's libraries, a stale table by far more."""
    text = readme_numbers.README.read_text()
    fresh = readme_numbers.render(text, readme_numbers.generated())
    assert _NUMBER.sub("#", fresh) == _NUMBER.sub("#", text), (
        "stale: run python -m calibration.readme_numbers --write")
    for a, b in zip(_NUMBER.findall(fresh), _NUMBER.findall(text), strict=True):
        digits = len(a.split(".")[1].split("e")[0]) if "." in a else 0
        step = 10.0 ** -digits * (10.0 ** int(a.split("e")[1]) if "e" in a else 1.0)
        assert abs(float(a) - float(b)) <= max(step, 0.01 * abs(float(a))), (
            f"stale: {b} in the README, {a} now; run python -m calibration.readme_numbers "
            "--write")
