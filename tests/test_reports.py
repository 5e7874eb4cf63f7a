"""The notebooks executed on CI-sized runs, `cooptele report` loaded in a headless Chromium
(its figures rendered), and `cooptele render` (slow tier).

The runs have the shapes of runs the default tier compiles (tests/test_cli.py,
tests/test_batch.py), so their programs come from the persistent compilation cache. Without
Chromium or EGL the tests that need them skip, unless COOPTELE_REQUIRE_SYSTEM_DEPS=1 (CI,
after `make system-deps`), where they fail.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import nbformat
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from cooptele.cli import app, main
from cooptele.reports import render, report

from helpers import ROOT

pytestmark = pytest.mark.slow
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
# the gains grid of kp_kd_ci (the same program) with the scenario's own gains on it
GAIN_SWEEP = f"""name: gains_ci
base: {ROOT / "configs" / "paper.yaml"}
overrides: {{flight.duration: 1.0, allocation.solver: closed_form}}
samples: 2
seed: 2
chunk: 8
lanes: 2
grid:
  gains.kp: {{scale: [1.0, 2.0]}}
  gains.kd: {{scale: [0.5, 1.0]}}
random:
  contacts.offsets: {{disc: 0.10}}
timeseries:
  every: 25
  fields: [p, pos_err]
"""


def _need(missing: str | None):
    if missing is None:
        return
    if os.environ.get("COOPTELE_REQUIRE_SYSTEM_DEPS") == "1":
        pytest.fail(f"{missing} (COOPTELE_REQUIRE_SYSTEM_DEPS=1)")
    pytest.skip(f"{missing}; make system-deps installs it")


def _invoke(args):
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return res


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    import cooptele as ct

    root = tmp_path_factory.mktemp("runs")
    (root / "gains_ci.yaml").write_text(GAIN_SWEEP)
    ct.run_sweep(ct.load_sweep(root / "gains_ci.yaml"), root / "sweep")
    return root / "sweep"


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "mission"
    _invoke(["mission", str(ROOT / "configs" / "mission.yaml"), "--out", str(out), "--time-limit", "0.5",
             "--chunk", "0.5", "--set", "allocation.solver=closed_form"])
    return out


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "study"
    _invoke(["study", str(ROOT / "configs/mission.yaml"), "--subjects", "2", "--chunk", "2", "--lanes", "2",
             "--time-limit", "0.5", "--set", "allocation.solver=closed_form", "--out", str(out)])
    return out


def _outputs(executed: Path):
    book = nbformat.read(executed, as_version=4)
    outs = [o for c in book.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outs if o.output_type == "error"]
    return outs, sum("image/png" in o.get("data", {}) for o in outs)


def _browser_check(html: Path, tmp: Path, min_images: int):
    """Load the report in headless Chromium: every <img> decoded, and in a screenshot the
    boxes where the first figures lie are not blank."""
    _need(None if CHROMIUM else "no Chromium (Debian package chromium)")
    probe = tmp / "probe.html"  # the report plus a script that writes each image's state into the DOM
    script = ("<script>window.addEventListener('load', () => { const r = [...document.images].map(i => "
              "[i.complete && i.naturalWidth > 0, ...Object.values(i.getBoundingClientRect().toJSON())]); "
              "document.body.setAttribute('data-images', JSON.stringify(r)); });</script>")
    probe.write_text(html.read_text().replace("</body>", script + "</body>"))
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--window-size=1200,4000",
             "--virtual-time-budget=5000"]
    dom = subprocess.run(flags + ["--dump-dom", probe.as_uri()], capture_output=True, text=True, timeout=120).stdout
    images = json.loads(dom.split('data-images="', 1)[1].split('"', 1)[0].replace("&quot;", '"'))
    assert len(images) >= min_images and all(ok for ok, *_ in images), images
    shot = tmp / "shot.png"
    subprocess.run(flags + [f"--screenshot={shot}", html.as_uri()], capture_output=True, timeout=120, check=True)
    from PIL import Image

    page = np.asarray(Image.open(shot).convert("RGB")).astype(float)
    seen = 0
    for _, x, y, w, h, *_ in images:  # DOMRect: x, y, width, height, top, right, bottom, left
        if y + h > page.shape[0] or w < 50 or h < 50:
            continue  # below the screenshot
        box = page[int(y):int(y + h), int(x):int(x + w)]
        inked = (box.min(axis=2) < 200).mean()  # not white
        colour = (box.max(axis=2) - box.min(axis=2) > 60).mean()  # coloured lines or patches
        assert inked > 0.01 and colour > 0.001, (x, y, w, h, inked, colour)
        seen += 1
    assert seen >= 1
    return images


def test_report_of_a_sweep_runs_the_monte_carlo_notebook_and_shows_its_figures(sweep_dir, tmp_path):
    assert main(["report", str(sweep_dir)]) == 0
    outs, images = _outputs(sweep_dir / "report.ipynb")
    assert images >= 3 + 4  # rates, ECDFs, sensitivity; the re-flown sample's Figs. 6-8 and margins
    res = pd.read_parquet(sweep_dir / "results.parquet")
    worst = res.loc[res["max_position_error_m"].idxmax()]
    again = json.loads((sweep_dir / "replay" / f"sample_{int(worst['sample']):06d}" / "metrics.json").read_text())
    assert again["max_position_error_m"] == pytest.approx(worst["max_position_error_m"], rel=1e-9)
    _browser_check(sweep_dir / "report.html", tmp_path, 7)


def test_the_gain_study_marks_the_scenarios_gains(sweep_dir, tmp_path):
    html = tmp_path / "gains.html"
    assert main(["report", str(sweep_dir), "--notebook", "gain_study", "--out", str(html)]) == 0
    outs, images = _outputs(html.with_suffix(".ipynb"))
    assert images == 1
    table = "".join(o.get("data", {}).get("text/html", "") for o in outs)
    assert "failure rate" in table and "violation fraction" in table and "x 1" in table
    assert not any("not on this grid" in o.get("text", "") for o in outs)  # the scenario's gains are boxed


def test_paper_reproduction_shows_figs_6_to_9_and_table_1(mission_dir, study_dir, tmp_path):
    assert report.plan(mission_dir)[1] == {"RUN_DIR": str(mission_dir.resolve()), "STUDY_DIR": ""}
    assert report.plan(study_dir)[1] == {"RUN_DIR": "", "STUDY_DIR": str(study_dir.resolve())}
    executed = tmp_path / "paper.ipynb"
    report.execute(report.notebook_path("paper_reproduction"), {"RUN_DIR": str(mission_dir),
                                                                 "STUDY_DIR": str(study_dir)}, executed, tmp_path)
    outs, images = _outputs(executed)
    assert images >= 7 + 1  # Figs. 6-9, margins, operator, path views; study.png
    html = "".join(o.get("data", {}).get("text/html", "") for o in outs)
    assert "ours, feedback on" in html and "paper, feedback off" in html and "26.88 (5.21)" in html


def test_the_tuning_notebook_reports_a_tune_run(tmp_path):
    """A CI tune file's run (the shapes of tests/test_tune.py): the tune kind picks
    tuning.ipynb, whose figures and validation table come out for every method."""
    out = tmp_path / "tune"
    assert main(["tune", str(ROOT / "configs/tune/paper_offsets_ci.yaml"), "--out", str(out)]) == 0
    assert report.plan(out)[0].name == "tuning.ipynb"
    assert main(["report", str(out)]) == 0
    outs, images = _outputs(out / "report.ipynb")
    assert images == 2  # over the steps; the validation ECDFs
    table = "".join(o.get("data", {}).get("text/html", "") for o in outs)
    assert all(m in table for m in ("initial", "tuned", "random_search", "cma_es", "tracking_performance_m"))


def test_render_a_one_second_flight(tmp_path):
    _need(render.gl_problem())
    fly = tmp_path / "fly"
    _invoke(["fly", str(ROOT / "configs" / "paper.yaml"), "--out", str(fly), "--set", "flight.duration=1.0",
             "--offsets", "random", "--seed", "3", "--chunk", "1.0"])  # the flight of tests/test_cli.py
    assert main(["render", str(fly), "--width", "160", "--height", "120"]) == 0
    assert main(["render", str(fly), "--width", "160", "--height", "120", "--gif", "--camera", "fig5"]) == 0
    import imageio.v2 as imageio

    mp4 = imageio.mimread(fly / "flight.mp4", memtest=False)
    gif = [im[..., :3].astype(float) for im in imageio.mimread(fly / "flight.gif")]
    assert len(mp4) == len(gif) == 25  # 1 s at 25 fps
    for frame in (mp4[0], mp4[-1], gif[0], gif[-1]):
        assert frame.shape[:2] == (120, 160) and np.asarray(frame, float).std() > 10  # not blank
    import cooptele as ct

    run = ct.load_run(fly)  # the object in the fixed camera: its barrel's brown pixels, first and last frame
    shots = [im for _, im in render.frames(run.config, run.trajectory, run.metrics["contact_offsets_m"], width=320,
                                           height=240, camera="fig5")]
    centres = []
    for im in (shots[0], shots[-1]):
        im = im.astype(int)
        barrel = (np.abs(im - [140, 90, 51]) < [40, 35, 35]).all(axis=2) & (im[..., 0] - im[..., 2] > 50)
        assert barrel.sum() > 20
        centres.append(np.argwhere(barrel).mean(axis=0))
    assert np.linalg.norm(run.trajectory["p"][-1] - run.trajectory["p"][0]) > 0.03
    assert np.linalg.norm(centres[1] - centres[0]) > 1.0, centres  # pixels
