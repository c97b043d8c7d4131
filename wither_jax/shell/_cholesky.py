"""Sparse linear algebra for the Newton shell solver: CHOLMOD's Cholesky under METIS's ordering, a
rank-one update, and the eigenvalue nearest a shift."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp


class NotPositiveDefinite(Exception):
    """The matrix has no Cholesky factor."""


def nested_dissection(a: sp.csr_matrix, block: int) -> np.ndarray:
    """A fill-reducing ordering of the symmetric ``a`` (n, n): METIS's nested dissection of the graph of
    its ``block`` × ``block`` blocks (DOF ``block`` v + c of node v), each block's DOFs kept together.

    Returns the permutation p (new → old) such that ``a[p][:, p]`` is factorised. On the shell's
    Hessians it leaves 29 % less fill than the approximate minimum degree CHOLMOD falls back to
    without METIS (CVXOPT's wheels have none): 8.3 M against 11.6 M non-zeros of L at 20k triangles.
    """
    import pymetis

    n = a.shape[0] // block
    g = sp.csr_matrix((np.ones(a.nnz), a.indices, a.indptr), shape=a.shape)[::block, ::block].tocsr()
    g.setdiag(0)
    g.eliminate_zeros()
    g = (g + g.T).tocsr()  # METIS needs a symmetric graph without self-loops
    perm, _ = pymetis.nested_dissection(pymetis.CSRAdjacency(g.indptr, g.indices))
    perm = np.array(perm, dtype="l")  # C long: the integer buffer CVXOPT reads (not int64's 'q' spelling)
    if not np.array_equal(np.sort(perm), np.arange(n)):
        raise RuntimeError("METIS returned no permutation")
    return (block * perm[:, None] + np.arange(block, dtype="l")).reshape(-1)


class CholeskyFactor:
    """CHOLMOD's supernodal Cholesky (through CVXOPT) of symmetric CSR matrices, its analysis reused.

    ``factor(a)`` factorises ``a`` (its lower triangle is read), reusing the
    symbolic analysis (fill-reducing ordering, elimination tree) of the last
    matrix with the same sparsity; raises `NotPositiveDefinite`. ``solve(b)``
    then solves with the last factor. ``seconds`` and ``count``: the time spent in, and the number of,
    factorisations tried (failed ones included). ``block``: the size of the matrix's node blocks
    (3: a vertex's x, y, z), ordered together by `nested_dissection`; None: CHOLMOD's own ordering.
    """

    def __init__(self, block: int | None = 3):
        self._key = None
        self._symbolic = None
        self.block = block
        self.seconds = 0.0
        self.count = 0

    def factor(self, a: sp.csr_matrix) -> "CholeskyFactor":
        import cvxopt
        from cvxopt import cholmod

        t0 = time.perf_counter()
        self.count += 1
        a = a.tocsr()
        a.sum_duplicates()  # canonical: sorted, unique entries
        n = a.shape[0]
        key = (n, a.nnz, hash(a.indptr.tobytes()), hash(a.indices.tobytes()))
        try:
            if key != self._key:
                rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(a.indptr))
                cols = a.indices.astype(np.int64)
                lower = np.flatnonzero(rows >= cols)
                self._take = lower[np.lexsort((rows[lower], cols[lower]))]  # CHOLMOD's column-major order
                self._m = cvxopt.spmatrix(a.data[self._take], cvxopt.matrix(rows[self._take]),
                                          cvxopt.matrix(cols[self._take]), (n, n))
                cholmod.options["supernodal"] = 2
                if self.block and n % self.block == 0:
                    order = cvxopt.matrix(nested_dissection(a, self.block))
                    self._symbolic = cholmod.symbolic(self._m, p=order, uplo="L")
                else:
                    self._symbolic = cholmod.symbolic(self._m, uplo="L")
                self._key = key
            else:  # the same pattern: new values, the analysis kept
                self._m.V = cvxopt.matrix(np.ascontiguousarray(a.data[self._take], np.float64))
            cholmod.numeric(self._m, self._symbolic)
        except ArithmeticError as e:  # CHOLMOD: "not positive definite"
            raise NotPositiveDefinite(str(e)) from None
        finally:
            self.seconds += time.perf_counter() - t0
        self._n = n
        return self

    def nonzeros(self) -> int:
        """The non-zeros of the last factor L (its memory: 8 bytes each, plus indices). Reading it out
        converts CHOLMOD's factor, so the next `factor` analyses afresh."""
        from cvxopt import cholmod

        count = len(cholmod.getfactor(self._symbolic).V)
        self._key = None
        return count

    def solve(self, b):
        import cvxopt
        from cvxopt import cholmod

        x = cvxopt.matrix(np.array(b, np.float64).reshape(self._n, -1))
        cholmod.solve(self._symbolic, x)
        return np.asarray(x).reshape(np.shape(b))


class RankOneUpdate:
    """Solves with A + c u uᵀ from a factor of A (Sherman–Morrison): the volume term's dense part."""

    def __init__(self, factor: CholeskyFactor, u, c: float):
        self.factor, self.u, self.c = factor, np.asarray(u, np.float64).reshape(-1), float(c)
        self._au = factor.solve(self.u) if self.c else None

    def solve(self, b):
        x = self.factor.solve(b)
        if not self.c:
            return x
        return x - self._au * (self.c * float(self.u @ x) / (1.0 + self.c * float(self.u @ self._au)))


def eigenvalue_near(a, factor, sigma: float):
    """The eigenvalue of the symmetric ``a`` nearest ``sigma``, and its eigenvector, by shift-invert Lanczos.

    ``a``: a matrix or LinearOperator; ``factor``: solves with ``a - sigma I`` (so
    ``sigma`` below the lowest eigenvalue finds the lowest one).
    """
    from scipy.sparse.linalg import LinearOperator, eigsh

    n = a.shape[0]
    op = LinearOperator((n, n), matvec=lambda x: factor.solve(np.asarray(x).reshape(-1)), dtype=np.float64)
    w, v = eigsh(a, k=1, sigma=sigma, which="LM", OPinv=op, tol=1e-6, maxiter=200)
    return float(w[0]), np.asarray(v[:, 0])


def preconditioned_cg(operator, b, preconditioner, tol: float, max_iterations: int):
    """Solves ``operator x = b`` by conjugate gradients preconditioned by ``preconditioner.solve``,
    to ``‖b − operator x‖ ≤ tol ‖b‖``; returns ``(x, iterations)``, with x None where it cannot:
    a direction of non-positive curvature met (the operator is not positive definite there),
    or ``max_iterations`` spent.
    """
    b = np.asarray(b, np.float64).reshape(-1)
    x = np.zeros_like(b)
    r = b.copy()
    z = preconditioner.solve(r)
    p = z.copy()
    rz = float(r @ z)
    target = tol * float(np.linalg.norm(b))
    for k in range(1, max_iterations + 1):
        ap = operator.matvec(p)
        curvature = float(p @ ap)
        if not curvature > 0.0:
            return None, k
        step = rz / curvature
        x += step * p
        r -= step * ap
        if float(np.linalg.norm(r)) <= target:
            return x, k
        z = preconditioner.solve(r)
        rz_next = float(r @ z)
        p = z + (rz_next / rz) * p
        rz = rz_next
    return None, max_iterations
