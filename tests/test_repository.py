"""The repository's own promises: the product speaks of itself, stays inside the
checkout, and its benchmarks are importable tools."""

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PRODUCT = ["README.md", "Makefile", "pyproject.toml", ".ci", "docs", "cooptele", "configs", "tests",
           "experiments", "scripts", "notebooks"]
# Development history: numbered sessions, rounds, issues, lettered stages.
HISTORY = re.compile(r"\bsessions? \d+|\bround \d+\b|\bissue[- ]#?\d+\b|\bstage [A-Z]\d?\b", re.IGNORECASE)
BENCHMARKS = ["bench_closed_loop", "bench_allocation", "bench_ipm_loop", "compare_allocators",
              "sweep_pallas_tiles"]


def _product_files():
    for top in PRODUCT:
        p = ROOT / top
        files = [p] if p.is_file() else sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else []
        for f in files:
            if "__pycache__" in f.parts or f.suffix in (".png", ".npz", ".parquet", ".mp4", ".gif"):
                continue
            yield f


def _text(f):
    try:
        return f.read_text()
    except UnicodeDecodeError:
        return ""


def test_no_development_history_in_the_product():
    hits = []
    for f in _product_files():
        if f.name == "test_repository.py" or (f.suffix == ".json" and "results" in f.parts):
            continue  # this file names the pattern; benchmark JSON records the command line it ran
        for n, line in enumerate(_text(f).splitlines(), 1):
            if HISTORY.search(line):
                hits.append(f"{f.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    assert not hits, "development history in the product:\n" + "\n".join(hits[:20])


def test_nothing_refers_outside_the_repository():
    hits = [f"{f.relative_to(ROOT)}:{n}" for f in _product_files() if f.name != "test_repository.py"
            for n, line in enumerate(_text(f).splitlines(), 1) if "../shared" in line]
    assert not hits, hits


def test_readme_is_a_users_page():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 150
    assert "make test" in readme and "make demo" in readme
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make test" in ci  # CI runs the README's test command


@pytest.mark.parametrize("name", BENCHMARKS)
def test_benchmarks_are_importable_modules_with_help(name, capsys):
    mod = importlib.import_module(f"experiments.{name}")
    with pytest.raises(SystemExit) as e:
        mod.main(["--help"])
    out = capsys.readouterr().out
    assert e.value.code == 0 and "usage:" in out
    assert "--out" in out  # every benchmark writes its JSON where it is told


def test_importing_cooptele_prints_nothing():
    p = subprocess.run([sys.executable, "-c", "import cooptele.sim.loop, experiments.baseline_numpy"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout == "" and "warp" not in p.stderr
