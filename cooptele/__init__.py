"""cooptele: a differentiable JAX batch simulator of cooperative aerial tele-manipulation.

Implements Mohammadi, Franchi, Barcelli, Prattichizzo, "Cooperative Aerial
Tele-Manipulation with Haptic Feedback", IROS 2016; equation numbers in docstrings are
the paper's. The public API::

    import jax, cooptele as ct
    jax.config.update("jax_enable_x64", True)          # the scenario's precision
    s = ct.setup(ct.load_config("configs/paper.yaml"))
    metrics, log = jax.jit(ct.fly)(s.model, s.params, s.sample(), s.ref_p, s.ref_v)

One sample is one pure function (``fly``, ``fly_mission``); batches are ``jax.vmap`` of
it; gradients are ``jax.grad`` of it w.r.t. ``params`` (gains, masses, limits: traced
leaves). ``run_sweep`` runs a sweep file on the batch engine; ``run_tune`` a tune file
(``load_tune``): the gains tuned by gradient through the closed loop. ``load_run`` reads
what a command wrote (``run_kind`` says which), ``refly`` re-flies one sample of a sweep,
recorded, for its figures (what the notebooks of ``notebooks/`` use).
"""

__version__ = "0.1.0"

from cooptele import _engine  # noqa: E402,F401  (imports MJX quietly before any module does)
from cooptele.batch import Sweep, load_sweep, study_sweep  # noqa: E402
from cooptele.batch import run as run_sweep  # noqa: E402
from cooptele.config import ConfigError, ScenarioConfig, load_config, validate  # noqa: E402
from cooptele.model.params import FlightParams  # noqa: E402
from cooptele.reports.runs import Run, load_run, refly, register_kind, run_kind  # noqa: E402
from cooptele.reports.study import PAPER as PAPER_TABLE_I  # noqa: E402
from cooptele.reports.tables import grid_value  # noqa: E402
from cooptele.sim.build import Setup, setup  # noqa: E402
from cooptele.sim.cohort import Cohort, draw_cohort  # noqa: E402
from cooptele.sim.episode import StepLog  # noqa: E402
from cooptele.sim.loop import fly  # noqa: E402
from cooptele.sim.metrics import Metrics  # noqa: E402
from cooptele.sim.mission import MissionMetrics, MissionParams, Outcome, fly_mission, mission_params  # noqa: E402
from cooptele.sim.plant import Sample  # noqa: E402
from cooptele.tune import Tune, load_tune  # noqa: E402
from cooptele.tune import run as run_tune  # noqa: E402

__all__ = [
    "Cohort", "ConfigError", "FlightParams", "Metrics", "MissionMetrics", "MissionParams", "Outcome", "PAPER_TABLE_I",
    "Run", "Sample", "ScenarioConfig", "Setup", "StepLog", "Sweep", "Tune", "draw_cohort", "fly", "fly_mission",
    "grid_value", "load_config", "load_run", "load_sweep", "load_tune", "mission_params", "refly", "register_kind",
    "run_kind", "run_sweep", "run_tune", "setup", "study_sweep", "validate",
]
