"""experiments/profile_ops.py on a traced CPU program: every executed operation is
attributed to its HLO op, name scope and Python source line."""

import jax
import jax.numpy as jnp

from cooptele.scenario import collision as co
from experiments import profile_ops


def _program(x):
    with jax.named_scope("norms"):
        n = co.safe_norm(x)
    return jnp.sum(jnp.sin(x) * n[:, None])


def test_profile_ops_attributes_a_traced_call(tmp_path):
    x = jnp.ones((4096, 3))
    compiled = jax.jit(_program).lower(x).compile()
    compiled(x).block_until_ready()
    (tmp_path / "program.hlo.txt").write_text(compiled.as_text())
    with jax.profiler.trace(str(tmp_path)):
        compiled(x).block_until_ready()

    by_op = profile_ops.profile(tmp_path, "op")
    assert by_op["profiled_us"] > 0 and by_op["rows"]
    assert all(r["key"].endswith(")") for r in by_op["rows"])  # "name (opcode)"
    assert abs(sum(r["share"] for r in by_op["rows"]) - 1.0) < 1e-9

    frames = {r["key"] for r in profile_ops.profile(tmp_path, "frame")["rows"]}
    scopes = {r["key"] for r in profile_ops.profile(tmp_path, "scope", depth=1)["rows"]}
    sources = {r["key"] for r in profile_ops.profile(tmp_path, "source")["rows"]}
    # the norm's fusion is named after cooptele's safe_norm (its frame, scope and source
    # line), the product's after this file
    assert {"scenario/collision.py:safe_norm", "test_profile_ops.py:_program"} <= frames, frames
    assert "norms" in scopes, scopes
    assert sources == {"scenario/collision.py:safe_norm", "(no source)"}, sources
