"""The reference flight of configs/paper.yaml: the paper's 0.30 m bound, with
nominal contacts and with contact offsets of the full 10 % of the object size."""

import jax
import numpy as np
import pytest

from cooptele.config import validate
from cooptele.sim import build, loop

from helpers import CLOSED_FORM, fly, offsets_at_max, paper_cfg, paper_setup

BOUND = 0.30  # m, "maximum position error less than 30 cm" (Sec. IV)


@pytest.fixture(scope="module")
def setup():
    return paper_setup()


def test_nominal_flight_within_papers_bound_and_reaches_target(setup):
    s = setup
    m, log = fly(s, s.sample(np.zeros((3, 2))))
    assert not bool(m.diverged)
    assert float(m.max_position_error_m) < BOUND
    assert np.linalg.norm(np.asarray(log.p)[-1] - np.array([-7.0, 0, 0])) < 0.12  # completion radius
    assert np.all(np.asarray(m.violation_fraction) == 0.0)


def test_flight_with_10_percent_contact_offsets_within_bound(setup):
    """Four teams with every contact offset at the configured 10 %, flown one by one on the
    nominal test's compiled program (batched flights: tests/test_batch.py)."""
    s = setup
    off = offsets_at_max(s.cfg, 4, seed=3)
    assert np.allclose(np.linalg.norm(off, axis=-1), 0.1 * 0.30)
    for o in off:
        m, _ = fly(s, s.sample(np.asarray(o)))
        assert not bool(m.diverged)
        assert float(m.max_position_error_m) < BOUND, float(m.max_position_error_m)


@pytest.mark.slow  # a check of the suite's own helper (its own compile of loop.fly)
def test_segments_fly_the_same_steps_as_one_scan():
    """The suite's segmented flights (helpers.fly) against loop.fly's single scan."""
    s = paper_setup(duration=2.0, **CLOSED_FORM)
    sample = s.sample(offsets_at_max(s.cfg, 1, seed=2)[0])
    m_one, _ = jax.jit(loop.fly, static_argnames="record")(s.model, s.params, sample, s.ref_p, s.ref_v, record=False)
    m_seg, _ = fly(s, sample, record=False)
    for name in ("max_position_error_m", "tracking_performance_m", "loss_tracking", "max_rotor_thrust_N"):
        np.testing.assert_allclose(float(getattr(m_seg, name)), float(getattr(m_one, name)), rtol=1e-12, err_msg=name)


@pytest.mark.parametrize(
    "over",
    [
        pytest.param({"vehicles.count": 4, "contacts.offsets": None}, id="n4"),  # the paper's offsets are for 3
        pytest.param({"vehicles.count": 5, "contacts.tool_length": 0.35, "contacts.offsets": None}, id="n5",
                     marks=pytest.mark.slow),
        pytest.param({"object.shape": "box", "object.size": [0.24, 0.24, 0.30]}, id="box"),
        pytest.param({"object.shape": "sphere", "object.size": [0.14], "contacts.heights": 0.03}, id="sphere",
                     marks=pytest.mark.slow),
    ],
)
def test_other_teams_and_shapes_fly_from_config_alone(over):
    cfg = validate(paper_cfg().model_dump(), {**over, **CLOSED_FORM})
    s = build.setup(cfg, duration=8.0)
    off = offsets_at_max(cfg, 1, seed=1)[0]
    m, log = fly(s, s.sample(off))
    assert not bool(m.diverged)
    assert float(m.max_position_error_m) < BOUND
    assert np.asarray(log.f_alloc).shape[1] == cfg.vehicles.count
