"""Fast numeric calls of CasADi functions through their memory buffers.

Calling a CasADi Function from Python converts every argument and result to and from its DM
type, which for the kinetostatic residual costs more than the evaluation itself (about 110 µs
a call against 40 µs through the buffers). The equilibrium solver evaluates its residual and
Jacobian some fifty times per load, so it calls them through :class:`FastFunction`: one
equilibrium fell from about 5 ms to 2 ms. (Compiling the functions to C as well gave 1.6 ms,
not worth a compiler dependency and a disk cache.)
"""

from __future__ import annotations

import numpy as np


class FastFunction:
    """Numeric evaluation of a CasADi Function through its memory buffers.

    Calling a Function from Python converts every argument and result to and from CasADi's DM
    (about 50–100 µs for the kinetostatic residual), more than the evaluation itself once
    compiled (5 µs). This wrapper keeps preallocated NumPy buffers bound to the function
    (``Function.buffer``), copies the arguments in, evaluates, and returns fresh dense arrays
    (column-major results reshaped; sparse results scattered). Numeric use only: symbolic
    callers use the Function itself.
    """

    def __init__(self, fun):
        self.fun = fun
        self._buf, self._eval = fun.buffer()
        self._args = []
        for i in range(fun.n_in()):
            sp = fun.sparsity_in(i)
            if not sp.is_dense():
                raise ValueError(f"{fun.name()}: input {i} is sparse; FastFunction needs dense "
                                 "inputs")
            a = np.zeros(sp.nnz())
            self._buf.set_arg(i, memoryview(a))
            self._args.append(a)
        self._res = []
        for i in range(fun.n_out()):
            sp = fun.sparsity_out(i)
            r = np.zeros(sp.nnz())
            self._buf.set_res(i, memoryview(r))
            rows, cols = (np.array(v, int) for v in sp.get_triplet())
            self._res.append((r, sp.shape, sp.is_dense(), rows, cols))

    def name(self):
        return self.fun.name()

    def __call__(self, *args):
        for a, x in zip(self._args, args):
            np.copyto(a, np.asarray(x, float).reshape(-1, order="F"))
        self._eval()
        out = []
        for r, shape, dense, rows, cols in self._res:
            if dense:
                out.append(r.reshape(shape, order="F").copy())
            else:
                full = np.zeros(shape)
                full[rows, cols] = r
                out.append(full)
        return out
