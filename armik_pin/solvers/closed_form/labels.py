"""The chosen elbow candidate of every sample of a batch's block, in order (the batch's one sequential phase).

A block's samples are taken in order:

- samples :func:`~armik_pin.solvers.closed_form.branch.continuing_samples`
  marks keep the previous samples' branch, in runs (one slice each);
- samples whose three predecessors are observable and consecutive
  (:func:`~armik_pin.solvers.closed_form.branch.history_samples`) read their
  choice from :func:`~armik_pin.solvers.closed_form.branch.history_table`
  with the three previous labels (the rule of
  :func:`~armik_pin.solvers.closed_form.branch.nearest_candidate`, evaluated
  for every history beforehand);
- the others (a block's first samples, after a gap, a held swivel, a first
  sample) go through the scalar rule on plain floats, with the previous
  elbow and the elbow history rebuilt from the labels so far, as the
  streaming step would have them.

Base frame, metres.
"""

from __future__ import annotations

import numpy as np

from .branch import nearest_candidate
from .sample import solve_sample
from ..backends import SCALAR
from .swivel import circle_at, transport_kernel

__all__ = ["block_labels"]


def _f3(c, k: int) -> tuple[float, float, float]:
    return (float(c[0][k]), float(c[1][k]), float(c[2][k]))


class _Block:
    """One block's candidates and the labels chosen so far (read by the scalar samples)."""

    def __init__(self, blk, state) -> None:
        self.blk = blk
        self.state = state
        self.label = np.empty(blk.ci.size, dtype=np.int64)
        self.held = {}  # block index -> (direction m, elbow e) of a held swivel

    def chosen(self, j: int):
        """(m, e) of block sample ``j`` (already labelled) as float triples."""
        lab = int(self.label[j])
        if lab < 0:
            return self.held[j]
        b = self.blk
        return (_f3(b.m1, j), _f3(b.e1, j)) if lab else (_f3(b.m0, j), _f3(b.e0, j))

    def before(self, k: int):
        """The previous direction and elbow and the elbow history ``(index, elbow)`` (oldest first) at sample ``k``.

        The history is that of the streaming step: the last (up to three)
        chosen elbows of observable samples since the last held swivel.
        Entries older than :data:`~armik_pin.solvers.closed_form.state.HISTORY_SPAN`
        samples stay in the list: the rule skips them itself
        (:func:`~armik_pin.solvers.closed_form.state.history_valid`, the
        oldest entries first, as the streaming state drops them).
        """
        st = self.state
        if k == 0:
            prev_m, prev_e = st["m"], st["e"]
        else:
            prev_m, prev_e = self.chosen(k - 1)
        hist = []
        j = k - 1
        while j >= 0 and len(hist) < 3:
            if self.label[j] < 0:
                break
            hist.append((int(self.blk.ci[j]), self.chosen(j)[1]))
            j -= 1
        hist.reverse()
        if j < 0 and len(hist) < 3:
            hist = (list(st["hist"]) + hist)[-3:]
        return prev_m, prev_e, hist


def _scalar_label(G, opts, ca, cb, blk, b: _Block, k: int, hint, hint_elbow) -> tuple[int, bool]:
    """The scalar rule at block sample ``k``: (label, whether its angles are redone by the scalar kernel)."""
    prev_m, prev_e, hist = b.before(k)
    now = int(blk.ci[k])
    if blk.unobs[k]:
        circ = circle_at(blk.circ, k)
        m = transport_kernel(SCALAR, circ, *(prev_m if prev_m is not None else hint_elbow))
        (cx, cy, cz), rk = circ["c"], circ["rho"]
        b.held[k] = (m, (cx + rk * m[0], cy + rk * m[1], cz + rk * m[2]))
        return -1, True
    if prev_e is None:
        p, r, fa, fb = blk.sample_inputs(k)
        return solve_sample(G, opts, ca, cb, p, r, fa, fb, None, [], now, None, hint, hint_elbow).branch, True
    return nearest_candidate(_f3(blk.e0, k), _f3(blk.e1, k), prev_e, hist, now), False


def block_labels(G, opts, ca, cb, blk, state, hint, hint_elbow):
    """The chosen candidate of every sample of a block, in order (``state``'s elbow history updated).

    Args:
        G, opts, ca, cb: The arm's constants, the tolerances and the height coefficients.
        blk: The block (``ci``, ``circ``, ``m0``/``m1``, ``e0``/``e1``,
            ``unobs``, ``continuing``, ``table``: see :func:`_chunk_geometry`
            of :mod:`~armik_pin.solvers.closed_form.batch`).
        state: ``e``, ``m``, ``hist``: the previous block's last elbow, direction and history.
        hint, hint_elbow: The first sample's hint [rad] and its elbow [m].

    Returns:
        (label (N,) (-1: swivel held), held ``{block index: (m, e)}``, special
        (N,) bool: angles to redo by the scalar kernel).
    """
    b = _Block(blk, state)
    nc = blk.ci.size
    special = np.zeros(nc, dtype=bool)
    label = b.label
    others = np.flatnonzero(~blk.continuing).tolist()
    table = dict(zip(blk.table_rows.tolist(), blk.table.tolist()))
    continuing = blk.continuing.tolist()
    ptr = 0
    k = 0
    force = False
    lab_1 = lab_2 = lab_3 = -1  # labels of the three previous samples
    while k < nc:
        if force or not continuing[k]:
            bits = table.get(k)
            if bits is not None and lab_3 >= 0:
                lab = (bits >> (4 * lab_3 + 2 * lab_2 + lab_1)) & 1
            else:
                lab, special[k] = _scalar_label(G, opts, ca, cb, blk, b, k, hint, hint_elbow)
            label[k] = lab
            force = lab == -1 or k < 2 or not (lab == lab_1 == lab_2)
            lab_3, lab_2, lab_1 = lab_2, lab_1, lab
            k += 1
            continue
        # a run of continuing samples: the previous branch carries on
        while ptr < len(others) and others[ptr] <= k:
            ptr += 1
        stop = others[ptr] if ptr < len(others) else nc
        label[k:stop] = lab_1
        lab_3 = lab_2 = lab_1
        k = stop
    prev_m, prev_e, hist = b.before(nc)
    state.update(e=prev_e, hist=hist, m=prev_m)
    return label, b.held, special
