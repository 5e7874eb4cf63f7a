"""The gradient tuner: optax over the episode's windows, black-box baselines at equal budget,
validation on the batch engine's draws (``cooptele tune``)."""

from cooptele.tune.run import run
from cooptele.tune.spec import Tune, TuneSpec, load_tune

__all__ = ["Tune", "TuneSpec", "load_tune", "run"]
