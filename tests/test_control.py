"""Control chain: hover balance (8)+(14), attitude controller (17)-(20)."""

import jax.numpy as jnp
import numpy as np
import pytest

from cooptele import so3
from cooptele.config.plant_schema import IDEAL
from cooptele.sim import loop

from helpers import CLOSED_FORM, fly, paper_setup

# These check the controllers' equations on the ideal team (exact state, instant thrust,
# the object the controllers know); the plant's effects are tests/test_plant.py's.


def test_hover_balances_weight_and_holds_within_1mm_for_5s():
    s = paper_setup(duration=5.0, **{"reference.kind": "hover"}, **IDEAL, **CLOSED_FORM)
    m, log = fly(s, s.sample(np.zeros((3, 2))))  # nominal contacts: the symmetric grasp
    cfg = s.cfg
    weight = (cfg.object.mass + 3 * cfg.vehicles.mass) * 9.81
    f = np.asarray(log.f_alloc)  # (K, n, 3) world
    np.testing.assert_allclose(f[:, :, 2].sum(1), weight, rtol=1e-9)
    np.testing.assert_allclose(f[:, :, :2], 0.0, atol=1e-9)
    # each vehicle carries itself plus a third of the barrel (symmetric grasp)
    np.testing.assert_allclose(f[0, :, 2], weight / 3, rtol=1e-9)
    drift = np.linalg.norm(np.asarray(log.p) - np.asarray(cfg.initial.position), axis=1).max()
    assert drift < 1e-3, drift
    assert not bool(m.diverged)
    # the force reaching each contact is the barrel's share: eq. (5), not the thrust
    np.testing.assert_allclose(np.asarray(log.d_contact)[10, :, 2], cfg.object.mass * 9.81 / 3, rtol=1e-6)


def test_attitude_controller_recovers_30deg_tilt_within_1deg_in_1s():
    s = paper_setup(duration=2.0, **{"reference.kind": "hover"}, **IDEAL, **CLOSED_FORM)
    sample = s.sample(np.zeros((3, 2)))  # nominal contacts
    ep, carry = loop.start(s.model, s.params, sample)
    tilt = so3.mat_to_quat(so3.rot_axis_angle(jnp.array([1.0, 1.0, 0.0]) / jnp.sqrt(2.0), jnp.deg2rad(30.0)))
    d = carry.plant.data
    carry = carry.replace(plant=carry.plant.replace(data=d.replace(qpos=d.qpos.at[7:11].set(tilt))))
    _, log = fly(s, sample, start=(ep, carry))
    err = np.rad2deg(np.asarray(log.vehicle_att_err)[:, 0])
    t = np.asarray(log.t)
    assert err[0] == pytest.approx(30.0, abs=0.5)
    settled = t[np.argmax(err < 1.0)] if np.any(err < 1.0) else np.inf
    assert settled < 1.0, f"tilt error {err[t < 1.0].min():.2f} deg, first below 1 deg at {settled}"
    assert np.all(err[t >= settled] < 1.0)  # and it stays there
    # the others answer the tilted vehicle's sideways push, then settle too
    assert np.rad2deg(np.asarray(log.vehicle_att_err)[t >= 1.0, 1:]).max() < 1.0
