"""Packaging checks that need no Docker engine: README, CI, Dockerfile and pyproject agree."""
from __future__ import annotations

import json
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from packaging.specifiers import SpecifierSet

ROOT = Path(__file__).resolve().parents[1]
SERVE_LINE = "pip install . && pairflow serve"
TEST_LINE = 'pip install ".[test]" && python -m pytest'


def pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def readme_first_block() -> list[str]:
    """The command lines of README.md's first fenced code block."""
    text = (ROOT / "README.md").read_text()
    match = re.search(r"^```[^\n]*\n(.*?)^```", text, flags=re.S | re.M)
    assert match, "README.md has no fenced code block"
    lines = [ln.strip() for ln in match.group(1).splitlines()]
    return [ln for ln in lines if ln and not ln.startswith("#")]


def dockerfile() -> str:
    return (ROOT / "Dockerfile").read_text()


def test_readme_opens_with_the_two_command_lines():
    text = (ROOT / "README.md").read_text()
    before = text[: text.index("```")]
    # only the title and one sentence before the commands
    assert [ln for ln in before.splitlines() if ln.strip()][0].startswith("# ")
    assert len([ln for ln in before.splitlines() if ln.strip()]) == 2
    assert readme_first_block() == [SERVE_LINE, TEST_LINE]


def test_readme_keeps_the_benchmark_placeholder():
    assert "<!-- kernels-benchmark -->" in (ROOT / "README.md").read_text()


def test_ci_runs_the_readme_test_line():
    ci = ROOT / ".ci" / "run"
    out = subprocess.run(
        ["bash", str(ci), "--print-test-command"], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert out == readme_first_block()[1]
    subprocess.run(["bash", "-n", str(ci)], check=True)


def test_console_script_is_declared():
    project = pyproject()["project"]
    assert project["scripts"]["pairflow"] == "pairflow.app.cli:main"
    from pairflow.app.cli import main

    assert callable(main)


def test_pytest_config_skips_stress_and_registers_markers():
    ini = pyproject()["tool"]["pytest"]["ini_options"]
    assert ini["testpaths"] == ["tests"]
    assert "not stress" in ini["addopts"]
    names = {m.split(":")[0].strip() for m in ini["markers"]}
    assert {"e2e", "stress"} <= names


def test_docker_python_matches_requires_python():
    requires = SpecifierSet(pyproject()["project"]["requires-python"])
    match = re.search(r"^FROM\s+python:(\d+\.\d+)(?:[.-]\S*)?\s*$", dockerfile(), flags=re.M)
    assert match, "Dockerfile's base image is not python:X.Y-…"
    version = match.group(1)
    assert version in requires
    # the oldest Python the project supports is the one the image is built and checked with
    lowest = min(s.version for s in requires if s.operator == ">=")
    assert version == lowest


def docker_cmd_words() -> list[str]:
    """The words of the Dockerfile's CMD, as the shell inside ``sh -c`` splits them."""
    match = re.search(r"^CMD\s+(\[.*\])\s*$", dockerfile(), flags=re.M)
    assert match, "Dockerfile has no exec-form CMD"
    argv = json.loads(match.group(1))
    assert argv[:2] == ["sh", "-c"], "CMD should run through sh -c so that $PAIRFLOW_ORIGIN expands"
    words = shlex.split(argv[2])
    return words[1:] if words[0] == "exec" else words


def test_docker_cmd_runs_the_readme_serve_command():
    words = docker_cmd_words()
    serve = shlex.split(SERVE_LINE.split("&&")[-1])
    assert words[: len(serve)] == serve
    # the options are ones `pairflow serve` accepts, with the values the image needs
    from pairflow.app.cli import build_parser

    args = build_parser().parse_args(words[1:])
    assert (args.command, args.address, args.port) == ("serve", "0.0.0.0", 5006)
    assert args.origins == ["$PAIRFLOW_ORIGIN"]
    assert re.search(r"^ENV\b[^#]*PAIRFLOW_ORIGIN=", dockerfile(), flags=re.M | re.S)


def test_docker_copies_every_folder_the_package_is_built_from():
    # a folder missing from the build context makes `pip install .` in the image fail, which no
    # test here can build to see
    sources = {d.split("/")[0] for d in pyproject()["tool"]["setuptools"]["package-dir"].values()}
    copied = set(re.findall(r"^COPY\s+(\S+)\s+\./", dockerfile(), flags=re.M))
    assert sources and sources <= copied, sources - copied
    # the image's warm-up imports name modules the package has
    import importlib.util

    warm = re.findall(r"from (pairflow[\w.]*) import", dockerfile())
    assert warm and all(importlib.util.find_spec(m) is not None for m in warm), warm


def test_ci_lints_and_type_checks_before_the_tests():
    ci = (ROOT / ".ci" / "run").read_text()
    lint, types, tests = (ci.index("ruff check"), ci.index("mypy"),
                          ci.index('bash -c "set -euo pipefail; $test_cmd"'))
    assert lint < tests and types < tests


def test_docker_image_is_checked_and_configured():
    text = dockerfile()
    assert re.search(r"^HEALTHCHECK\b.*\n?.*/liveness", text, flags=re.M)
    assert re.search(r"^EXPOSE 5006$", text, flags=re.M)
    assert "NUMBA_CACHE_DIR=" in text and "NUMBA_NUM_THREADS=" in text
    assert re.search(r"^RUN pip install \.", text, flags=re.M)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    """A wheel built from a copy of the sources (so no build files land in the work tree)."""
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for pkg in ("src", "solver", "app", "static"):
        if (ROOT / pkg).is_dir():
            shutil.copytree(ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (whl,) = out.glob("pairflow-*.whl")
    return zipfile.ZipFile(whl)


def test_wheel_holds_one_namespace_and_the_entry_point(wheel):
    names = set(wheel.namelist())
    for path in ("__init__.py", "__main__.py", "solver/__init__.py", "solver/greens/__init__.py",
                 "solver/flow.py", "solver/sweep.py", "app/__init__.py", "app/cli.py",
                 "app/explorer/page.py", "static/__init__.py", "static/README.md"):
        assert f"pairflow/{path}" in names, f"pairflow/{path} is not in the wheel"
    # the precomputed phase diagrams the explorer shows ship with it, and the stationary states
    # "Recompute this W" continues from
    shipped = [*(ROOT / "static").glob("phase_diagram_*.json"),
               *(ROOT / "static").glob("phase_diagram_*.states.npz")]
    assert any(p.suffix == ".npz" for p in shipped)
    for path in shipped:
        assert f"pairflow/static/{path.name}" in names, path.name
    # nothing but pairflow (and its metadata) at the top of site-packages: no `solver`, no `app`
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == {"pairflow"}, top
    (entry_points,) = [n for n in names if n.endswith(".dist-info/entry_points.txt")]
    text = wheel.read(entry_points).decode()
    assert re.search(r"^pairflow\s*=\s*pairflow\.app\.cli:main$", text, flags=re.M)
    (metadata,) = [n for n in names if n.endswith(".dist-info/METADATA")]
    meta = wheel.read(metadata).decode()
    assert "Requires-Python: >=3.11" in meta
    for dep in ("numpy", "numba", "scipy", "panel", "bokeh", "holoviews", "param", "dask"):
        assert re.search(rf"^Requires-Dist: {dep}\b", meta, flags=re.M), dep
