"""The documentation stays true to the code: docs/equations.md names functions that exist and whose
docstrings name the equation, the docs' links resolve, and nothing points outside the repository."""
from __future__ import annotations

import importlib
import inspect
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EQUATIONS = ROOT / "docs" / "equations.md"


def _strip_parentheses(text: str) -> str:
    while True:
        shorter = re.sub(r"\([^()]*\)", "", text)
        if shorter == text:
            return text
        text = shorter


def equation_map() -> list[tuple[int, str, str]]:
    """``(equation, module, qualname)`` for every function the table says implements an
    equation: the cells read "`file.py`: `name`, `name`; `other.py`: `name`"."""
    table = EQUATIONS.read_text(encoding="utf-8").split("## Names")[0]
    out = []
    for row in table.splitlines():
        m = re.match(r"\| \((\d+)\) \|[^|]*\|(.*)\|\s*$", row)
        if not m:
            continue
        cell = _strip_parentheses(m.group(2))
        for part in re.finditer(r"`((?:greens/)?\w+)\.py`: ((?:`[\w.]+`(?:, | and |,? )?)+)",
                                cell):
            module = "pairflow.solver." + part.group(1).replace("/", ".").removesuffix(".__init__")
            module = module.replace("greens.__init__", "greens")
            for name in re.findall(r"`([\w.]+)`", part.group(2)):
                out.append((int(m.group(1)), module, name))
    return out


MAP = equation_map()


def test_the_equation_map_is_read():
    # the table lists the paper's 22 equations; most are implemented by named functions
    assert len({eq for eq, _, _ in MAP}) >= 15, MAP


@pytest.mark.parametrize("eq, module, name", MAP, ids=[f"Eq{e}-{n}" for e, _, n in MAP])
def test_each_mapped_function_exists_and_names_its_equation(eq, module, name):
    obj = importlib.import_module(module)
    for attr in name.split("."):
        obj = getattr(obj, attr)  # AttributeError: the table names what the code no longer has
    doc = inspect.getdoc(obj) or ""
    cited = {int(n) for ref in re.findall(r"Eqs?\.\s*((?:\(\d+\)(?:,\s*|\s*and\s*|–)?)+)", doc)
             for n in re.findall(r"\((\d+)\)", ref)}
    assert eq in cited, f"{module}.{name}'s docstring does not name paper Eq. ({eq}): {cited}"


def test_a_function_the_map_does_not_hold_fails_the_check():
    # the must-fail twin: a real function whose docstring names no equation
    with pytest.raises(AssertionError, match="does not name"):
        test_each_mapped_function_exists_and_names_its_equation(12, "pairflow.solver.curve",
                                                                "fourier_resample")


def test_doc_links_resolve():
    bad = []
    for md in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
               ROOT / "tests" / "data" / "README.md", ROOT / "static" / "README.md"]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", md.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+://", target):
                continue
            if not (md.parent / target).exists():
                bad.append(f"{md.relative_to(ROOT)} → {target}")
    assert not bad, bad


def test_nothing_in_the_repository_reads_or_links_outside_it():
    listed = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    files = (listed.stdout.split() if listed.returncode == 0 else  # not a git checkout: walk it
             [str(f.relative_to(ROOT)) for f in ROOT.rglob("*") if ".git" not in f.parts])
    pattern = re.compile(r"\.\./shared|shared/(docs|reference|paper)")
    hits = [f for f in files if f != "tests/test_docs.py" and (ROOT / f).is_file()
            and (ROOT / f).suffix in {".py", ".md", ".toml", ".txt", ""}
            and pattern.search((ROOT / f).read_text(encoding="utf-8", errors="replace"))]
    assert not hits, hits
