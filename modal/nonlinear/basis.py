"""The reduced basis of a nonlinear model: linear modes, the load's static shape, and their
modal derivatives (Barbič & James 2005), mass-orthonormalized.

A St. Venant–Kirchhoff body's internal force is a cubic polynomial in u,
f(u) = K u + Q(u, u) + C(u, u, u). Its modal derivatives Ψᵢⱼ = K⁻¹ Q(vᵢ, vⱼ) are the second-order
response to a displacement in span{vᵢ, vⱼ}: the membrane stretch that a bent sheet needs, which
no linear mode contains. :func:`quadratic_force` takes Q from the exact force by polarization,
so it serves any model the force does.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from voxmodal import fem
from voxmodal.fem.hyperelastic import displacement_gradients, has_bubbles, internal_force

#: relative size below which a candidate vector adds nothing new (mass-Gram eigenvalue)
DEPENDENT = 1e-10


def quadratic_force(mesh: fem.VoxelMesh, material: fem.Material, a: np.ndarray,
                    b: np.ndarray, model: str = "stvk") -> np.ndarray:
    """Q(a, b): the symmetric bilinear (second-order) part of the internal force, (n_dofs,).

    With g(u) = ½(f(u) + f(−u)), Q(a, b) = ¼(g(a + b) − g(a − b)) / (sa sb) for ``a`` and
    ``b`` scaled by sa, sb. For St. Venant–Kirchhoff on the paper's brick the force is a cubic,
    g(u) = Q(u, u) exactly, and the scale is unit largest displacement gradient, where the
    cancellation loses least. Otherwise (neo-Hookean, or bubbles that follow u nonlinearly)
    g(su) = s²Q + O(s⁴): two scales 1e-2 and 5e-3 and Richardson's extrapolation leave O(s⁴),
    about 1e-8 relative.

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((2, 1, 1), bool), 0.01)
    >>> a = np.random.default_rng(0).normal(size=mesh.n_dofs)
    >>> bool(np.allclose(quadratic_force(mesh, fem.Material(), a, 2 * a),
    ...                  2 * quadratic_force(mesh, fem.Material(), a, a)))
    True
    """
    polynomial = model == "stvk" and not has_bubbles(material)
    sa, sb = (1.0 / max(np.abs(displacement_gradients(mesh, v)).max(), 1e-300) for v in (a, b))

    def even(u):
        return 0.5 * (internal_force(mesh, material, u.reshape(-1, 3), model)
                      + internal_force(mesh, material, -u.reshape(-1, 3), model)).ravel()

    def at(scale):
        x, y = (scale * s * np.asarray(v, float).ravel() for s, v in ((sa, a), (sb, b)))
        return 0.25 * (even(x + y) - even(x - y)) / (scale**2 * sa * sb)

    return at(1.0) if polynomial else (4.0 * at(5e-3) - at(1e-2)) / 3.0


@dataclass(frozen=True, eq=False)
class NonlinearBasis:
    """Mass-orthonormal columns U (Uᵀ M U = I) with where each candidate came from.

    Attributes
    ----------
    vectors : (n_dofs, r), zero on fixed DOFs
    labels : the candidates' names before orthonormalization ("mode 0", "load", "d(0,load)")
    seconds : precomputation cost by part
    coefficients : (c, r) the columns as combinations of the c weighted candidates (in the
        order of ``labels``): what carries a per-candidate companion field, such as the
        bubbles of the incompatible brick, onto the basis
    """

    vectors: np.ndarray
    labels: tuple = ()
    seconds: dict = field(default_factory=dict)
    coefficients: np.ndarray | None = None

    @property
    def size(self) -> int:
        return self.vectors.shape[1]


def mass_orthonormal(V: np.ndarray, m: np.ndarray, size: int | None = None) -> np.ndarray:
    """Columns spanning ``V``'s dominant mass-weighted directions, Uᵀ diag(m) U = I: the
    mass-PCA of Barbič & James, keeping ``size`` directions (all independent ones if None).

    >>> V = np.array([[1.0, 1.0], [0.0, 1e-14], [0.0, 0.0]])
    >>> mass_orthonormal(V, np.ones(3)).shape      # the second column adds nothing
    (3, 1)
    """
    return V @ mass_pca(V, m, size)


def mass_pca(V: np.ndarray, m: np.ndarray, size: int | None = None) -> np.ndarray:
    """The (c, k) combinations C of :func:`mass_orthonormal`'s columns, V C.

    >>> V = np.array([[3.0], [0.0]])
    >>> mass_pca(V, np.ones(2)).tolist()
    [[0.3333333333333333]]
    """
    gram = V.T @ (m[:, None] * V)
    vals, vecs = np.linalg.eigh(0.5 * (gram + gram.T))
    order = np.argsort(vals)[::-1]
    vals, vecs = vals[order], vecs[:, order]
    keep = int(np.sum(vals > DEPENDENT * vals[0]))
    keep = keep if size is None else min(keep, size)
    return vecs[:, :keep] / np.sqrt(vals[:keep])


def exact_pca(V: np.ndarray, m: np.ndarray, exact, size: int | None = None) -> np.ndarray:
    """The (c, k) combinations C of ``V``'s columns whose span holds the columns ``exact``
    (indices) exactly and, beyond them, the mass-PCA (:func:`mass_pca`) of what the others
    add, to ``size`` columns in all; (V C)ᵀ diag(m) V C = I.

    The exact columns are orthonormalized on the vectors themselves (classical Gram–Schmidt,
    twice): through the Gram matrix their span would only be held to the square root of
    machine precision, and a nearly incompressible body's force is sensitive to that (a
    1e-3 miss of an equilibrium left a residual of 18% of the muscle's rest force).

    >>> V = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    >>> C = exact_pca(V, np.ones(3), [1], size=2)
    >>> U = V @ C
    >>> bool(np.allclose(U @ U.T @ V[:, 1], V[:, 1])), U.shape
    (True, (3, 2))
    """
    exact = [int(i) for i in exact]
    c = V.shape[1]
    Q, coef = [], []                    # orthonormal columns and their combinations of V
    for i in exact:
        v, x = V[:, i].copy(), np.eye(c)[:, i]
        norm0 = np.sqrt(v @ (m * v))
        for _ in range(2):
            for q, cq in zip(Q, coef):
                p = q @ (m * v)
                v -= p * q
                x -= p * cq
        norm = np.sqrt(v @ (m * v))
        if norm > 1e-8 * norm0:         # else it lies in the span already
            Q.append(v / norm)
            coef.append(x / norm)
    if size is not None and len(Q) > size:
        raise fem.VoxmodalError(f"size = {size}: the basis must hold {len(Q)} exact columns "
                                "(equilibria and tangent modes); need size at least that")
    if not Q:
        return mass_pca(V, m, size)
    Ce = np.column_stack(coef)
    Qm = np.column_stack(Q) * m[:, None]
    R = np.eye(c) - Ce @ (Qm.T @ V)     # the candidates less their part in the exact span
    rest = size - len(Q) if size is not None else None
    Cr = mass_pca(V @ R, m, rest) if rest != 0 else np.zeros((c, 0))
    return np.column_stack([Ce, R @ Cr])


def nonlinear_basis(mesh: fem.VoxelMesh, material: fem.Material, bc: fem.BoundaryConditions,
                    modes: np.ndarray, omega: np.ndarray, derivative_modes: int = 4,
                    size: int | None = None, model: str = "stvk",
                    snapshots: np.ndarray | None = None, exact_snapshots: int = 0,
                    tangent_modes: np.ndarray | None = None) -> NonlinearBasis:
    """Linear modes, the static shape of ``bc``'s load, and the modal derivatives of every pair
    among the first ``derivative_modes`` modes and that shape, mass-PCA'd to ``size`` columns.

    Parameters
    ----------
    modes, omega : (n_dofs, k) mass-normalized modes of ``mesh`` under ``bc``'s fixed DOFs and
        their ω (rad/s); each is weighted by ω₁/ωᵢ, a derivative Ψᵢⱼ by ω₁²/(ωᵢωⱼ) (the load's
        shape counts as ω₁), as a unit force excites them.
    derivative_modes : how many modes enter the derivatives (pairs grow as its square).
    size : columns kept (None: every independent one).
    snapshots : (n_dofs, s) full nonlinear solutions joining the candidates, each at unit mass
        norm (:func:`static_snapshots`): past a buckling load the modes and derivatives hold
        the solution to a fraction of a percent, yet the reduced energy's minimum is tens of
        percent away; what they miss is small but decides the branch.
    exact_snapshots : how many of the first ``snapshots`` the basis spans exactly
        (:func:`exact_pca`): equilibria the reduced model then reproduces, up to its cubature.
    tangent_modes : (n_dofs, k) further candidates spanned exactly, after the snapshots (the
        lowest modes of the tangent at a deformed equilibrium, say: its small vibrations,
        which the rest shape's modes and derivatives mass-PCA'd miss).

    Returns
    -------
    NonlinearBasis

    Examples
    --------
    >>> import numpy as np
    >>> from voxmodal import fem, modal
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((4, 1, 1), bool), 0.01)
    >>> mat = fem.Material(E=1e4, nu=0.3, rho=1000.0)
    >>> bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0))
    ...       .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.04), total=(0, 0, -1e-3)))
    >>> K, M = fem.assemble(mesh, mat)
    >>> b = modal.eigenmodes(K, M, 4, fixed_dofs=bc.fixed_dofs)
    >>> nb = nonlinear_basis(mesh, mat, bc, b.vectors, b.omega, derivative_modes=2)
    >>> U = nb.vectors
    >>> bool(np.allclose(U.T @ M @ U, np.eye(nb.size), atol=1e-10)), nb.labels[4]
    (True, 'load')
    """
    if not 0 <= derivative_modes <= modes.shape[1]:
        raise fem.VoxmodalError(f"derivative_modes = {derivative_modes}: allowed 0 … "
                                f"{modes.shape[1]} (the modes given)")
    if size is not None and size < 1:
        raise fem.VoxmodalError(f"size = {size}: need at least 1 column")
    snapshots = np.zeros((mesh.n_dofs, 0)) if snapshots is None else np.asarray(snapshots)
    if snapshots.ndim != 2 or snapshots.shape[0] != mesh.n_dofs:
        raise fem.VoxmodalError(f"snapshots of shape {snapshots.shape}: need ({mesh.n_dofs}, s)")
    bad = [i for i, u in enumerate(snapshots.T) if not (np.isfinite(u).all() and u.any())]
    if bad:
        raise fem.VoxmodalError(f"snapshot {bad[0]}: need a finite, nonzero displacement")
    t0 = time.perf_counter()
    m = fem.lumped_mass_vector(mesh, material)
    with fem.StaticSolver(mesh, material, bc) as solver:
        seconds = {"factor": time.perf_counter() - t0}
        columns, labels = _candidates(mesh, material, bc, solver, m, modes, omega,
                                      derivative_modes, model, seconds)
    tangent_modes = np.zeros((mesh.n_dofs, 0)) if tangent_modes is None else tangent_modes
    if tangent_modes.shape[0] != mesh.n_dofs or not np.isfinite(tangent_modes).all():
        raise fem.VoxmodalError(f"tangent_modes of shape {tangent_modes.shape}: need finite "
                                f"({mesh.n_dofs}, k)")
    if not 0 <= exact_snapshots <= snapshots.shape[1]:
        raise fem.VoxmodalError(f"exact_snapshots = {exact_snapshots}: allowed 0 … "
                                f"{snapshots.shape[1]} (the snapshots given)")
    for i, u in enumerate(tangent_modes.T):
        columns.append(u / np.sqrt(u @ (m * u)))
        labels.append(f"tangent mode {i}")
    for i, u in enumerate(snapshots.T):       # at unit mass norm, as the other candidates
        columns.append(u / np.sqrt(u @ (m * u)))
        labels.append(f"snapshot {i}")
    V = np.column_stack(columns)
    V[bc.fixed_dofs] = 0.0
    first = len(columns) - snapshots.shape[1]
    exact = list(range(first, first + exact_snapshots)) + list(
        range(first - tangent_modes.shape[1], first))
    C = exact_pca(V, m, exact, size) if exact else mass_pca(V, m, size)
    return NonlinearBasis(V @ C, tuple(labels), seconds, C)   # V, so U, holds fixed DOFs at 0


def deformed_modes(mesh: fem.VoxelMesh, material: fem.Material, bc: fem.BoundaryConditions,
                   model, u: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` lowest modes (n_dofs, k) of the tangent at the equilibrium ``u`` of
    ``model``, K_t(u) φ = ω² M φ (lumped M, ``bc``'s DOFs held), residual-checked by
    :func:`modal.eigenmodes`: the small vibrations about a deformed state, for
    :func:`nonlinear_basis`'s ``tangent_modes``. Raises in one line where that tangent is not
    positive definite (an equilibrium past a buckling point).

    >>> import numpy as np
    >>> from voxmodal import fem, modal
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((4, 2, 1), bool), 0.01)
    >>> mat = fem.Material(E=1e4, nu=0.3, rho=1000.0)
    >>> bc = fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0))
    >>> K, M = fem.assemble(mesh, mat)
    >>> rest = modal.eigenmodes(K, M, 2, fixed_dofs=bc.fixed_dofs).vectors
    >>> at_rest = deformed_modes(mesh, mat, bc, "stvk", np.zeros(mesh.n_dofs), 2)  # = K's
    >>> bool(np.allclose(abs(rest.T @ M @ at_rest), np.eye(2), atol=1e-8))
    True
    """
    import scipy.sparse as sp

    from voxmodal.fem.hyperelastic import tangent
    from voxmodal.modal.eigen import eigenmodes

    if k == 0:
        return np.zeros((mesh.n_dofs, 0))
    Kt = tangent(mesh, material, np.asarray(u, float).reshape(-1, 3), model)
    M = sp.diags(fem.lumped_mass_vector(mesh, material))
    try:
        return eigenmodes(Kt, M, k, fixed_dofs=bc.fixed_dofs).vectors
    except fem.VoxmodalError as exc:
        where = f"activation {model.activation:g}" if hasattr(model, "activation") else "u"
        raise fem.VoxmodalError(f"no modes of the tangent at {where} ("
                                f"{str(exc).splitlines()[0]}): is it past a buckling "
                                "point?") from None


def static_snapshots(mesh: fem.VoxelMesh, material: fem.Material, bc: fem.BoundaryConditions,
                     loads, model: str = "stvk") -> np.ndarray:
    """(n_dofs, len(loads)) full nonlinear static solutions under ``loads`` × ``bc``'s load,
    residual-checked (:func:`fem.hyperelastic.solve_nonlinear`): training shapes for
    :func:`nonlinear_basis`'s ``snapshots``. One load path per direction reaches them all.

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((4, 1, 1), bool), 0.01)
    >>> mat = fem.Material(E=1e4, nu=0.3, rho=1000.0)
    >>> bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0))
    ...       .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.04), total=(0, 0, -1e-3)))
    >>> S = static_snapshots(mesh, mat, bc, [0.5, 1.0])
    >>> S.shape == (mesh.n_dofs, 2), round(float(abs(S[:, 1]).max() / abs(S[:, 0]).max()), 2)
    (True, 2.0)
    """
    from voxmodal.fem.hyperelastic import solve_nonlinear

    if any(x == 0 for x in loads):
        raise fem.VoxmodalError("snapshot at 0 × the load: the rest shape adds nothing")
    # one load path per direction, to its largest load, stopping at the others on the way
    found = {}
    for sign in (1.0, -1.0):
        path = sorted(x for x in loads if sign * x > 0)
        if not path:
            continue
        largest = path[-1] if sign > 0 else path[0]
        try:
            res = solve_nonlinear(mesh, material, replace(bc, forces=largest * bc.forces),
                                  model=model, stops=[x / largest for x in path if x != largest])
        except fem.VoxmodalError as exc:
            raise fem.VoxmodalError(f"snapshot at {largest:.4g} × the load: {exc}") from None
        for x in path:                     # the path's steps land on each stop exactly
            found[x] = res.displacement_at(x / largest).ravel()
    columns = [found[x] for x in loads]
    return np.column_stack(columns) if columns else np.zeros((mesh.n_dofs, 0))


def _candidates(mesh, material, bc, solver, m, modes, omega, derivative_modes, model, seconds):
    """The weighted candidate columns and their names."""
    load = _solve(solver, bc, bc.forces.ravel())
    load /= np.sqrt(load @ (m * load))
    w1 = float(omega[0])
    columns = [modes[:, i] * w1 / omega[i] for i in range(modes.shape[1])] + [load]
    labels = [f"mode {i}" for i in range(modes.shape[1])] + ["load"]
    seeds = [(modes[:, i], w1 / omega[i], str(i)) for i in range(derivative_modes)]
    seeds.append((load, 1.0, "load"))
    t0 = time.perf_counter()
    for i, (a, wa, na) in enumerate(seeds):
        for b, wb, nb in seeds[i:]:
            psi = _solve(solver, bc, quadratic_force(mesh, material, a, b, model))
            columns.append(wa * wb * psi / np.sqrt(max(psi @ (m * psi), 1e-300)))
            labels.append(f"d({na},{nb})")
    seconds["derivatives"] = time.perf_counter() - t0
    return columns, labels


def _solve(solver: fem.StaticSolver, bc: fem.BoundaryConditions, rhs: np.ndarray) -> np.ndarray:
    """K⁻¹ rhs on the free DOFs (residual-checked by the solver); scale-free, so the strain
    warning meant for physical loads is silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return solver.solve(replace(bc, forces=rhs.reshape(-1, 3).copy())).displacement.ravel()
