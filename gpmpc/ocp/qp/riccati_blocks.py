"""Independent blocks of the stage variables of an OCP QP, for the riccati back end (``riccati_blocks.c``).

Two stage components (a state or an input of one stage) belong to the same block when some stage matrix couples them:
a nonzero entry of a dynamics row (x_{k+1} component r against an x_k or u_k component) or of the stage Hessian.
Blocks are the connected components of that graph. A feedback-linearised arm with diagonal weights has one block per
joint (the joint's angle, velocity, previous input and acceleration input), so its Riccati recursion splits into
one small recursion per joint. The blocks are found from the values of the QP at setup; the C solver checks them again
whenever the stage matrices change and falls back to the full recursion on a QP that couples two blocks, so a
structure that does not hold later costs speed, never correctness. QPs with path rows (C, D) are not split.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True)
class StageBlocks:
    """States ``x[b]`` and inputs ``u[b]`` of every block b (ascending within a block, blocks by their first
    member)."""

    x: tuple[tuple[int, ...], ...]
    u: tuple[tuple[int, ...], ...]

    @property
    def count(self) -> int:
        return len(self.x)

    def macros(self) -> list[str]:
        """The C solver's block macros (riccati_ipm.h); none for a single block."""
        if self.count <= 1:
            return []
        nx, nu = sum(map(len, self.x)), sum(map(len, self.u))
        xid, uid = np.empty(nx, int), np.empty(nu, int)
        for b, (xs, us) in enumerate(zip(self.x, self.u, strict=True)):
            xid[list(xs)], uid[list(us)] = b, b
        join = lambda v: ",".join(str(int(i)) for i in v)  # noqa: E731
        return [
            f"-DNBK={self.count}",
            f"-DBKX={join(i for xs in self.x for i in xs)}",
            f"-DBKXO={join(np.cumsum([0, *map(len, self.x)]))}",
            f"-DBKU={join(i for us in self.u for i in us)}",
            f"-DBKUO={join(np.cumsum([0, *map(len, self.u)]))}",
            f"-DBKXID={join(xid)}",
            f"-DBKUID={join(uid)}",
            f"-DBKMX={max(1, *map(len, self.x))}",
            f"-DBKMU={max(map(len, self.u))}",
            *(["-DBKSAME=1"] if len(set(map(len, self.x))) == 1 and len(set(map(len, self.u))) == 1 else []),
        ]


def single_block(nx: int, nu: int) -> StageBlocks:
    return StageBlocks(x=(tuple(range(nx)),), u=(tuple(range(nu)),))


def stage_blocks(P: sp.spmatrix, A: sp.spmatrix, *, N: int, nx: int, nu: int, nh: int) -> StageBlocks:
    """The blocks of the generic QP (P, A) in the layout of :mod:`gpmpc.ocp.qp_layout` (module docstring)."""
    if nh or nu == 0:
        return single_block(nx, nu)
    nX, nU = (N + 1) * nx, N * nu
    parent = list(range(nx + nu))  # local components: states 0..nx-1, inputs nx..nx+nu-1

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def local(cols: np.ndarray) -> np.ndarray:
        return np.where(cols < nX, cols % nx, nx + (cols - nX) % nu)

    pairs = []
    Ac = sp.coo_matrix(A)
    dyn = (Ac.data != 0.0) & (Ac.row >= nx) & (Ac.row < nX) & (Ac.col < nX + nU)
    pairs.append((Ac.row[dyn] % nx, local(Ac.col[dyn])))
    Pc = sp.coo_matrix(P)
    stage = (Pc.data != 0.0) & (Pc.row < nX + nU) & (Pc.col < nX + nU)
    pairs.append((local(Pc.row[stage]), local(Pc.col[stage])))
    for a, b in pairs:
        for i, j in set(zip(a.tolist(), b.tolist(), strict=True)):
            ri, rj = find(i), find(j)
            if ri != rj:
                parent[max(ri, rj)] = min(ri, rj)
    roots = [find(i) for i in range(nx + nu)]
    order = sorted(set(roots))
    x = tuple(tuple(i for i in range(nx) if roots[i] == r) for r in order)
    u = tuple(tuple(j for j in range(nu) if roots[nx + j] == r) for r in order)
    return StageBlocks(x=x, u=u)
