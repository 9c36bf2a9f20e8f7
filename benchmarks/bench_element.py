"""What the element technology buys where real time plays: coarse levels (#36).

Run: ``.venv/bin/python benchmarks/bench_element.py`` → ``results/element.json`` and
``results/element.png`` (``--plot`` redraws the figure from the saved file; ``--cantilever``
reruns the beam's rows only, keeping the others). Rows:

* ``case = "cantilever"``: the FEniCS modal demo's beam (L = 20, B = 0.5, H = 1, E = 1e5,
  ρ = 1e-3, clamped) with ``n`` bricks through the bending thickness, each ``element`` and
  ``nu``: the first frequency's error against Euler–Bernoulli (``rel_error_beam``).
* ``case = "phantom"``: the bundled phantom (origin held, 1 N at the insertion along the line
  of action), per ``level`` 16/8/4/2 and element: the lowest 10 frequencies' largest relative
  error against the 1× level of ``q1-incompatible`` (``max_freq_error``, ``mean_freq_error``),
  the insertion's displacement error (``static_error``), the 1× static solve mapped from the
  level (paper Sec. 4, ``mapping_l2_error``).
* ``case = "geometry"``: what the 4× level's frequency error is made of. Its own voxels, each
  split into 4³ (the 4× shape at the 1× brick size, held by the 4× support): the 4× level
  against it is the element's (discretization) error (``element_freq_error``, max and mean),
  it against the 1× level the coarse shape's and support's (``shape_freq_error``).
* ``case = "cost"``: assembly at 1× (best of 3) and a 10-mode solve at 2× per element, with the
  ratio to ``q1`` in the same run.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as sla

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, best_of, load, save  # noqa: E402

from voxmodal import fem, modal  # noqa: E402
from voxmodal.fem.element import ELEMENTS  # noqa: E402

BEST = "q1-incompatible"


def cantilever_rows() -> list[dict]:
    EB = 1.8751**2 / (2 * np.pi) * np.sqrt(1e5 * (0.5**3 / 12) / (1e-3 * 0.5 * 20**4))
    rows = []
    for nu in (0.0, 0.3, 0.45, 0.49, 0.499):
        for n in (1, 2, 4):
            h = 0.5 / n
            mesh = fem.VoxelMesh.from_mask(np.ones((40 * n, n, 2 * n), bool), h)
            free = np.flatnonzero(np.repeat(mesh.nodes[:, 0] > 1e-9, 3))
            for element in ELEMENTS:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)
                    mat = fem.Material(E=1e5, nu=nu, rho=1e-3, element=element)
                K, M = fem.assemble(mesh, mat)
                w2 = sla.eigsh(K[free][:, free], 1, M[free][:, free], sigma=0, which="LM")[0]
                f = float(np.sqrt(w2[0]) / (2 * np.pi))
                rows.append({"case": "cantilever", "element": element, "nu": nu, "n": n,
                             "frequency_hz": f, "rel_error_beam": f / EB - 1})
                print(rows[-1], flush=True)
    return rows


def phantom_solution(h, size, material, n_modes=10):
    mesh = h[size]
    held, loaded = h.region_nodes("origin", size), h.region_nodes("insertion", size)
    bc = fem.attachment_conditions(mesh, held, loaded, 1.0)
    K, M = fem.assemble(mesh, material)
    t0 = time.perf_counter()
    basis = modal.eigenmodes(K, M, n_modes, fixed_dofs=bc.fixed_dofs)
    seconds = time.perf_counter() - t0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        u = fem.solve_static(mesh, material, bc, K).displacement
    direction = bc.forces[loaded].sum(axis=0)
    insertion = float(u[loaded].mean(axis=0) @ direction / np.linalg.norm(direction))
    return basis.omega / (2 * np.pi), insertion, u, seconds


def phantom_rows() -> list[dict]:
    h = fem.build_hierarchy(fem.anconeus_phantom())
    f_ref, ins_ref, u_ref, _ = phantom_solution(h, 1, fem.Material(element=BEST))
    rows = []
    for element in ELEMENTS:
        for size in (16, 8, 4, 2):
            f, ins, u, seconds = phantom_solution(h, size, fem.Material(element=element))
            P, _ = fem.prolongation_matrix(h, size, 1)
            err = np.abs(f / f_ref - 1)
            rows.append({"case": "phantom", "element": element, "level": size,
                         "max_freq_error": float(err.max()), "mean_freq_error": float(err.mean()),
                         "first_freq_hz": float(f[0]), "static_error": ins / ins_ref - 1,
                         "mapping_l2_error": float(np.linalg.norm(P @ u - u_ref)
                                                   / np.linalg.norm(u_ref)),
                         "eigen_seconds": seconds})
            print(rows[-1], flush=True)
    return rows


def geometry_rows(split: int = 4) -> list[dict]:
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(4, 1))
    coarse = h[4]
    mask = np.zeros(tuple(coarse.voxel_index.max(axis=0) + 1), bool)
    mask[tuple(coarse.voxel_index.T)] = True
    for axis in range(3):
        mask = np.repeat(mask, split, axis=axis)
    refined = fem.VoxelMesh.from_mask(mask, np.array(coarse.h) / split, origin=coarse.corner,
                                      direction=np.array(coarse.direction))
    held = np.flatnonzero(h.regions["origin"].grown(max(coarse.h)).contains(refined.nodes))

    def lowest(mesh, nodes, material):
        K, M = fem.assemble(mesh, material)
        fixed = (3 * nodes[:, None] + np.arange(3)).ravel()
        return modal.eigenmodes(K, M, 10, fixed_dofs=fixed).freq_hz

    fine = lowest(h[1], h.region_nodes("origin", 1), fem.Material(element=BEST))
    rows = []
    for element in ELEMENTS:
        mat = fem.Material(element=element)
        shape = lowest(refined, held, mat)
        level = lowest(coarse, h.region_nodes("origin", 4), mat)
        e, s = np.abs(level / shape - 1), np.abs(shape / fine - 1)
        rows.append({"case": "geometry", "element": element, "level": 4, "split": split,
                     "element_freq_error": float(e.max()), "element_mean_error": float(e.mean()),
                     "shape_freq_error": float(s.max()), "shape_mean_error": float(s.mean())})
        print(rows[-1], flush=True)
    return rows


def cost_rows() -> list[dict]:
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(2, 1))
    rows, base = [], {}
    for element in ELEMENTS:
        mat = fem.Material(element=element)
        assembly, _ = best_of(lambda m=mat: fem.assemble(h[1], m))
        _, _, _, eigen = phantom_solution(h, 2, mat)
        base.setdefault("assembly", assembly)
        base.setdefault("eigen", eigen)
        rows.append({"case": "cost", "element": element, "assembly_1x_s": assembly,
                     "assembly_vs_q1": assembly / base["assembly"], "eigen_2x_s": eigen,
                     "eigen_vs_q1": eigen / base["eigen"]})
        print(rows[-1], flush=True)
    return rows


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    styles = {"q1": "o-", "q1-incompatible": "s-", "q1-bbar": "^--", "q1-sri": "v:"}
    for element, style in styles.items():
        for nu, colour in ((0.0, "C0"), (0.45, "C1"), (0.499, "C3")):
            pts = sorted((r["n"], abs(r["rel_error_beam"])) for r in rows
                         if r["case"] == "cantilever" and r["element"] == element
                         and r["nu"] == nu)
            left.loglog(*zip(*pts), style, color=colour, label=f"{element}, ν = {nu}")
        pts = sorted((r["level"], r["mean_freq_error"]) for r in rows
                     if r["case"] == "phantom" and r["element"] == element)
        if pts:                  # an element added since the phantom's rows were measured
            right.loglog(*zip(*pts), style, label=element)
    left.set(xlabel="bricks through the bending thickness", title="cantilever, 1st frequency",
             ylabel="|error| vs Euler–Bernoulli")
    right.set(xlabel="voxel size (level)", ylabel="mean error of the lowest 10 frequencies",
              title="phantom, against 1× q1-incompatible")
    left.legend(fontsize=6, ncol=3)
    right.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    if "--cantilever" in sys.argv[1:]:      # the beam's rows only, the others kept
        kept = [r for r in load("element") if r["case"] != "cantilever"]
        save("element", cantilever_rows() + kept, merged=True)
    elif "--plot" not in sys.argv[1:]:
        save("element", cantilever_rows() + phantom_rows() + geometry_rows() + cost_rows())
    plot(load("element"), RESULTS / "element.png")


if __name__ == "__main__":
    main()
