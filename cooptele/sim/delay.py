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

    Packets are filed by the step they arrive at: slot ``a % L`` holds the newest packet
    due at step a, so a step writes one slot and reads one (no search of the buffer). The
    packets in flight are due within the next L steps, L distinct slots, so a slot is
    only overwritten once its step has read it.

    Attributes:
      buf: (L, ...) packet payloads, slot ``a % L`` due at step a.
      sent: (L,) int, the step the slot's packet was sent at (-1: empty).
      arrive: (L,) int, the step it arrives at.
      held: the payload the receiver holds.
      held_sent: () int, when the held packet was sent.
    """

    buf: jax.Array
    sent: jax.Array
    arrive: jax.Array
    held: jax.Array
    held_sent: jax.Array


def channel_init(x0, slots: int) -> Channel:
    return Channel(buf=jnp.broadcast_to(x0, (slots,) + jnp.shape(x0)).astype(jnp.result_type(x0)),
                   sent=jnp.full((slots,), -1, jnp.int32), arrive=jnp.full((slots,), -1, jnp.int32),
                   held=jnp.asarray(x0), held_sent=jnp.asarray(-1, jnp.int32))  # fmt: skip


def channel_step(ch: Channel, x, i, delay, jitter, loss, key, on=True, write=True):
    """Send ``x`` at step i and receive: (Channel, the payload the receiver holds at step i).

    The packet's delay is ``delay`` plus a uniform integer in [0, ``jitter``] steps; it is
    lost with probability ``loss``. ``on`` False passes ``x`` straight through (the ideal
    link). Delays above the buffer's length are clipped to it. ``write`` False sends
    nothing and leaves the channel as it was (a finished sample's link)."""
    slots = ch.buf.shape[0]
    k_j, k_l = jax.random.split(key)
    extra = jax.random.randint(k_j, (), 0, jitter + 1)
    lost = jax.random.uniform(k_l, (), x.dtype) < loss
    due = i + jnp.minimum(delay + extra, slots - 1)
    put = write & ~lost
    slot = due % slots

    def file(a, v):  # one slot written, the others untouched
        return a.at[slot].set(jnp.where(put, v, a[slot]))

    buf = file(ch.buf, x.astype(ch.buf.dtype))
    sent = file(ch.sent, jnp.asarray(i, jnp.int32))
    arrive = file(ch.arrive, due.astype(jnp.int32))
    # What arrives now: the newest packet due at step i (read after this step's write, so
    # a zero delay arrives at once), taken if it is newer than the one held.
    r = i % slots
    newer = (arrive[r] == i) & (sent[r] > ch.held_sent)
    held = jnp.where(newer, buf[r], ch.held)
    held_sent = jnp.where(newer, sent[r], ch.held_sent)
    out = jnp.where(on, held, x)
    keep = lambda a, b: jnp.where(write, a, b)  # noqa: E731
    return Channel(buf=buf, sent=sent, arrive=arrive, held=keep(held, ch.held),
                   held_sent=keep(held_sent, ch.held_sent)), out  # fmt: skip
