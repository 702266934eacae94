"""Fixtures of the OCP/QP tests."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from gpmpc.ocp.qp import riccati as ric


@pytest.fixture
def captured(monkeypatch):
    """Records the generic QP (P, q, A, l, u) each RiccatiBackend receives (l, u also at each feedback solve)."""
    data: dict = {}
    setup, update = ric.RiccatiBackend.setup, ric.RiccatiBackend.update

    def spy_setup(self, P, q, A, l, u):
        data.update(P=sp.csc_matrix(P, copy=True), A=sp.csc_matrix(A, copy=True), q=q.copy(), l=l.copy(), u=u.copy())
        data["P"].sort_indices()
        data["A"].sort_indices()
        return setup(self, P, q, A, l, u)

    def spy_update(self, *, q=None, l=None, u=None, Px=None, Ax=None):
        for k, v in (("q", q), ("l", l), ("u", u)):
            if v is not None:
                data[k] = np.array(v, dtype=float)
        if Px is not None:
            data["P"].data[:] = Px
        if Ax is not None:
            data["A"].data[:] = Ax
        return update(self, q=q, l=l, u=u, Px=Px, Ax=Ax)

    def spy_feedback(self):  # the feedback phase reads the vectors bound at setup (one C call)
        l, u = self._bound_arrays[3:5]
        data["l"], data["u"] = np.array(l, dtype=float), np.array(u, dtype=float)
        return feedback(self)

    def spy_update_bound(self, *, q=False, Px=False, Ax=False):  # the preparation's data, from the bound arrays
        bq, bP, bA = self._bound_arrays[:3]
        if q:
            data["q"] = np.array(bq, dtype=float)
        if Px:
            data["P"].data[:] = bP
        if Ax:
            data["A"].data[:] = bA
        return update_bound(self, q=q, Px=Px, Ax=Ax)

    feedback, update_bound = ric.RiccatiBackend.solve_feedback, ric.RiccatiBackend.update_bound
    monkeypatch.setattr(ric.RiccatiBackend, "update_bound", spy_update_bound)
    monkeypatch.setattr(ric.RiccatiBackend, "setup", spy_setup)
    monkeypatch.setattr(ric.RiccatiBackend, "update", spy_update)
    monkeypatch.setattr(ric.RiccatiBackend, "solve_feedback", spy_feedback)
    return data
