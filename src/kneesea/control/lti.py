"""A discrete-time LTI system with a pure ``step``: the form every PC-side controller runs in.

The same object runs in the simulator (whose compiled kernel reads its matrices), in the
runtime (which calls :meth:`DiscreteStateSpace.step` once per cycle) and in exported code.

Examples
--------
An integrator x⁺ = x + T u, y = x, at 200 Hz:

>>> import numpy as np
>>> integ = DiscreteStateSpace(np.eye(1), np.array([[0.005]]), np.eye(1), np.zeros((1, 1)), 0.005)
>>> x = integ.initial_state()
>>> for _ in range(200):
...     x, y = integ.step(x, np.array([1.0]))
>>> round(float(x[0]), 6)
1.0
"""

from __future__ import annotations

from collections.abc import MutableSequence, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["DiscreteStateSpace", "FlatStateSpace", "rest_state_gain", "series", "step_flat"]

FloatArray = NDArray[np.float64]
Vector = Sequence[float] | FloatArray
"""Numbers in a row: tuples or lists in the runtime, arrays in the compiled kernel."""
MutableVector = MutableSequence[float] | FloatArray
Rows = Sequence[Sequence[float]] | FloatArray
"""A matrix row by row: tuples of tuples in the runtime, a 2-D array in the kernel."""


@dataclass(frozen=True, eq=False)
class DiscreteStateSpace:
    """x[k+1] = A x[k] + B u[k],  y[k] = C x[k] + D u[k], with sample time ``dt``.

    Attributes
    ----------
    a, b, c, d
        State-space matrices (shapes (n, n), (n, m), (p, n), (p, m)).
    dt
        Sample time (s), > 0.
    """

    a: FloatArray
    b: FloatArray
    c: FloatArray
    d: FloatArray
    dt: float

    def __post_init__(self) -> None:
        a, b, c, d = (
            np.atleast_2d(np.asarray(m, dtype=float)) for m in (self.a, self.b, self.c, self.d)
        )
        n = a.shape[0]
        if a.shape != (n, n):
            raise ValueError(f"DiscreteStateSpace.a has shape {a.shape}; must be square")
        if n == 0:
            b = b.reshape(0, d.shape[1])
            c = c.reshape(d.shape[0], 0)
        if b.shape[0] != n or c.shape[1] != n or d.shape != (c.shape[0], b.shape[1]):
            raise ValueError(
                "DiscreteStateSpace matrices do not conform: "
                f"A {a.shape}, B {b.shape}, C {c.shape}, D {d.shape}"
            )
        for name, m in zip("abcd", (a, b, c, d), strict=True):
            if not np.all(np.isfinite(m)):
                raise ValueError(f"DiscreteStateSpace.{name} has non-finite entries")
            m.setflags(write=False)
            object.__setattr__(self, name, m)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"DiscreteStateSpace.dt = {self.dt!r} is not allowed: must be > 0")

    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.a.shape[0])

    @property
    def n_inputs(self) -> int:
        """Number of inputs."""
        return int(self.b.shape[1])

    @property
    def n_outputs(self) -> int:
        """Number of outputs."""
        return int(self.c.shape[0])

    def flat(self) -> FlatStateSpace:
        """The single-output system in the flat row-major form :func:`step_flat` runs.

        Raises
        ------
        ValueError
            If the system has more than one output.
        """
        if self.n_outputs != 1:
            raise ValueError(f"flat form needs one output; this system has {self.n_outputs}")
        return FlatStateSpace(
            n_states=self.n_states,
            n_inputs=self.n_inputs,
            a=tuple(tuple(float(v) for v in row) for row in self.a),
            b=tuple(tuple(float(v) for v in row) for row in self.b),
            c=tuple(float(v) for v in self.c.ravel()),
            d=tuple(float(v) for v in self.d.ravel()),
        )

    def initial_state(self) -> FloatArray:
        """The zero state."""
        return np.zeros(self.n_states)

    def steady_state(self, u: ArrayLike) -> FloatArray:
        """The state in equilibrium for a constant input (for bumpless starts).

        Raises
        ------
        ValueError
            If the system has a pole at z = 1 (an integrator has no equilibrium for u ≠ 0).
        """
        u_arr = np.atleast_1d(np.asarray(u, dtype=float))
        m = np.eye(self.n_states) - self.a
        if self.n_states and np.linalg.cond(m) > 1e12:
            raise ValueError("system has a pole at z = 1; no unique steady state")
        return np.asarray(np.linalg.solve(m, self.b @ u_arr)) if self.n_states else np.zeros(0)

    def step(self, x: FloatArray, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Advance one sample: return (x[k+1], y[k]). Pure: ``x`` is not modified."""
        u_arr = np.atleast_1d(np.asarray(u, dtype=float))
        y = self.c @ x + self.d @ u_arr
        return self.a @ x + self.b @ u_arr, y

    def simulate(self, u: ArrayLike, x0: ArrayLike | None = None) -> FloatArray:
        """Run over an input sequence of shape (k, m) or (k,); return outputs (k, p)."""
        u_arr = np.asarray(u, dtype=float)
        if u_arr.ndim == 1:
            u_arr = u_arr[:, None]
        x = np.zeros(self.n_states) if x0 is None else np.asarray(x0, dtype=float)
        out = np.empty((u_arr.shape[0], self.n_outputs))
        for k in range(u_arr.shape[0]):
            out[k] = self.c @ x + self.d @ u_arr[k]
            x = self.a @ x + self.b @ u_arr[k]
        return out

    def frequency_response(self, f_hz: ArrayLike) -> NDArray[np.complex128]:
        """Frequency response at ``f_hz`` (Hz), shape (len(f), p, m)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        z = np.exp(2j * np.pi * f * self.dt)
        d = np.broadcast_to(self.d.astype(complex), (f.size, *self.d.shape))
        if self.n_states == 0:
            return np.array(d)
        lam = z[:, None, None] * np.eye(self.n_states)[None] - self.a[None]
        x = np.linalg.solve(lam, np.broadcast_to(self.b.astype(complex), (f.size, *self.b.shape)))
        return np.asarray(self.c[None] @ x + d)

    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of A (z-plane)."""
        return np.asarray(np.linalg.eigvals(self.a), dtype=complex)

    def is_stable(self, margin: float = 1e-9) -> bool:
        """True when every pole lies strictly inside the unit circle."""
        return bool(np.all(np.abs(self.poles()) < 1.0 - margin))


@dataclass(frozen=True)
class FlatStateSpace:
    """A single-output :class:`DiscreteStateSpace` as tuples of floats, row by row.

    The form in which both engines step a controller or filter with :func:`step_flat`: the
    runtime with these tuples, the compiled kernel with the same numbers as arrays
    (:meth:`arrays`). ``a`` holds n rows of n, ``b`` n rows of m, ``c`` n and ``d`` m numbers.
    """

    n_states: int
    n_inputs: int
    a: tuple[tuple[float, ...], ...]
    b: tuple[tuple[float, ...], ...]
    c: tuple[float, ...]
    d: tuple[float, ...]

    def arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(a, b, c, d) as contiguous float arrays of shapes (n, n), (n, m), (n,), (m,)."""
        n, m = self.n_states, self.n_inputs
        return (
            np.array(self.a, dtype=np.float64).reshape(n, n),
            np.array(self.b, dtype=np.float64).reshape(n, m),
            np.array(self.c, dtype=np.float64).reshape(n),
            np.array(self.d, dtype=np.float64).reshape(m),
        )


def step_flat(
    a: Rows,
    b: Rows,
    c: Vector,
    d: Vector,
    x: Vector,
    u: Vector,
    x_next: MutableVector,
) -> float:
    """One sample of a single-output system in flat form: returns y = D u + C x, writes
    x_next = B u + A x.

    This is the one implementation of a controller or filter step: the runtime calls it with
    tuples and lists, the compiled kernel (:mod:`kneesea.sim.kernel`) compiles this very
    function and calls it with arrays. Each sum runs inputs first, then states, left to right,
    from −0 (which adds nothing, not even to a −0), so an exact zero entry adds an exact zero:
    the error form of :mod:`kneesea.control.torque_loop` runs bit for bit as the SISO
    controller it came from.
    """
    # zip without strict=: numba, which compiles this, has no such argument
    y = -0.0
    for dj, uj in zip(d, u):  # noqa: B905
        y += dj * uj
    for ci, xi in zip(c, x):  # noqa: B905
        y += ci * xi
    for i, (arow, brow) in enumerate(zip(a, b)):  # noqa: B905
        acc = -0.0
        for bj, uj in zip(brow, u):  # noqa: B905
            acc += bj * uj
        for aj, xj in zip(arow, x):  # noqa: B905
            acc += aj * xj
        x_next[i] = acc
    return y


def rest_state_gain(sys: DiscreteStateSpace) -> tuple[float, ...]:
    """g with x = g u the state at rest under a constant scalar input u (a SISO filter's
    bumpless start): both engines start a filter at ``g[i] * u``, so they start alike.

    Raises
    ------
    ValueError
        If the system is not single-input or has a pole at z = 1.
    """
    if sys.n_inputs != 1:
        raise ValueError(f"rest_state_gain needs one input; this system has {sys.n_inputs}")
    return tuple(float(v) for v in sys.steady_state([1.0]))


def series(first: DiscreteStateSpace, second: DiscreteStateSpace) -> DiscreteStateSpace:
    """``second`` after ``first`` (y = second(first(u))), both SISO-compatible, same dt."""
    if not np.isclose(first.dt, second.dt):
        raise ValueError(f"series: sample times differ ({first.dt} s vs {second.dt} s)")
    if first.n_outputs != second.n_inputs:
        raise ValueError("series: output count of the first must equal input count of the second")
    n1, n2 = first.n_states, second.n_states
    a = np.block([[first.a, np.zeros((n1, n2))], [second.b @ first.c, second.a]])
    b = np.vstack([first.b, second.b @ first.d])
    c = np.hstack([second.d @ first.c, second.c])
    d = second.d @ first.d
    return DiscreteStateSpace(a, b, c, d, first.dt)
