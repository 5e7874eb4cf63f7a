"""A run folder's report: the notebook of its kind (:mod:`cooptele.reports.runs`) executed
on it with papermill, and the executed notebook as one self-contained HTML file (every
figure embedded) beside its data."""

from __future__ import annotations

from pathlib import Path

from cooptele.errors import ConfigError
from cooptele.reports.runs import run_kind

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"  # the project's notebooks/


def notebook_path(name: str) -> Path:
    """A notebook of notebooks/ by file name (``.ipynb`` optional); ConfigError if absent."""
    path = NOTEBOOKS / (name if name.endswith(".ipynb") else f"{name}.ipynb")
    if not path.is_file():
        have = ", ".join(sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb"))) or "none"
        raise ConfigError(f"--notebook {name}: no such notebook in {NOTEBOOKS} (there: {have})")
    return path


def plan(run_dir, notebook: str | None = None) -> tuple[Path, dict]:
    """(notebook, parameters) for a run folder: its kind's, or ``notebook`` on RUN_DIR."""
    run_dir = Path(run_dir).resolve()
    kind = run_kind(run_dir)
    if notebook is None:
        return notebook_path(kind.notebook), kind.parameters(run_dir)
    return notebook_path(notebook), {"RUN_DIR": str(run_dir)}


class CellFailed(RuntimeError):
    """A notebook cell raised; the message is one line naming the cell and the error."""


def execute(notebook: Path, parameters: dict, executed: Path, cwd: Path) -> None:
    """Run ``notebook`` with ``parameters`` into ``executed`` (papermill)."""
    import papermill as pm

    try:
        pm.execute_notebook(str(notebook), str(executed), parameters=parameters, kernel_name="python3",
                            cwd=str(cwd), progress_bar=False, log_output=False)
    except pm.PapermillExecutionError as e:
        raise CellFailed(f"{notebook.name}: cell {e.exec_count} raised {e.ename}: {e.evalue} "
                         f"(the executed notebook: {executed})") from None


def to_html(executed: Path, html: Path, code: bool = False) -> Path:
    """The executed notebook as HTML with its images embedded, loading nothing from the
    network; the code cells' input shown only with ``code`` (a report reads as text,
    tables and figures; the notebook beside it has the code)."""
    import nbformat
    from nbconvert import HTMLExporter

    exporter = HTMLExporter(embed_images=True, template_name="offline", exclude_input=not code,
                            exclude_input_prompt=not code, exclude_output_prompt=not code,
                            extra_template_basedirs=[str(Path(__file__).parent / "templates")])
    body, _ = exporter.from_notebook_node(nbformat.read(str(executed), as_version=4))
    html.write_text(body, encoding="utf-8")
    return html


def write_report(run_dir, notebook: str | None = None, out=None, code: bool = False) -> Path:
    """Execute the run's notebook on ``run_dir`` and write ``report.html`` (default:
    in the folder, beside ``report.ipynb``, the executed notebook), with the code cells
    shown when ``code``; returns the HTML path."""
    run_dir = Path(run_dir).resolve()
    nb, params = plan(run_dir, notebook)
    html = Path(out) if out is not None else run_dir / "report.html"
    executed = html.with_suffix(".ipynb")
    execute(nb, params, executed, run_dir)
    return to_html(executed, html, code)
