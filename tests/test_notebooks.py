"""The notebooks as stored (no outputs, a parameter cell, the public API only) and the
commands' cheap refusals; executing them is tests/test_reports.py (slow tier)."""

import ast
import re
from pathlib import Path

import nbformat
import pytest

import cooptele as ct
from cooptele.cli import main
from cooptele.reports import render, report, runs

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_the_notebooks_are_there():
    assert {p.name for p in NOTEBOOKS} >= {"monte_carlo_report.ipynb", "gain_study.ipynb", "paper_reproduction.ipynb",
                                             "tuning.ipynb"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_a_notebook_is_stored_without_outputs_and_uses_the_public_api_only(path):
    book = nbformat.read(path, as_version=4)
    nbformat.validate(book)
    code = [c for c in book.cells if c.cell_type == "code"]
    for c in code:
        assert c.outputs == [] and c.execution_count is None, f"{path.name}: a cell holds outputs; clear them"
    tagged = [c for c in code if "parameters" in c.metadata.get("tags", [])]
    assert len(tagged) == 1 and tagged[0] is code[0], f"{path.name}: the first code cell is the parameter cell"
    ast.parse(tagged[0].source)
    src = "\n".join(c.source for c in code)
    imports = re.findall(r"^\s*(?:import|from)\s+(cooptele\S*)", src, re.M)
    assert set(imports) == {"cooptele"}, f"{path.name}: imports {imports}; only `import cooptele as ct`"
    used = set(re.findall(r"\bct\.(\w+)", src))
    assert used <= set(ct.__all__), f"{path.name}: not in the public API: {sorted(used - set(ct.__all__))}"


def test_every_run_kind_names_a_notebook_whose_parameters_it_gives(tmp_path):
    for kind in runs.kinds():
        book = nbformat.read(report.notebook_path(kind.notebook), as_version=4)
        cell = next(c for c in book.cells if "parameters" in c.metadata.get("tags", []))
        names = {t.id for node in ast.parse(cell.source).body for t in node.targets}
        assert set(kind.parameters(tmp_path)) <= names, kind.name


def test_render_without_egl_names_the_packages_and_the_command_in_one_line(tmp_path, monkeypatch, capsys):
    run = tmp_path / "flight"
    run.mkdir()
    (run / "trajectory.npz").write_bytes(b"")
    monkeypatch.setattr(render, "missing_system_deps", lambda: ["libegl1", "libegl-mesa0"])
    code = main(["render", str(run)])
    lines = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert code == 2 and len(lines) == 1, lines
    assert "libegl1 libegl-mesa0" in lines[0] and "apt-get install" in lines[0] and "make system-deps" in lines[0]
    assert not (run / "flight.mp4").exists()
