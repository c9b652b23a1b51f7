"""The tables of numbers in calibration/README.md are what the code produces now."""

from calibration import readme_numbers


def test_readme_tables_are_current():
    text = readme_numbers.README.read_text()
    assert readme_numbers.render(text, readme_numbers.generated()) == text, (
        "stale: run python -m calibration.readme_numbers --write")
