"""The Python examples of docs/python.md and README.md run as written.

A block right after a `<!-- needs ... -->` line needs a board or a running
simulator; those are compiled, not run."""

from __future__ import annotations

import re
from pathlib import Path
from typing import List, Tuple

import pytest

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"(<!-- needs [^>]*-->\n)?```python\n(.*?)```", re.S)


def blocks(name: str) -> List[Tuple[str, bool, str]]:
    text = (ROOT / name).read_text()
    out = []
    for m in BLOCK.finditer(text):
        line = text.count("\n", 0, m.start(2)) + 1
        out.append((f"{name}:{line}", m.group(1) is None, m.group(2)))
    return out


EXAMPLES = blocks("docs/python.md") + blocks("README.md")


def test_there_are_examples() -> None:
    assert sum(run for _, run, _ in EXAMPLES) >= 12
    assert any(where.startswith("README.md") for where, _, _ in EXAMPLES)


@pytest.mark.parametrize("where,run,code", EXAMPLES, ids=[w for w, _, _ in EXAMPLES])
def test_example(where: str, run: bool, code: str, capsys: pytest.CaptureFixture[str]) -> None:
    compiled = compile(code, where, "exec")
    if run:
        exec(compiled, {"__name__": "__doc_example__"})
