"""Delays as ring buffers in the scan carry: a fixed-delay line and a lossy, jittery channel.

Both hold a static number of slots (the longest delay they can represent) and take the
delay as a traced integer, so a delay is a sweep axis without a recompile, and reverse
mode differentiates through the values (the delays and losses themselves are discrete).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele.struct import pytree_dataclass


@pytree_dataclass
class Line:
    """A delay line: ``buf[i % L]`` holds the value written at step i."""

    buf: jax.Array  # (L, ...)


def line_init(x0, slots: int) -> Line:
    """A line whose past is ``x0`` (the value held before the first write)."""
    return Line(buf=jnp.broadcast_to(x0, (slots,) + jnp.shape(x0)).astype(jnp.result_type(x0)))


def line_push(line: Line, x, i) -> Line:
    """Write step i's value."""
    slots = line.buf.shape[0]
    return Line(buf=jax.lax.dynamic_update_index_in_dim(line.buf, x.astype(line.buf.dtype), i % slots, 0))


def line_read(line: Line, i, delay):
    """The value written at step ``i - delay`` (0 <= delay < L; the initial value before
    step 0)."""
    slots = line.buf.shape[0]
    return jax.lax.dynamic_index_in_dim(line.buf, (i - delay) % slots, 0, keepdims=False)


@pytree_dataclass
class Channel:
    """A packet link: one packet sent per step, each with its own delay (base plus jitter)
    and loss; the receiver holds the newest packet that has arrived.

    Attributes:
      buf: (L, ...) packet payloads, slot ``i % L`` sent at step i.
      sent: (L,) int, the step each slot was sent at (-1: empty).
      arrive: (L,) int, the step it arrives at (a lost packet never arrives).
      held: the payload the receiver holds.
      held_sent: () int, when the held packet was sent.
    """

    buf: jax.Array
    sent: jax.Array
    arrive: jax.Array
    held: jax.Array
    held_sent: jax.Array


def channel_init(x0, slots: int) -> Channel:
    never = jnp.full((slots,), jnp.iinfo(jnp.int32).max, jnp.int32)
    return Channel(buf=jnp.broadcast_to(x0, (slots,) + jnp.shape(x0)).astype(jnp.result_type(x0)),
                   sent=jnp.full((slots,), -1, jnp.int32), arrive=never, held=jnp.asarray(x0),
                   held_sent=jnp.asarray(-1, jnp.int32))  # fmt: skip


def channel_step(ch: Channel, x, i, delay, jitter, loss, key, on=True):
    """Send ``x`` at step i and receive: (Channel, the payload the receiver holds at step i).

    The packet's delay is ``delay`` plus a uniform integer in [0, ``jitter``] steps; it is
    lost with probability ``loss``. ``on`` False passes ``x`` straight through (the ideal
    link). Delays above the buffer's length are clipped to it."""
    slots = ch.buf.shape[0]
    k_j, k_l = jax.random.split(key)
    extra = jax.random.randint(k_j, (), 0, jitter + 1)
    lost = jax.random.uniform(k_l, (), x.dtype) < loss
    d = jnp.minimum(delay + extra, slots - 1)
    slot = i % slots
    never = jnp.iinfo(jnp.int32).max
    buf = jax.lax.dynamic_update_index_in_dim(ch.buf, x.astype(ch.buf.dtype), slot, 0)
    sent = ch.sent.at[slot].set(jnp.asarray(i, jnp.int32))
    arrive = ch.arrive.at[slot].set(jnp.where(lost, never, i + d).astype(jnp.int32))
    # Newest packet arrived by step i (slots older than the buffer are overwritten: a packet
    # is either received within L - 1 steps or never).
    ok = (arrive <= i) & (sent >= 0)
    newest = jnp.argmax(jnp.where(ok, sent, -1))
    newer = ok[newest] & (sent[newest] > ch.held_sent)
    held = jnp.where(newer, buf[newest], ch.held)
    held_sent = jnp.where(newer, sent[newest], ch.held_sent)
    out = jnp.where(on, held, x)
    return Channel(buf=buf, sent=sent, arrive=arrive, held=held, held_sent=held_sent), out
