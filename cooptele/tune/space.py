"""The tuned parameters: config paths of traced gains, their bounds and parametrisation.

:data:`LEAVES` is the one table from a config path (``gains.kp``) to its traced leaf: of
:class:`cooptele.model.params.FlightParams` (the slave's controllers) or of
:class:`cooptele.sim.mission.MissionParams` (the master's feedback). The optimizer moves a
flat vector ``theta`` (D,); :class:`Space` maps it to physical values, ``log`` (theta =
log x, for positive gains: a step is a relative change, the same for a K_P of 25 as for an
epsilon of 0.1) or ``linear`` (theta = x / |x_0|), and projects it into the bounds.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from cooptele.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class Leaf:
    """where: "flight" (FlightParams) or "mission" (MissionParams); path: attributes to the leaf."""

    where: str
    path: tuple[str, ...]
    doc: str


LEAVES = {
    "gains.kp": Leaf("flight", ("gains", "kp"), "K_P of (8), (6,) 1/s^2"),
    "gains.kd": Leaf("flight", ("gains", "kd"), "K_D of (8), (6,) 1/s"),
    "gains.epsilon": Leaf("flight", ("gains", "epsilon"), "epsilon of (15)"),
    "gains.k_r": Leaf("flight", ("gains", "k_r"), "k_R of (20), (3,) N m/rad"),
    "gains.k_omega": Leaf("flight", ("gains", "k_omega"), "k_omega of (20), (3,) N m s/rad"),
    "feedback.centring.k_h": Leaf("mission", ("feedback", "k_h"), "K_h of (22), (3,) N/m"),
    "feedback.centring.b_h": Leaf("mission", ("feedback", "b_h"), "B_h of (22), (3,) N s/m"),
    "feedback.obstacle.k_o": Leaf("mission", ("feedback", "k_o"), "k_o of (24), s"),
    "feedback.tracking.k_1": Leaf("mission", ("feedback", "k_1"), "K_1 of (26), (3,) N/m"),
    "feedback.tracking.k_2": Leaf("mission", ("feedback", "k_2"), "K_2 of (26), (3,) N s/m"),
}


def _get(tree, path):
    for p in path:
        tree = getattr(tree, p)
    return tree


def _set(tree, path, value):
    if len(path) == 1:
        return tree.replace(**{path[0]: value})
    return tree.replace(**{path[0]: _set(getattr(tree, path[0]), path[1:], value)})


@dataclasses.dataclass(frozen=True)
class Entry:
    name: str
    leaf: Leaf
    size: int  # 1 for a scalar gain
    shape: tuple
    transform: str
    scale: np.ndarray  # (size,) linear: |x_0| (1 where 0)
    lo: np.ndarray  # (size,) physical
    hi: np.ndarray


class Space:
    """The tuned parameters in file order; ``theta`` (D,) their concatenation in optimizer units."""

    def __init__(self, parameters: dict, params, mp=None):
        self.entries = []
        self.x0 = {}
        for name, ps in parameters.items():
            leaf = LEAVES[name]
            x0 = np.asarray(_get(params if leaf.where == "flight" else mp, leaf.path), float)
            size = int(x0.size)
            lo = np.broadcast_to(np.asarray(ps.bounds[0], float), (size,)).copy()
            hi = np.broadcast_to(np.asarray(ps.bounds[1], float), (size,)).copy()
            scale = np.where(np.abs(x0.ravel()) > 0, np.abs(x0.ravel()), 1.0)
            self.entries.append(Entry(name, leaf, size, x0.shape, ps.transform, scale, lo, hi))
            self.x0[name] = x0
        self.dim = sum(e.size for e in self.entries)

    # -- names ------------------------------------------------------------------------
    def labels(self) -> list[str]:
        """One column name per element of theta: ``gains.kp[0]``, ..., ``gains.epsilon``."""
        return [e.name if not e.shape else f"{e.name}[{i}]" for e in self.entries for i in range(e.size)]

    # -- maps ---------------------------------------------------------------------------
    def _split(self, v):
        out, i = [], 0
        for e in self.entries:
            out.append(v[i : i + e.size])
            i += e.size
        return out

    def to_theta(self, x: dict) -> np.ndarray:
        parts = []
        for e in self.entries:
            xv = np.asarray(x[e.name], float).ravel()
            parts.append(np.log(xv) if e.transform == "log" else xv / e.scale)
        return np.concatenate(parts)

    def physical(self, theta, xp=jnp) -> list:
        """The physical value of each entry (its own shape) of ``theta``."""
        out = []
        for e, t in zip(self.entries, self._split(theta)):
            x = xp.exp(t) if e.transform == "log" else t * e.scale
            out.append(x.reshape(e.shape))
        return out

    def values(self, theta) -> dict:
        """{name: physical value as a plain list or float} (the tuned YAML's numbers)."""
        out = {}
        for e, x in zip(self.entries, self.physical(np.asarray(theta, float), xp=np)):
            out[e.name] = x.tolist() if e.shape else float(x)
        return out

    def theta0(self) -> np.ndarray:
        return self.to_theta(self.x0)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of theta, (D,) each."""
        lo = self.to_theta({e.name: e.lo for e in self.entries})
        hi = self.to_theta({e.name: e.hi for e in self.entries})
        return lo, hi

    def project(self, theta: np.ndarray) -> np.ndarray:
        lo, hi = self.bounds()
        return np.clip(theta, lo, hi)

    def apply(self, theta, params, mp=None):
        """(FlightParams, MissionParams or None) with the tuned leaves set from ``theta``."""
        for e, x in zip(self.entries, self.physical(theta)):
            if e.leaf.where == "flight":
                old = _get(params, e.leaf.path)
                params = _set(params, e.leaf.path, x.astype(old.dtype))
            else:
                old = _get(mp, e.leaf.path)
                mp = _set(mp, e.leaf.path, x.astype(old.dtype))
        return params, mp


def check_bounds(tune) -> None:
    """One line for a bound that does not fit its gain (size, order, sign, the initial value)."""
    cfg = tune.base
    import json

    plain = json.loads(cfg.model_dump_json())
    for name, ps in tune.spec.parameters.items():
        node = plain
        for part in name.split("."):
            node = node[part]
        x0 = np.asarray(node, float).ravel()
        where = f"parameters.{name}.bounds"
        for b in ps.bounds:
            if isinstance(b, list) and len(b) != x0.size:
                raise ConfigError(f"{where}: {len(b)} values for a gain of {x0.size}")
        lo = np.broadcast_to(np.asarray(ps.bounds[0], float), x0.shape)
        hi = np.broadcast_to(np.asarray(ps.bounds[1], float), x0.shape)
        if np.any(lo >= hi):
            raise ConfigError(f"{where}: need low < high")
        if ps.transform == "log" and np.any(lo <= 0):
            raise ConfigError(f"{where}: transform log needs bounds > 0")
        if np.any(x0 < lo) or np.any(x0 > hi):
            raise ConfigError(f"{where}: the scenario's value {node} is outside [{ps.bounds[0]}, {ps.bounds[1]}]")
