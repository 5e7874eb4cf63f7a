"""Batch Monte Carlo and sweeps: vmapped one-sample flights, chunked, sharded, resumable."""

from cooptele.batch.engine import Engine, merge, run
from cooptele.batch.spec import Sweep, SweepSpec, load_sweep, study_sweep

__all__ = ["Engine", "Sweep", "SweepSpec", "load_sweep", "merge", "run", "study_sweep"]
