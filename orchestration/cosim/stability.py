"""How stable the coupled step is: the eigenvalues of the co-simulation's step map (the
state of every component after one communication step of h as a function of the state
before it), linearised about a saved state of the system. Generic: any components that
can save and restore their FMU state, connected by Real links; nothing of any model.

An FMU's state is opaque, so the step map is not differentiated in its state directly.
Instead its linearisation is realised from what the components exchange: from the saved
state, each connected input value in turn is offset by a small amount in the first step
(the others not), the system steps on, and the connected outputs are recorded; their
differences from the unperturbed steps, divided by the offset, are the impulse responses
M_k = C A^k B of the linearised step map x_{k+1} = A x_k + B u_k, y_k = C x_k (finite
differences through the FMUs' get/set state). The eigensystem realisation algorithm (a
block Hankel matrix of the M_k, its singular value decomposition, Ho and Kalman's
shifted-Hankel formula) gives A on its controllable and observable part: every mode the
loop's exchanges excite and see, which is every mode that can grow in it. States that
nothing exchanged moves (a learning gain at rest, a constant) have eigenvalue 1 in the
full map and are left out, rightly: they do not make the loop unstable.

The responses are recorded for WINDOWS times the length one realisation needs, and the
realisation is made from the latest window that still stands well above the finite
differences' noise (TAIL_FLOOR): by then the fastest modes have died out, and a loop
with a long memory (a component that carries a delay's history in its state) has shown
it. From the first window alone such a loop can be realised wrongly: a loop with a delay
of 11 steps and a window of 21 gave a spurious rho = 1.65 where its perturbations decay
by 0.984 a step.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from .links import Link
from .master import Master

ORDER_TOLERANCE = 1e-8
"""Singular values of the Hankel matrix below this fraction of the largest are round-off
of the finite differences, not modes."""
LOOSER_TOLERANCES = (1e-7, 1e-6, 1e-5, 1e-4)
"""Tried in turn when two consecutive windows disagree (AGREEMENT) at ORDER_TOLERANCE: a
loop that is not quite at rest, or not quite linear there, responds as an LTI map only
to so many digits, and below them the realisation fits spurious modes."""
AGREEMENT = 1e-6
"""Two windows' spectral radii that differ by less (relative) are the same."""
MIN_BLOCKS = 10
"""The block Hankel matrix is at least this many blocks square."""
MAX_ORDER = 80
"""The realisation is sized to find up to this many modes (blocks x channels)."""
WINDOWS = 8
"""The responses span this many realisation windows."""
TAIL_FLOOR = 1e-4
"""A window is used while its first response is at least this fraction of the largest."""
GROWTH_LIMIT = 1e8
"""The probe stops where a response has grown this much (per unit offset; the unperturbed
loop: its outputs, against their start)."""


@dataclass(frozen=True)
class StepStability:
    """The linearised step map at one communication step.

    Attributes:
        step: the communication step h.
        spectral_radius: the largest |eigenvalue|; < 1: perturbations decay per step.
        eigenvalues: the realised eigenvalues, largest magnitude first, shape (order,).
        order: how many modes the realisation found.
    """

    step: float
    spectral_radius: float
    eigenvalues: np.ndarray
    order: int


def exchanged(master: Master) -> list[tuple[Link, int]]:
    """Every connected value: (link, position in its channel)."""
    return [(link, i) for link in master.algorithm.links.all for i in range(len(link.indices))]


def _outputs(master: Master) -> np.ndarray:
    """The connected outputs now, concatenated in link order."""
    return np.concatenate([link.source.output_values()[link.indices] for link in master.algorithm.links.all])


def _python_step(master: Master) -> Callable[[float, float], None]:
    """The algorithm's step through Python (whose transfers honour a link's offset)."""
    algorithm = master.algorithm
    return lambda t, h: type(algorithm).step(algorithm, t, h)


def impulse_responses(master: Master, state: Mapping[str, object], t: float, h: float, steps: int,
                      offsets: np.ndarray) -> np.ndarray:
    """M_k for k = 0 .. steps-1, shape (steps, outputs, inputs): the connected outputs'
    response to each connected input offset by ``offsets[j]`` in the first step from
    ``state`` at time t, per unit of offset."""
    step = _python_step(master)
    values = exchanged(master)

    def trajectory(offset: tuple[Link, int, float] | None, steps: int, base: np.ndarray | None = None) -> np.ndarray:
        master.set_state(state)
        rows = [_outputs(master).copy()]  # the start, to size the growth by; dropped
        for k in range(steps):
            if k == 0 and offset is not None:
                link, index, delta = offset
                link.offset = (index, delta)
                link.write_offset()  # an input set before the step (Jacobi); Gauss-Seidel sets it again
            try:
                step(t + k * h, h)
            finally:
                for link, _ in values:
                    link.offset = None
            rows.append(_outputs(master).copy())
            # an unstable loop's long probe would overflow (and its growth is plain by now):
            # the unperturbed loop grows from round-off, a perturbed one from its offset
            if base is None or offset is None:
                grown = np.max(np.abs(rows[-1])) > GROWTH_LIMIT * max(1.0, np.max(np.abs(rows[0])))
            else:
                grown = np.max(np.abs(rows[-1] - base[k])) > GROWTH_LIMIT * abs(offset[2])
            if grown:
                break
        return np.array(rows[1:])

    base = trajectory(None, steps)
    responses = [trajectory((link, i, delta), len(base), base)
                 for (link, i), delta in zip(values, offsets, strict=True)]
    length = min(len(r) for r in responses)  # as far as every response went
    columns = [(r[:length] - base[:length]) / delta for r, delta in zip(responses, offsets, strict=True)]
    master.set_state(state)
    return np.stack(columns, axis=2)


def realise(markov: np.ndarray, tolerance: float = ORDER_TOLERANCE) -> np.ndarray:
    """The eigenvalues of the minimal realisation of impulse responses ``markov`` (shape
    (K, p, m), K >= 2 r + 1 for r blocks): the eigensystem realisation algorithm. Rows and
    columns are scaled to unit size first (outputs of different units)."""
    k, p, m = markov.shape
    rows = np.max(np.abs(markov), axis=(0, 2))
    cols = np.max(np.abs(markov), axis=(0, 1))
    scaled = markov / np.where(rows > 0, rows, 1.0)[None, :, None] / np.where(cols > 0, cols, 1.0)[None, None, :]
    r = (k - 1) // 2
    h0 = np.block([[scaled[i + j] for j in range(r)] for i in range(r)])
    h1 = np.block([[scaled[i + j + 1] for j in range(r)] for i in range(r)])
    u, s, vt = np.linalg.svd(h0)
    if s.size == 0 or s[0] == 0:
        return np.zeros(0, dtype=complex)
    n = int(np.sum(s > tolerance * s[0]))
    root = 1.0 / np.sqrt(s[:n])
    a = (root[:, None] * u[:, :n].T) @ h1 @ (vt[:n].T * root[None, :])
    eigenvalues = np.linalg.eigvals(a)
    return eigenvalues[np.argsort(-np.abs(eigenvalues), kind="stable")]


def window_length(master: Master) -> int:
    """Steps one realisation takes: 2 r + 1 for r blocks, enough for MAX_ORDER modes."""
    channels = max(1, min(len(exchanged(master)), len(_outputs(master))))
    return 2 * max(MIN_BLOCKS, -(-MAX_ORDER // channels)) + 1


def tail_start(markov: np.ndarray, window: int) -> int:
    """Where the latest window of ``window`` responses starts (a multiple of it) whose
    first response is at least TAIL_FLOOR of the largest (0 if none is)."""
    size = np.max(np.abs(markov), axis=(1, 2))
    start = 0
    for k in range(window, len(markov) - window + 1, window):
        if size[k] >= TAIL_FLOOR * size.max():
            start = k
    return start


def tail_eigenvalues(markov: np.ndarray, window: int) -> np.ndarray:
    """The realisation from the tail window, at the tightest order tolerance at which it
    and the window before it agree on the spectral radius (an LTI map gives every window
    the same; the loosest tolerance if none agree)."""
    start = tail_start(markov, window)
    earlier = max(0, start - window)
    for tolerance in (ORDER_TOLERANCE, *LOOSER_TOLERANCES):
        eigenvalues = realise(markov[start:start + window], tolerance)
        if start == earlier or eigenvalues.size == 0:
            return eigenvalues
        other = realise(markov[earlier:earlier + window], tolerance)
        radius, other_radius = np.abs(eigenvalues[0]), (np.abs(other[0]) if other.size else 0.0)
        if abs(radius - other_radius) <= AGREEMENT * max(radius, other_radius):
            return eigenvalues
    return eigenvalues


def step_stability(master: Master, state: Mapping[str, object], t: float, h: float,
                   relative_offset: float = 1e-6) -> StepStability:
    """The linearised step map at step ``h`` about ``state`` (saved at time t): each
    connected input offset by ``relative_offset`` times the largest of its value and 1."""
    if not exchanged(master):
        raise ValueError("the step map is realised from the values components exchange; these exchange none")
    master.set_state(state)
    offsets = relative_offset * np.maximum(1.0, np.abs(_outputs(master)))  # the values the inputs take
    window = window_length(master)
    markov = impulse_responses(master, state, t, h, WINDOWS * window, offsets)
    eigenvalues = tail_eigenvalues(markov, window)
    radius = float(np.abs(eigenvalues[0])) if eigenvalues.size else 0.0
    return StepStability(h, radius, eigenvalues, int(eigenvalues.size))


def largest_stable_step(steps: np.ndarray, radii: np.ndarray) -> float | None:
    """Where the spectral radius first reaches 1 going up in h (linear between the two
    steps around it); None if it stays below 1 at every step given."""
    order = np.argsort(steps)
    steps, radii = np.asarray(steps)[order], np.asarray(radii)[order]
    above = np.flatnonzero(radii >= 1.0)
    if above.size == 0:
        return None
    i = int(above[0])
    if i == 0:
        return 0.0
    return float(steps[i - 1] + (1.0 - radii[i - 1]) * (steps[i] - steps[i - 1]) / (radii[i] - radii[i - 1]))
