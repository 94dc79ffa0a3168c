"""How `lambert_izzo` cuts up large batches: independent parts (both cores busy) and blocks that keep a
block's intermediates in the CPU caches. Speed and memory only: the solutions agree to rounding."""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from .roots import TAIL, explicitly_sharded, root

# Batches above `Blocking.block` lanes are split into SPLIT independent parts (both cores busy), and their
# roots are found block by block (lax.map), so that a block's intermediates stay in the CPU caches. The
# geometry and the velocities are not blocked: XLA does not vectorise loops that read a component out of
# lax.map's slice of a (..., 3) array, and scalar loops cost more than the memory traffic they save.
SPLIT = 2
# The derivative's algebra (`_tangent_components`) runs in blocks of `Blocking.tangent_block` lanes under
# jax.checkpoint: a reverse-mode gradient then keeps 16 numbers per lane for its backward pass (the
# scalars of `_Q`, r1, r2, tof) instead of every intermediate, and recomputes the rest block by block.
# Lanes of float64 per AVX register: blocks of a multiple of this many lanes start on a vector boundary.
ALIGN = 4


class Blocking(NamedTuple):
    """How `lambert_izzo` cuts up a batch: speed and memory only, the solutions agree to rounding.

    block: above this many lanes, the roots are found in blocks of at most this many (and the batch in
    SPLIT parts); tangent_block: the same for the derivative's algebra; tail: (fraction of the batch,
    at least this many lanes) that Householder's last steps gather."""

    block: int = 65536
    tangent_block: int = 4096
    tail: tuple = TAIL


BLOCKING = Blocking()


def map_in_blocks(fn, lanes, block):
    """fn(lanes) for flat per-lane arrays (leaves of shape (n,); others are passed whole), in blocks of at
    most `block` lanes (padded with copies of the first lane, dropped afterwards)."""
    leaves, tree = jax.tree_util.tree_flatten(lanes)
    n = max(a.shape[0] for a in leaves if jnp.ndim(a) == 1)
    blocks = -(-n // block)
    # a few more blocks than needed where they divide the batch exactly: no padded copy of every lane then
    blocks = next((b for b in range(blocks, 2 * blocks + 1) if n % (b * ALIGN) == 0), blocks)
    size = -(-n // (blocks * ALIGN)) * ALIGN  # every block starts on a vector boundary
    per_lane = [jnp.ndim(a) == 1 for a in leaves]
    pad = lambda a: jnp.concatenate([a, jnp.broadcast_to(a[:1], (blocks * size - n,))]).reshape(blocks, size)
    blocked = [pad(a) for a, p in zip(leaves, per_lane) if p]

    def body(xs):
        it = iter(xs)
        return fn(jax.tree_util.tree_unflatten(tree, [next(it) if p else a for a, p in zip(leaves, per_lane)]))
    out = lax.map(body, blocked)
    return jax.tree_util.tree_map(lambda a: a.reshape(blocks * size)[:n], out)


def root_in_blocks(lam, T, ok, right, revs, blocking):
    """`root` on a batch of any size: whole up to `blocking.block` lanes, else in blocks (`map_in_blocks`), so
    that the intermediates of the iterations stay in the CPU caches."""
    shape, n = lam.shape, lam.size
    if n <= blocking.block or explicitly_sharded(lam):  # blocks would cut across the shards of the batch
        return root(lam, T, ok, right, revs, blocking.tail)
    per_lane = lambda a: jnp.broadcast_to(a, shape).reshape(n) if jnp.ndim(a) else a
    lanes = [a.reshape(n) for a in (lam, T, ok)] + [per_lane(right), per_lane(revs)]
    solved = map_in_blocks(lambda a: root(*a, blocking.tail), lanes, blocking.block)
    return tuple(a.reshape(shape) for a in solved)


def in_parts(solve, lanes, like, block):
    """solve(*lanes) for lanes broadcast to the batch shape of `like` (or scalars): whole up to `block` lanes
    (or when `like` is explicitly sharded), else as SPLIT independent parts, concatenated. XLA's CPU runtime runs independent
    operations side by side (few single operations are split across threads), so both cores stay busy,
    also through the loops over the blocks and their tails."""
    shape, n = like.shape, like.size
    if n <= block or explicitly_sharded(like):
        return solve(*lanes)
    per_lane = [k for k, a in enumerate(lanes) if jnp.ndim(a) > 0]  # mu, prograde, right, dmu may be scalars
    flat = [jnp.broadcast_to(a, shape + a.shape[len(shape):]).reshape((n,) + a.shape[len(shape):])
            if k in per_lane else a for k, a in enumerate(lanes)]
    # lax.split rather than slices: its transpose (in a reverse-mode gradient) is one concatenation, a
    # slice's is a zero-padded copy of the whole batch per part
    sizes = [n * (k + 1) // SPLIT - n * k // SPLIT for k in range(SPLIT)]
    pieces = [lax.split(a, sizes) if k in per_lane else [a] * SPLIT for k, a in enumerate(flat)]
    parts = [solve(*(p[i] for p in pieces)) for i in range(SPLIT)]
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs).reshape(shape + xs[0].shape[1:]), *parts)
