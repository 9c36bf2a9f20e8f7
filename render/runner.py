"""Runs a Scene's stages lazily (see :mod:`render.pipeline`)."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

import fem
import modal

from .pipeline import Results, Scene, StageRecord, _peak_gb, keys_for
from .stagecache import StageCache
from .table import format_table


class Runner:
    def __init__(self, scene: Scene, cache: StageCache, out_dir, echo):
        from fem.petsc import petsc_modules

        comm = petsc_modules()[0].COMM_WORLD
        # Under mpirun the static and modal solves are distributed; rank 0 does the rest.
        self.size, self.rank = comm.getSize(), comm.getRank()
        self.parallel = self.size > 1
        if self.rank != 0:
            echo = _silent
        self.scene, self.spec, self.cache, self.echo = scene, scene.spec, cache, echo
        self.out = Path(out_dir or self.spec["output"]["dir"])
        self.results = Results(self.spec)
        self.memo: dict = {}
        self._child_seconds: list[float] = []
        self.keys = keys_for(self.spec)

    # -- bookkeeping ------------------------------------------------------------------------
    def _record(self, name, status, detail="", seconds=0.0):
        rec = StageRecord(name, status, detail, seconds, _peak_gb())
        self.results.stages.append(rec)
        self.echo(f"[{status:>7}] {name:<12} {seconds:7.2f} s  {detail}")

    def get(self, name: str):
        """The stage's value, computing it (and, first, what it needs) on first use."""
        if name not in self.memo:
            self._child_seconds.append(0.0)
            t0 = time.perf_counter()
            value, status, detail = getattr(self, f"_{name}")()
            elapsed = time.perf_counter() - t0
            own = elapsed - self._child_seconds.pop()  # a stage's own time, not its inputs'
            if self._child_seconds:
                self._child_seconds[-1] += elapsed
            self.memo[name] = value
            self._record(name, status, detail, own)
        return self.memo[name]

    def cached(self, name: str, compute, to_arrays, from_arrays):
        # Under MPI every rank reads the same file, so all agree on a hit (and on the
        # collective solve after a miss); only rank 0 holds full results and writes.
        arrays = self.cache.load(self.keys[name])
        if arrays is not None:
            return from_arrays(arrays), "cached", f"from {self.keys[name]}"
        value, detail = compute()
        if self.rank == 0:
            self.cache.save(self.keys[name], to_arrays(value))
        return value, "ran", detail

    # -- stages -----------------------------------------------------------------------------
    def _volume(self):
        v = self.spec["volume"]
        if v["source"] == "anconeus":
            return fem.anconeus_phantom(), "ran", "bundled anconeus phantom"
        if v["source"] == "inclusion":
            return fem.inclusion_phantom(), "ran", "bundled inclusion phantom"
        spacing = v["spacing"]
        vol = fem.read_volume(v["source"], spacing=spacing, shape=v["shape"], dtype=v["dtype"],
                              surface_spacing=v["surface_spacing"], length_unit=v["length_unit"])
        return vol, "ran", v["source"]

    def _segmentation(self):
        v = self.spec["volume"]
        seg = fem.segment(self.get("volume"), sigma=v["sigma"], threshold=v["threshold"])
        return seg, "ran", f"{seg.n_voxels} voxels, dropped {list(seg.dropped)}"

    def _hierarchy(self):
        seg = self.get("segmentation")
        sizes = self.scene.sizes_needed()
        h = fem.build_hierarchy(seg, sizes, strict=self.spec["mesh"]["strict"])
        regions = {**h.regions, **{n: _region(r) for n, r in self.spec["regions"].items()}}
        h = fem.Hierarchy(h.levels, h.checks, h.dropped, h.build_seconds, h.spacing, h.corner,
                          regions)
        skipped = sorted(set(self.spec["mesh"]["sizes"]) - set(sizes), reverse=True)
        return h, "ran", (f"levels {list(h.sizes)}" +
                          (f" (not built: {skipped}, no output needs them)" if skipped else ""))

    def _nodes(self, names, size):
        h = self.get("hierarchy")
        return np.unique(np.concatenate([h.region_nodes(n, size) for n in names]))

    def _material(self):
        m = self.spec["material"]
        if not m["regions"]:
            return fem.Material(m["E"], m["nu"], m["rho"])
        mesh = self.get("hierarchy")[self.spec["mesh"]["simulate"]]
        h = self.get("hierarchy")
        values = {k: np.full(mesh.n_elements, float(m[k])) for k in ("E", "nu", "rho")}
        centers = mesh.element_centers()
        for entry in m["regions"]:
            inside = _lookup(h, entry["region"]).contains(centers)
            for k in ("E", "nu", "rho"):
                if k in entry:
                    values[k][inside] = float(entry[k])
        return fem.Material(**values)

    def problem(self):
        if "problem" not in self.memo:
            size = self.spec["mesh"]["simulate"]
            mesh = self.get("hierarchy")[size]
            b = self.spec["boundary"]
            fixed, loaded = self._nodes(b["fixed"], size), self._nodes(b["loaded"], size)
            d = self.spec["load"]["direction"]
            direction = None if d == "line_of_action" else d
            bc = fem.attachment_conditions(mesh, fixed, loaded, 1.0, direction, b["weighting"])
            self.memo["problem"] = (mesh, fixed, loaded, bc, self._material())
        return self.memo["problem"]

    def _matrices(self):
        mesh, *_, material = self.problem()
        K, M = fem.assemble(mesh, material)
        return (K, M), "ran", f"{mesh.n_dofs} DOF (recomputed: faster than a cache read)"

    def _static(self):
        forces = (self.spec["analysis"]["static"] or {"forces": [250.0, 500.0, 750.0,
                                                                 1000.0]})["forces"]

        def compute():
            if self.parallel:
                return self._static_distributed(forces)
            mesh, fixed, loaded, bc, material = self.problem()
            K, _ = self.get("matrices")
            out, strains, residuals = [], [], []
            with fem.StaticSolver(mesh, material, bc, K) as solver:
                for f in forces:
                    load = fem.BoundaryConditions(bc.fixed, bc.values, f * bc.forces)
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", UserWarning)
                        r = solver.solve(load)
                    out.append(r.displacement)
                    strains.append(r.max_strain)
                    residuals.append(r.residual)
            value = {"forces": np.array(forces, float), "displacement": np.array(out),
                     "max_strain": np.array(strains), "residual": np.array(residuals)}
            return value, f"{len(forces)} load cases, max residual {max(residuals):.1e}"

        return self.cached("static", compute, lambda v: v, dict)

    def _static_distributed(self, forces):
        from modal.parallel import distributed_static

        mesh, _, _, bc, material = self.problem()
        out, residuals = [], []
        for f in forces:
            u, res = distributed_static(mesh, material, fem.BoundaryConditions(
                bc.fixed, bc.values, f * bc.forces))
            out.append(u)
            residuals.append(res)
        strains = [float(fem.principal_strain_max(fem.voxel_strains(mesh, u)).max())
                   if u is not None else 0.0 for u in out]
        value = {"forces": np.array(forces, float), "residual": np.array(residuals),
                 "displacement": np.array(out) if self.rank == 0 else np.zeros(0),
                 "max_strain": np.array(strains)}
        return value, f"{len(forces)} load cases on {self.size} ranks"

    def _modes(self):
        from .pipeline import _n_modes

        a = self.spec["analysis"]["modes"]
        solver = self.spec["solver"]

        def compute():
            mesh, _, _, bc, material = self.problem()
            if self.parallel:
                from modal.parallel import distributed_eigenmodes

                if a and a["max_freq_hz"]:
                    raise fem.VoxmodalError("under MPI, ask for analysis.modes.n (a count)")
                basis = distributed_eigenmodes(mesh, material, bc.fixed_dofs, _n_modes(self.spec),
                                               options=solver["options"])
                return basis, f"{basis.n_modes} modes on {basis.meta['ranks']} ranks"
            K, M = self.get("matrices")
            kwargs = ({"max_freq_hz": a["max_freq_hz"]} if a and a["max_freq_hz"]
                      else {"n_modes": _n_modes(self.spec)})
            with _bar("eigenpairs converged", kwargs.get("n_modes")) as bar:
                basis = modal.eigenmodes(K, M, fixed_dofs=bc.fixed_dofs,
                                         backend=solver["backend"], method=solver["method"],
                                         options=solver["options"], coordinates=mesh.nodes,
                                         progress=lambda n: bar.update(n - bar.n), **kwargs)
            return basis, (f"{basis.n_modes} modes up to {basis.freq_hz[-1]:.1f} Hz, max "
                           f"residual {basis.residuals.max():.1e}")

        return self.cached("modes", compute, lambda b: b.arrays(), modal.ModalBasis.from_arrays)

    def excitation(self):
        _, _, _, bc, _ = self.problem()
        return modal.Excitation(bc.forces.ravel(), (_history(self.spec["load"]),))

    def times(self):
        from .pipeline import _times

        dt, n = _times(self.spec)
        return dt * np.arange(n + 1)

    def _dynamics(self):
        d = self.spec["analysis"]["dynamics"] or {"alpha": 1.0, "beta": 1e-4,
                                                  "static_correction": False, "n_modes": 20}

        def compute():
            basis = self.get("modes").truncated(d["n_modes"])
            times = self.times()
            model = self.modal_model(basis, d)
            res = model.simulate(times)
            return ({"times": times, "displacement": res.displacement},
                    f"{len(times)} frames, {basis.n_modes} modes, "
                    f"{1e3 * (res.meta['integrate_seconds'] + res.meta['reconstruct_seconds']):.1f}"
                    " ms")

        return self.cached("dynamics", compute, lambda v: v, dict)

    def modal_model(self, basis, d, **kw):
        mesh, _, _, bc, _ = self.problem()
        K = self.get("matrices")[0] if d["static_correction"] else None
        return modal.ModalModel(basis, self.excitation(), d["alpha"], d["beta"], K=K,
                                fixed_dofs=bc.fixed_dofs, static_correction=d["static_correction"],
                                **kw)

    def _reference(self):
        d = self.spec["analysis"]["dynamics"] or {"alpha": 1.0, "beta": 1e-4}
        ref = self.spec["analysis"]["reference"] or {"method": "newmark", "dt": None}

        def compute():
            mesh, _, _, bc, material = self.problem()
            K, M = self.get("matrices")
            times = self.times()
            dt_out = float(times[1] - times[0])
            sub = 1 if ref["dt"] is None else max(1, int(round(dt_out / ref["dt"])))
            system = modal.DirectSystem(K, M, bc.fixed_dofs, d["alpha"], d["beta"])
            steps = (len(times) - 1) * sub
            with _bar(f"{ref['method']} time steps", steps) as bar:
                res = modal.integrate_direct(system, self.excitation(), dt_out / sub, steps,
                                             ref["method"], subcycle=True,
                                             omega_max=modal.omega_max_bound(mesh, material),
                                             progress=bar.update)
            return ({"times": times, "displacement": res.displacement[::sub],
                     "seconds": np.array(res.meta["seconds"])},
                    f"{ref['method']}, dt = {dt_out / sub:.3g} s, {res.meta['seconds']:.2f} s")

        return self.cached("reference", compute, lambda v: v, dict)

    def _compare(self):
        d = self.spec["analysis"]["dynamics"] or {"alpha": 1.0, "beta": 1e-4,
                                                  "static_correction": True}
        ref = self.get("reference")
        basis = self.get("modes")
        reference = modal.Response(ref["times"], ref["displacement"])
        _, _, loaded, _, _ = self.problem()
        rows = []
        for k in self.spec["analysis"]["compare"]["modes"]:
            if k > basis.n_modes:
                continue
            for correct in (False, True):
                model = self.modal_model(basis.truncated(k), {**d, "static_correction": correct})
                t0 = time.perf_counter()
                res = model.simulate(ref["times"])
                secs = time.perf_counter() - t0
                rows.append({"n_modes": k, "static_correction": correct,
                             "relative_l2_error": modal.relative_l2_error(res, reference),
                             "seconds": secs, "speedup": float(ref["seconds"]) / secs})
        return rows, "ran", f"{len(rows)} modal variants against the reference"

    def _pictures(self):
        from .outputs import pictures

        files = pictures(self)
        self.results.outputs += files
        return files, "ran", ", ".join(p.name for p in files)

    # -- driver -----------------------------------------------------------------------------
    def run(self) -> Results:
        need = self.scene.needed_stages()
        if self.rank != 0:  # helper ranks take part in the distributed solves only
            for name in ("static", "modes"):
                if name in need:
                    self.get(name)
            return self.results
        order = ["static", "modes", "dynamics", "reference", "compare", "pictures"]
        for name in order:
            if name in need:
                self.results.values[name] = self.get(name)
            else:
                self._record(name, "skipped", _why_not(name))
        for name in ("volume", "segmentation", "hierarchy", "matrices"):
            if name not in self.memo:
                why = ("no output needs it" if name not in need else
                       "each rank assembled its own rows in the distributed solves"
                       if self.parallel and name == "matrices" else
                       "every stage that needs it was cached")
                self._record(name, "skipped", why)
        self.results.values["hierarchy"] = self.memo.get("hierarchy")
        from .outputs import reports

        self.results.outputs += reports(self)
        self.echo(summary_table(self.results))
        return self.results


def _bar(desc: str, total):
    """A tqdm progress bar on stderr (silent when stderr is not a terminal)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=f"          {desc}", leave=False, disable=None)


def _silent(*_args) -> None:
    pass


def summary_table(results: Results) -> str:
    rows = [[r.name, r.status, f"{r.seconds:.2f}", f"{r.peak_gb:.2f}"] for r in results.stages]
    return format_table(["stage", "status", "seconds", "peak memory GB"], rows)


def _why_not(name: str) -> str:
    return {"static": "no static analysis or static/volume picture asked for",
            "modes": "no modal analysis, dynamics, playback or mode picture asked for",
            "dynamics": "no dynamics, movie or comparison asked for",
            "reference": "no direct reference or comparison asked for (modal only)",
            "compare": "no comparison asked for",
            "pictures": "no picture asked for"}[name]


def _region(spec: dict) -> fem.Region:
    t = spec["type"]
    if t == "box":
        return fem.Box(tuple(spec["lo"]), tuple(spec["hi"]))
    if t == "sphere":
        return fem.Sphere(tuple(spec["center"]), float(spec["radius"]))
    return fem.HalfSpace(tuple(spec["point"]), tuple(spec["normal"]))


def _lookup(h: fem.Hierarchy, name: str) -> fem.Region:
    if name not in h.regions:
        raise fem.VoxmodalError(f"unknown region {name!r} (defined: {sorted(h.regions)})")
    return h.regions[name]


def _history(load: dict):
    t, mag = load["type"], load["magnitude"]
    if t == "step":
        return modal.Step(mag, load["t0"])
    if t == "ramp":
        return modal.Ramp(mag, load["t0"], load["t1"])
    if t == "sinusoid":
        return modal.Sinusoid(mag, load["freq_hz"])
    if t == "sampled":
        return modal.Sampled(tuple(load["times"]), tuple(mag * np.asarray(load["values"])))
    # Stern: the joint angle moves linearly from angle_from to angle_to over [t0, t1]
    a0, a1 = np.deg2rad(load["angle_from_deg"]), np.deg2rad(load["angle_to_deg"])
    ramp = modal.Ramp(a1 - a0, load["t0"], load["t1"])
    stern = modal.SternHistory(lambda t: a0 + ramp(t), load["activation"],
                               modal.SternMuscle(**load["muscle"]))
    return lambda t: mag * stern(t)
