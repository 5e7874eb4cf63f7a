"""Lowered programs kept across processes (cooptele.programs): a kept program is loaded,
not traced, and computes what the traced function does; anything that changes the
program changes its name; a store that cannot be used costs a trace, never a result."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cooptele import programs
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
