"""
Every ``python`` code block of README.md and docs/**/*.md runs as written, so that no snippet rots.

Each block runs alone, in a fresh namespace and an empty working directory, as a reader pasting it would run it.
Two comments on the line before a block's opening fence change that:

- ``<!-- no-test -->``: the block is not run (for output samples or code that needs what CI lacks);
- ``<!-- continues -->``: the block goes on from the previous block of the same file (same namespace), as a reader
  following the page would run it.

Blocks that train must stay short (they run in CI): shorten a step count in the text rather than skip the block.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import pytest

ROOT = Path(__file__).resolve().parent.parent
FENCE = re.compile(r"^```\s*python\s*$")
MARKER = re.compile(r"^<!--\s*(no-test|continues)\s*-->$")


@dataclass
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    code: str
    marker: str | None


@dataclass
class Chain:
    """A block and the blocks that continue it: run one after the other in one namespace."""

    blocks: list[Block] = field(default_factory=list)

    @property
    def name(self) -> str:
        first = self.blocks[0]
        return f"{first.path.relative_to(ROOT)}:{first.line}"


def python_blocks(path: Path) -> list[Block]:
    """The ``python`` blocks of a Markdown file, with the marker comment before each (if any)."""
    lines = path.read_text().splitlines()
    blocks, index = [], 0
    while index < len(lines):
        if FENCE.match(lines[index].strip()):
            start = index
            previous = next((lines[k].strip() for k in range(start - 1, -1, -1) if lines[k].strip()), "")
            marker = MARKER.match(previous)
            index += 1
            body = []
            while index < len(lines) and lines[index].strip() != "```":
                body.append(lines[index])
                index += 1
            if index == len(lines):
                raise ValueError(f"{path}:{start + 1}: a python block is never closed")
            blocks.append(Block(path, start + 1, "\n".join(body) + "\n", marker.group(1) if marker else None))
        index += 1
    return blocks


def documentation_files() -> list[Path]:
    files = [ROOT / "README.md"]
    docs = ROOT / "docs"
    if docs.is_dir():
        files += sorted(docs.rglob("*.md"))
    return [path for path in files if path.is_file()]


def chains() -> list[Chain]:
    found: list[Chain] = []
    for path in documentation_files():
        for block in python_blocks(path):
            if block.marker == "no-test":
                continue
            if block.marker == "continues":
                if not found or found[-1].blocks[0].path != path:
                    raise ValueError(f"{path}:{block.line}: '<!-- continues -->' before the file's first tested block")
                found[-1].blocks.append(block)
            else:
                found.append(Chain([block]))
    return found


CHAINS = chains()


def test_the_readme_has_tested_blocks() -> None:
    readme = [block for chain in CHAINS for block in chain.blocks if block.path.name == "README.md"]
    examples = [block for chain in CHAINS for block in chain.blocks if block.path.name == "examples.md"]
    assert len(readme) >= 1 and len(examples) >= 5  # README keeps the quick start; the examples moved to the docs


def test_markers_are_found(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text(
        "text\n```python\nx = 1\n```\n\n<!-- continues -->\n\n```python\ny = x + 1\n```\n"
        "<!-- no-test -->\n```python\nraise SystemExit\n```\n```bash\nls\n```\n"
    )
    blocks = python_blocks(page)
    assert [(block.line, block.marker, block.code) for block in blocks] == [
        (2, None, "x = 1\n"),
        (8, "continues", "y = x + 1\n"),
        (12, "no-test", "raise SystemExit\n"),
    ]


@pytest.mark.parametrize("chain", CHAINS, ids=[chain.name for chain in CHAINS])
def test_documentation_block_runs(chain: Chain, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    matplotlib.use("Agg")  # blocks that draw must not open windows
    monkeypatch.chdir(tmp_path)  # files the blocks write (models, logs) go to an empty folder
    namespace: dict = {"__name__": "__main__"}
    for block in chain.blocks:
        code = compile(block.code, f"{block.path.relative_to(ROOT)}:{block.line}", "exec")
        try:
            exec(code, namespace)
        except Exception as error:
            raise AssertionError(
                f"the python block at {block.path.relative_to(ROOT)}:{block.line} fails as written: {error!r}"
            ) from error
