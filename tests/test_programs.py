"""Lowered programs kept across processes (cooptele.programs): a kept program is loaded,
not traced, and computes what the traced function does; anything that changes the
program changes its name; a store that cannot be used costs a trace, never a result."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cooptele import _engine, programs
from cooptele.struct import pytree_dataclass, static_field


@pytree_dataclass
class Out:
    x: jax.Array
    parts: dict
    n: int = static_field()
    shape: tuple = static_field()


TRACES = []


def make():
    """A new function object each time (JAX keeps the traces of one in process)."""

    def f(a, b):
        TRACES.append(1)  # runs at trace time only
        y = jnp.sin(a) @ b + jnp.cumsum(a, axis=0)
        return Out(x=y, parts={"norm": jnp.linalg.norm(y), "chol": jnp.linalg.cholesky(b @ b.T + jnp.eye(3))},
                   n=3, shape=(2, (1, 2)))

    return f


ARGS = (jnp.linspace(0.0, 1.0, 12).reshape(4, 3), jnp.arange(9.0).reshape(3, 3) / 7.0)


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setattr(programs, "folder", lambda: tmp_path)
    TRACES.clear()
    return tmp_path


def _same(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_a_kept_program_is_loaded_not_traced_and_computes_the_same(store):
    want = jax.jit(make())(*ARGS)
    timing = {}
    first = programs.compile(make(), ARGS, {"k": 1}, timing)
    assert len(TRACES) == 2 and len(list(store.glob("*" + programs.SUFFIX))) == 1
    assert timing["lower_s"] > 0 and timing["compile_s"] > 0
    _same(first(*ARGS), want)
    again = programs.compile(make(), ARGS, {"k": 1})  # as a new process would: from the file
    assert len(TRACES) == 2, "the kept program was traced again"
    got = again(*ARGS)
    _same(got, want)
    assert got.n == 3 and got.shape == (2, (1, 2))  # static fields back as they were


def test_key_arguments_and_code_name_the_program(store, monkeypatch):
    base = programs.digest({"k": 1}, ARGS)
    assert programs.digest({"k": 1}, ARGS) == base
    assert programs.digest({"k": 2}, ARGS) != base
    assert programs.digest({"k": 1}, (ARGS[0][:2], ARGS[1])) != base  # shapes
    assert programs.digest({"k": 1}, (ARGS[0].astype(jnp.int32), ARGS[1])) != base  # dtypes
    monkeypatch.setattr(programs, "code_hash", lambda: "edited")
    assert programs.digest({"k": 1}, ARGS) != base  # any edit of cooptele's source


def test_an_unreadable_program_is_traced_again_and_replaced(store):
    programs.compile(make(), ARGS, {"k": 1})
    (path,) = store.glob("*" + programs.SUFFIX)
    path.write_bytes(b"not a program")
    TRACES.clear()
    _same(programs.compile(make(), ARGS, {"k": 1})(*ARGS), jax.jit(make())(*ARGS))
    assert len(TRACES) == 2 and path.read_bytes() != b"not a program"


def test_a_function_jax_export_refuses_still_compiles_and_nothing_is_kept(store):
    def g(a):  # a host callback: jax.export does not serialise one
        return jax.pure_callback(lambda x: np.asarray(x) * 2.0, jax.ShapeDtypeStruct(a.shape, a.dtype), a)

    assert float(programs.compile(g, (jnp.ones(2),), {"k": "callback"})(jnp.ones(2))[0]) == 2.0
    assert not list(store.iterdir())


def test_with_the_cache_off_nothing_is_kept_and_the_program_is_the_same(store, monkeypatch):
    kept = programs.compile(make(), ARGS, {"k": 1})(*ARGS)
    for p in store.iterdir():
        p.unlink()
    monkeypatch.setattr(programs, "folder", lambda: None)
    _same(programs.compile(make(), ARGS, {"k": 1})(*ARGS), kept)  # the exported call, as with the cache on
    assert not list(store.iterdir())


def test_the_store_keeps_its_bound_by_evicting_the_least_recently_used(store, monkeypatch):
    """Three programs under a bound that holds two: writing the third evicts the one used
    longest ago, and loading a program counts as a use."""
    keys = [{"k": i} for i in range(3)]
    programs.compile(make(), ARGS, keys[0])
    size = next(store.glob("*" + programs.SUFFIX)).stat().st_size
    monkeypatch.setattr(programs, "budget", lambda: int(2.5 * size))
    programs.compile(make(), ARGS, keys[1])
    path = {i: store / (programs.digest(keys[i], ARGS) + programs.SUFFIX) for i in range(3)}
    for i, t in ((0, 1_000), (1, 2_000)):
        os.utime(path[i], (t, t))  # 0 written before 1
    TRACES.clear()
    programs.compile(make(), ARGS, keys[0])  # read back: now the most recently used
    assert not TRACES and path[0].stat().st_mtime > 2_000
    programs.compile(make(), ARGS, keys[2])  # over the bound: the least recently used goes
    assert path[0].exists() and path[2].exists() and not path[1].exists()


def test_prune_deletes_oldest_first_and_spares_the_program_just_written(tmp_path):
    files = []
    for i in range(4):
        p = tmp_path / f"{i}{programs.SUFFIX}"
        p.write_bytes(b"x" * 100)
        os.utime(p, (1_000 + i, 1_000 + i))
        files.append(p)
    (tmp_path / "other.txt").write_bytes(b"y" * 1000)  # not a program: not counted, not touched
    assert programs.prune(tmp_path, -1) == []  # unbounded
    gone = programs.prune(tmp_path, 250, keep=files[0])
    assert gone == [files[1], files[2]]
    assert [p.exists() for p in files] == [True, False, False, True] and (tmp_path / "other.txt").exists()


def test_the_cache_bound_is_read_from_the_environment_and_a_bad_value_is_refused_in_one_line(monkeypatch):
    assert jax.config.jax_compilation_cache_max_size == _engine.cache_max_bytes()  # set at import
    monkeypatch.delenv("COOPTELE_CACHE_MAX_MB", raising=False)
    assert _engine.cache_max_bytes() == _engine.CACHE_MAX_MB << 20
    monkeypatch.setenv("COOPTELE_CACHE_MAX_MB", "512")
    assert _engine.cache_max_bytes() == 512 << 20
    monkeypatch.setenv("COOPTELE_CACHE_MAX_MB", "-1")
    assert _engine.cache_max_bytes() == -1
    for bad in ("lots", "0"):
        monkeypatch.setenv("COOPTELE_CACHE_MAX_MB", bad)
        with pytest.warns(UserWarning, match=r"COOPTELE_CACHE_MAX_MB: expected megabytes > 0 or -1"):
            assert _engine.cache_max_bytes() == _engine.CACHE_MAX_MB << 20
