"""The code cites the method by "docs/method.md section N": every such section exists, with its stable label."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
METHOD = ROOT / "docs" / "method.md"
CITED_IN = ("sb3_friq", "tests", "benchmarks", "scripts")
# "docs/method.md section 6", "``docs/method.md`` sections 3-5", "docs/method.md sections 2, 5, 7"
REFERENCE = re.compile(r"docs/method\.md`{0,2} sections? (\d+(?:\.\d+)?(?:(?:-|, | and )\d+(?:\.\d+)?)*)")


def _sections() -> set[str]:
    return set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", METHOD.read_text(encoding="utf-8"), flags=re.MULTILINE))


def _cited() -> dict[str, set[str]]:
    cited: dict[str, set[str]] = {}
    for folder in CITED_IN:
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix not in (".py", ".md", ".yml") or "results" in path.parts or path == Path(__file__).resolve():
                continue
            for match in REFERENCE.finditer(path.read_text(encoding="utf-8")):
                numbers: set[str] = set()
                for part in re.split(r", | and ", match.group(1)):
                    if "-" in part:
                        low, high = part.split("-")
                        numbers.update(str(n) for n in range(int(low), int(high) + 1))
                    else:
                        numbers.add(part)
                cited.setdefault(str(path.relative_to(ROOT)), set()).update(numbers)
    return cited


def test_method_has_the_numbered_sections_and_labels() -> None:
    text = METHOD.read_text(encoding="utf-8")
    assert {str(n) for n in range(1, 9)} | {"6.1", "6.2"} <= _sections()
    for label in ("method-vague-environment", "method-five", "method-update", "method-construction", "method-reduction"):
        assert f"({label})=" in text, label
    for equation in ("(2)", "(8)", "(9)", "(10)", "(11)"):
        assert f"\\tag{{{equation[1:-1]}}}" in text, equation
    assert "(6)" in text


def test_every_cited_section_exists() -> None:
    cited = _cited()
    assert len(cited) >= 10, cited  # the references are found at all
    sections = _sections()
    missing = {path: sorted(numbers - sections) for path, numbers in cited.items() if numbers - sections}
    assert not missing, missing


def test_no_reference_to_a_file_outside_the_repository() -> None:
    for folder in CITED_IN:
        for path in (ROOT / folder).rglob("*.py"):
            if path == Path(__file__).resolve():
                continue
            text = path.read_text(encoding="utf-8")
            assert "FRIQ_SPEC" not in text and "spec section" not in text.lower(), path
