"""The mechanical problem a scene describes: named regions, materials, what is held, the load.

:class:`ProblemParts` is the part of the scene runner (:class:`render.app.stages.Runner`) that
turns the scene's ``[regions]``, ``[material]``, ``[boundary]`` and ``[load]`` into fem and
modal objects on a level of the hierarchy (its ``get``, ``spec`` and ``memo`` are the runner's).
"""

from __future__ import annotations

import warnings

import numpy as np

from voxmodal import fem, modal
from voxmodal.fem.parallel import allreduce_max, world
from voxmodal.modal.eigen.parallel import METHODS

from .values import fibre_files, strain_forces

#: the eigen methods a scene may ask for under MPI (``auto``: the first)
DISTRIBUTED = (*METHODS, "lobpcg-gmg")


def region(spec: dict) -> fem.Region:
    """The :class:`fem.Region` of a scene's ``[regions]`` entry: exact unless ``grow``."""
    t = spec["type"]
    if t == "box":
        shape = fem.Box(tuple(spec["lo"]), tuple(spec["hi"]))
    elif t == "sphere":
        shape = fem.Sphere(tuple(spec["center"]), float(spec["radius"]))
    elif t == "plane":
        shape = fem.HalfSpace(tuple(spec["point"]), tuple(spec["normal"]))
    else:
        shape = fem.Extreme("xyz".index(spec["axis"]), spec["side"], float(spec.get("depth", 0)))
    return shape if spec.get("grow", False) else fem.Exact(shape)


def distributed_method(spec: dict) -> str:
    """The distributed eigen method a scene asks for under MPI (``auto`` stays ``auto``,
    resolved by :func:`distributed_modes` once the level is known); anything else refused in
    one line.

    >>> distributed_method({"analysis": {"modes": {"max_freq_hz": None}},
    ...                     "solver": {"method": "lobpcg-gmg"}})
    'lobpcg-gmg'
    """
    modes, method = spec["analysis"]["modes"], spec["solver"]["method"]
    allowed = ("auto", *DISTRIBUTED)
    if (modes is not None and modes["max_freq_hz"] is not None) or method not in allowed:
        raise fem.VoxmodalError(f"under MPI the eigen-solve takes a mode count (drop "
                                f"max_freq_hz / --max-freq) and solver.method in {allowed}")
    return method


def distributed_modes(parts, size: int, n: int) -> modal.ModalBasis:
    """The scene's ``n`` modes of level ``size`` under MPI, by :func:`distributed_method`
    (``auto``: :func:`modal.eigen.parallel.auto_method`, its reason recorded): LOBPCG + the
    distributed multigrid over :func:`multigrid_levels`, or a MUMPS-factored method
    (:func:`modal.distributed_eigenmodes`)."""
    method, options = distributed_method(parts.spec), parts.spec["solver"]["options"]
    h, fixed, reason = parts.get("hierarchy"), parts.fixed_dofs(size), None
    if method == "auto":
        gmg = any(s > size for s in h.sizes) and bool(parts.spec["boundary"]["fixed"])
        method, reason = modal.eigen.parallel.auto_method(h[size].n_dofs - len(fixed), gmg)
    if method == "lobpcg-gmg":
        levels, held = multigrid_levels(parts, size)
        with fem.petsc.temporary_options(options, "modal_"):
            basis = modal.eigen.parallel.distributed_gmg_eigenmodes(
                h, parts.material(size), held, n, sizes=levels)
    else:
        basis = modal.distributed_eigenmodes(h[size], parts.material(size), fixed, n,
                                             options=options, method=method)
    if reason is not None:
        basis.meta["auto"] = reason
    return basis


def load_history(load: dict, magnitude: float | None = None):
    """The scalar time history of a scene's ``[load]`` (multiplies the unit load pattern), at
    ``magnitude`` (N) where ``load.magnitude`` is not given (:meth:`ProblemParts.load_force`).

    >>> round(load_history({"type": "raised_cosine", "freq_hz": 2.0}, 3.0)(0.25), 12)
    3.0
    """
    t, mag = load["type"], load.get("magnitude") if magnitude is None else magnitude
    if t == "step":
        return modal.Step(mag, load["t0"])
    if t == "ramp":
        return modal.Ramp(mag, load["t0"], load["t1"])
    if t == "sinusoid":
        return modal.Sinusoid(mag, load["freq_hz"], np.deg2rad(load["phase_deg"]),
                              load["offset"])
    if t == "raised_cosine":          # from 0 to the peak and back: mag · ½(1 − cos 2πft)
        return modal.Sinusoid(mag / 2, load["freq_hz"], -np.pi / 2, mag / 2)
    if t == "sampled":
        return modal.Sampled(tuple(load["times"]), tuple(mag * np.asarray(load["values"])))
    # Stern: the joint angle moves linearly from angle_from to angle_to over [t0, t1]
    a0, a1 = np.deg2rad(load["angle_from_deg"]), np.deg2rad(load["angle_to_deg"])
    ramp = modal.Ramp(a1 - a0, load["t0"], load["t1"])
    stern = modal.SternHistory(lambda t: a0 + ramp(t), load["activation"],
                               modal.SternMuscle(**load["muscle"]))
    return lambda t: mag * stern(t)


def build_levels(parts, sizes) -> tuple[fem.Hierarchy, tuple[int, ...]]:
    """``(hierarchy, sizes)``: the scene's segmentation at ``sizes`` — and, when
    ``solver.method = "auto"`` meets a simulated level beyond a factor (no factor fits the
    memory available now), at the coarser sizes of ``mesh.sizes`` its multigrid needs too."""
    m, spec = parts.spec["mesh"], parts.spec
    h = fem.build_hierarchy(parts.get("segmentation"), sizes, strict=m["strict"])
    coarser = {s for s in m["sizes"] if s > m["simulate"]} - set(h.sizes)
    if (spec["solver"]["method"] != "auto" or parts.parallel or not coarser
            or not parts.scene.wants()["modes"] or not spec["boundary"]["fixed"]
            or modal.eigen.Auto().choose(h[m["simulate"]].n_dofs)[0].name != "lobpcg"):
        return h, sizes
    sizes = tuple(sorted({*sizes, *coarser}, reverse=True))
    return fem.build_hierarchy(parts.get("segmentation"), sizes, strict=m["strict"]), sizes


def auto_solver(parts, size: int):
    """``solver.method = "auto"``: the factor-free branch on the scene's multigrid when the
    hierarchy has a coarser level and something is held, else plain ``"auto"``."""
    h = parts.get("hierarchy")
    if any(s > size for s in h.sizes) and parts.spec["boundary"]["fixed"]:
        return modal.eigen.Auto(beyond=lambda: multigrid_solver(parts, size))
    return "auto"


def multigrid_levels(parts, size: int) -> tuple[list[int], dict]:
    """(levels, held nodes per level) of ``solver.method = "lobpcg-gmg"``: level ``size`` and
    the coarser levels of ``mesh.sizes`` down to the first with at most
    :data:`fem.levels.COARSEST_DOFS` free DOF, each holding the scene's fixed regions."""
    h = parts.get("hierarchy")
    names = parts.spec["boundary"]["fixed"]
    levels = fem.levels.cycle_sizes(h, size, lambda s: parts.nodes(names, s))
    if len(levels) < 2:
        raise fem.VoxmodalError(f"solver.method = 'lobpcg-gmg' needs a level coarser than "
                                f"mesh.simulate = {size} in mesh.sizes {list(h.sizes)}")
    if not names:
        raise fem.VoxmodalError("solver.method = 'lobpcg-gmg' needs held nodes "
                                "(boundary.fixed); a free body: use 'lobpcg' or 'auto'")
    return levels, {s: parts.nodes(names, s) for s in levels}


def multigrid_solver(parts, size: int):
    """``solver.method = "lobpcg-gmg"``: LOBPCG with geometric multigrid over
    :func:`multigrid_levels`."""
    h = parts.get("hierarchy")
    levels, held = multigrid_levels(parts, size)
    n_free = 3 * (h[size].n_nodes - len(held[size]))
    # the cycle in float32 (the products K·X stay double): at 1x, 50 modes in 306 s against
    # 378 s and 3.1 GB against 3.8 GB in one run, eigenvalues the same to 1e-11
    # (bench_gmg.py --fine 1 --eigen gmg8s,gmg8); the cycle's fine K assembled as memory allows
    storage = modal.eigen.gmg.gmg_storage(n_free, parts.scene.n_modes())
    mg = fem.Multigrid.of(h, {s: parts.material(s) for s in levels}, held, sizes=levels,
                          single=True, **storage)
    return modal.eigen.GmgLobpcg(mg)


class ProblemParts:
    """Regions, material, held DOFs and the load of a scene, on any level."""

    def nodes(self, names, size: int) -> np.ndarray:
        """Nodes of level ``size`` in the named regions (see :meth:`fem.Hierarchy.region_nodes`)."""
        h = self.get("hierarchy")
        voxelwise = {n: r for n, r in self.spec["regions"].items()
                     if r["type"] in ("label", "mask") and n in names}
        if voxelwise:
            found = [self.voxel_region_nodes(n, r, size) for n, r in voxelwise.items()]
            rest = [n for n in names if n not in voxelwise]
            return np.unique(np.concatenate([*found, self.nodes(rest, size)]))
        for name in names:
            if name not in h.regions:
                held = name in self.spec["boundary"]["fixed"]
                how = ("as --fix SPEC, or hold nothing (--free) for a free body" if held else
                       "as --load SPEC")
                raise fem.VoxmodalError(f"boundary region {name!r} is not defined for this "
                                        f"volume (defined: {sorted(h.regions)}); give it in "
                                        f"[regions] or {how}")
        if not names:
            return np.zeros(0, np.int64)
        return np.unique(np.concatenate([h.region_nodes(n, size) for n in names]))

    def voxel_region_nodes(self, name: str, spec: dict, size: int) -> np.ndarray:
        """Nodes of the level's bricks that hold a voxel of a label (or of a mask file)."""
        from voxmodal.fem.labels import label_nodes

        seg = self.get("segmentation")
        if spec["type"] == "label":
            if seg.labels is None:
                raise fem.VoxmodalError(f"regions.{name} selects by label, but the volume is "
                                        "not a label map (give [tissues] or --tissue)")
            return label_nodes(self.get("hierarchy")[size], seg.labels, spec["labels"])
        from voxmodal.fem.volume import on_grid_of

        grid = fem.Volume(seg.mask, seg.spacing, seg.origin, direction=seg.direction)
        bare = spec["file"].lower().endswith(".npy")    # no geometry: on the volume's grid
        other = fem.read_volume(spec["file"], spacing=seg.spacing if bare else None)
        if bare:
            if other.shape != grid.shape:
                raise fem.VoxmodalError(f"{spec['file']}: a mask of shape {other.shape} for a "
                                        f"volume of shape {grid.shape}: an .npy mask carries no"
                                        " geometry, so it must have the volume's shape")
            mask = other.data
        else:
            mask = on_grid_of(other, grid)             # by world position, not by shape
        return label_nodes(self.get("hierarchy")[size], (mask != 0).astype(np.int8), [1])

    def tissue_of_label(self) -> dict[int, int]:
        """Label → index of its tissue in ``[tissues]`` (scene order)."""
        return {label: i for i, t in enumerate(self.spec["tissues"].values())
                for label in t["labels"]}

    def material(self, size: int) -> fem.Material:
        """The material of level ``size``: the tissues' (by majority per brick) where the
        volume is a label map, the uniform one else; then per-region overrides (built once
        per level: the static, modal, reference and output stages all ask)."""
        if ("material", size) not in self.memo:
            self.memo[("material", size)] = self._build_material(size)
        return self.memo[("material", size)]

    def brick_tissues(self, size: int) -> np.ndarray:
        """(n_e,) index into ``tissues`` of each brick of level ``size`` (by majority)."""
        from voxmodal.fem.labels import element_tissue

        return element_tissue(self.get("hierarchy")[size], self.get("segmentation").labels,
                              self.tissue_of_label(), len(self.spec["tissues"]))

    def _build_material(self, size: int) -> fem.Material:
        m, tissues = self.spec["material"], list(self.spec["tissues"].values())
        if not m["regions"] and not tissues:
            return fem.Material(m["E"], m["nu"], m["rho"], m["element"])
        h = self.get("hierarchy")
        mesh = h[size]
        values = {k: np.full(mesh.n_elements, float(m[k])) for k in ("E", "nu", "rho")}
        if tissues:
            which = self.brick_tissues(size)
            for k in ("E", "nu", "rho"):
                values[k] = np.array([float(t.get(k, m[k])) for t in tissues])[which]
        centers = mesh.element_centers()
        for entry in m["regions"]:
            if entry["region"] not in h.regions:
                raise fem.VoxmodalError(f"material.regions: unknown region {entry['region']!r}"
                                        f" (defined: {sorted(h.regions)})")
            inside = h.regions[entry["region"]].contains(centers)
            for k in ("E", "nu", "rho"):
                if k in entry:
                    values[k][inside] = float(entry[k])
        return fem.Material(**values, element=m["element"])

    def fixed_dofs(self, size: int) -> np.ndarray:
        """The DOFs held on level ``size`` (none for a free body)."""
        names = self.spec["boundary"]["fixed"]
        held = self.nodes(names, size)
        if names and not len(held):
            raise fem.VoxmodalError(f"boundary.fixed = {names}: no node of the {size}x level "
                                    "lies in it")
        if len(held) == self.get("hierarchy")[size].n_nodes:
            described = [f"{n} = {self.spec['regions'][n]}" if n in self.spec["regions"] else n
                         for n in names]
            raise fem.VoxmodalError(f"boundary.fixed: {'; '.join(described)} holds every node "
                                    f"of the {size}x level: nothing is left to move")
        return (3 * held[:, None] + np.arange(3)).ravel()

    def fibres(self, size: int):
        """The muscle's fibres on level ``size``: those of the scene's fibre files
        (:func:`render.app.fibre_files.voxel_fibres`), else :func:`fem.fibres.harmonic_fibres`
        between the held and the loaded regions, or the one-line reason there are none."""
        if ("fibres", size) not in self.memo and fibre_files(self.spec):
            from voxmodal.fem.fibre_field import brick_fibres

            from .fibre_files import voxel_fibres

            unit, covered = voxel_fibres(self)
            self.memo[("fibres", size)] = brick_fibres(self.get("hierarchy")[size], unit,
                                                       covered, self.get("segmentation").mask)
        if ("fibres", size) not in self.memo:
            from voxmodal.fem.fibres import harmonic_fibres

            b = self.spec["boundary"]
            try:
                self.memo[("fibres", size)] = harmonic_fibres(
                    self.get("hierarchy")[size], self.nodes(b["fixed"], size),
                    self.nodes(b["loaded"], size))
            except fem.VoxmodalError as why:
                self.memo[("fibres", size)] = str(why)
        return self.memo[("fibres", size)]

    def support(self, size: int, loaded: bool = True) -> dict:
        """What is held and loaded on level ``size``: node counts, the loaded nodes left out
        because they are held, and the unit load's direction (its resultant)."""
        out = {"held_nodes": len(self.fixed_dofs(size)) // 3}
        if loaded:
            bc = self.unit_load(size)
            out.update(loaded_nodes=int(np.count_nonzero(np.abs(bc.forces).sum(axis=1))),
                       loaded_but_held=int(self.memo[("left_out", size)]),
                       direction=bc.forces.sum(axis=0).tolist())
        return out

    def support_summary(self, size: int, loaded: bool = True) -> str:
        """:meth:`support` as a phrase of the stage log."""
        s = self.support(size, loaded)
        text = f"{s['held_nodes']} nodes held" if s["held_nodes"] else "free body: nothing held"
        if loaded:
            d, left_out = s["direction"], s["loaded_but_held"]
            text += (f", {s['loaded_nodes']} loaded" + (f" ({left_out} more are held: left "
                                                        "out)" if left_out else "")
                     + f", the load along ({d[0]:+.2f}, {d[1]:+.2f}, {d[2]:+.2f})")
        return text

    def unit_load(self, size: int) -> fem.BoundaryConditions:
        """Fixed nodes and a total force of 1 N on the loaded nodes of level ``size``."""
        if ("unit_load", size) not in self.memo:
            mesh = self.get("hierarchy")[size]
            b = self.spec["boundary"]
            fixed, loaded = self.nodes(b["fixed"], size), self.nodes(b["loaded"], size)
            if not len(loaded):
                raise fem.VoxmodalError(f"boundary.loaded = {b['loaded']}: no node of the "
                                        f"{size}x level lies in it")
            d = self.spec["load"]["direction"]
            if d == "line_of_action" and not len(fixed):
                raise fem.VoxmodalError("load.direction = 'line_of_action' runs from the "
                                        "loaded to the held nodes, and boundary.fixed holds "
                                        "none: give load.direction as 3 numbers")
            if len(loaded) and not len(np.setdiff1d(loaded, fixed)):
                raise fem.VoxmodalError(f"boundary.loaded = {b['loaded']}: every loaded node "
                                        f"of the {size}x level is held by boundary.fixed = "
                                        f"{b['fixed']}, so the load moves nothing")
            bc = fem.attachment_conditions(mesh, fixed, loaded, 1.0,
                                           None if d == "line_of_action" else d, b["weighting"])
            self.memo[("unit_load", size)] = bc
            self.memo[("left_out", size)] = len(np.intersect1d(loaded, fixed))
        return self.memo[("unit_load", size)]

    def excitation(self) -> modal.Excitation:
        """The scene's load on the simulated level: unit pattern × history."""
        bc = self.unit_load(self.spec["mesh"]["simulate"])
        return modal.Excitation(bc.forces.ravel(),
                                (load_history(self.spec["load"], self.load_force()),))

    def load_force(self) -> float:
        """``load.magnitude`` (N); when not given, the peak force whose linear static solve
        on the simulated level reaches ``load.strain`` (a sinusoid: its amplitude, a sampled
        load: its largest value; a Stern load: 1, the muscle's own newtons)."""
        load = self.spec["load"]
        if load["magnitude"] is not None or load["type"] == "stern":
            return 1.0 if load["magnitude"] is None else load["magnitude"]
        force = strain_forces([load["strain"]], self.unit_strain(self.spec["mesh"]["simulate"]),
                              "load.strain", "load.magnitude")[0]
        return force / max(map(abs, load["values"])) if load["type"] == "sampled" else force

    def unit_strain(self, size: int, solver: fem.StaticSolver | None = None) -> float:
        """The largest principal strain of the linear static solve under the unit load (1 N) on
        level ``size``, residual-checked by the solver (``solver``: one already factored; the
        same value on every rank)."""
        if ("unit_strain", size) not in self.memo:
            bc, mesh = self.unit_load(size), self.get("hierarchy")[size]
            if solver is not None:
                strain = solver.solve(bc).max_strain
            elif self.parallel:
                strain = self.largest_strain(size, fem.distributed_static(
                    mesh, self.material(size), bc)[0])
            else:
                with fem.StaticSolver(mesh, self.material(size), bc,
                                      self.get("matrices", size)[0]) as solver, \
                        warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)   # a unit load's strain
                    strain = solver.solve(bc).max_strain
            self.memo[("unit_strain", size)] = strain
        return self.memo[("unit_strain", size)]

    def largest_strain(self, size: int, u: np.ndarray | None) -> float:
        """The largest principal strain of ``u`` on level ``size``; under MPI, of the solution
        rank 0 holds (``u`` None elsewhere), on every rank."""
        local = 0.0 if u is None else float(fem.principal_strain_max(fem.voxel_strains(
            self.get("hierarchy")[size], u)).max())
        return allreduce_max(world(), local) if self.parallel else local


def mapped(runner, u: np.ndarray, to: int) -> np.ndarray:
    """A simulated-level displacement on level ``to``, by the simulated bricks' shape functions."""
    simulated = runner.spec["mesh"]["simulate"]
    if simulated == to:
        return u
    P, _ = fem.prolongation_matrix(runner.get("hierarchy"), simulated, to)
    return P @ u
