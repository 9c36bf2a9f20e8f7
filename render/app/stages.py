"""The stages of a scene run, each computed at most once and only when needed
(see :mod:`render.app.scene`). Under ``mpirun`` the static and modal solves are distributed
and rank 0 does the rest."""

from __future__ import annotations

import dataclasses
import time
import warnings
from pathlib import Path

import numpy as np

from voxmodal import fem, modal
from voxmodal.fem.atomic import check_writable, remove_stale_temporaries
from voxmodal.fem.cache import ArrayCache
from voxmodal.modal.eigen.solvers import describe_solver

from .disk import check_free_space, written_bytes
from .fibre_files import voxel_fibres
from .problem import (
    ProblemParts,
    auto_solver,
    build_levels,
    distributed_method,
    distributed_modes,
    multigrid_solver,
    region,
)
from .results import (
    STAGES,
    WHY_NOT,
    Results,
    StageRecord,
    peak_memory_gb,
    reference_detail,
    stage_table,
)
from .schema import setting
from .table import progress_bar
from .values import fibre_files, strain_forces


class Runner(ProblemParts):
    """Runs one scene: each stage at most once, cached where it is expensive."""

    def __init__(self, scene, cache: ArrayCache, out_dir, echo):
        """``scene``: a :class:`render.app.Scene`; ``cache``: where its stages are kept."""
        from voxmodal.fem.petsc import petsc_modules

        comm = petsc_modules()[0].COMM_WORLD
        self.size, self.rank = comm.getSize(), comm.getRank()
        self.parallel = self.size > 1
        self.scene, self.spec, self.cache = scene, scene.spec, cache
        self.echo = echo if self.rank == 0 else (lambda *_: None)
        out = self.spec["output"]["dir"] if out_dir is None else str(out_dir)
        self.out = Path(out) if out else None      # None: print the tables, write no file
        self.results = Results(self.spec)
        if self.out is not None:
            echo(f"output directory: {self.out.resolve()}")
            check_writable(self.out, "output.dir")
        for folder in (self.out, cache.dir):  # what a killed earlier run left half-written
            if folder is not None and self.rank == 0:
                for path in remove_stale_temporaries(folder):
                    echo(f"removed {path}, left half-written by a run that was stopped")
        self.memo: dict = {}
        self.assemble_seconds: dict[int, float] = {}
        self._child_seconds: list[float] = []
        self.keys = scene.keys()
        playback = self.spec["analysis"]["playback"]
        if playback and playback["live"] != "off":
            from .live import check_live

            check_live(playback)

    # -- bookkeeping ------------------------------------------------------------------------
    def record(self, name, status, detail="", seconds=0.0):
        """Log one stage: its status, detail, own seconds and the peak memory so far."""
        rec = StageRecord(name, status, detail, seconds, peak_memory_gb())
        self.results.stages.append(rec)
        self.echo(f"[{status:>7}] {name:<12} {seconds:7.2f} s  {detail}")

    def get(self, name: str, *args):
        """The stage's value, computing it (and, first, what it needs) on first use."""
        key = (name, *args)
        if key not in self.memo:
            self._child_seconds.append(0.0)
            t0 = time.perf_counter()
            value, status, detail = getattr(self, f"_{name}")(*args)
            elapsed = time.perf_counter() - t0
            own = elapsed - self._child_seconds.pop()  # a stage's own time, not its inputs'
            if self._child_seconds:
                self._child_seconds[-1] += elapsed
            self.memo[key] = value
            self.record(name, status, detail, own)
        return self.memo[key]

    def cached(self, key: str, compute, to_arrays, from_arrays):
        """The value under ``self.keys[key]`` from the cache, or computed and stored."""
        # Under MPI every rank reads the same file, so all agree on a hit (and on the
        # collective solve after a miss); only rank 0 holds full results and writes.
        arrays = self.cache.load(self.keys[key])
        if arrays is not None:
            return from_arrays(arrays), "cached", f"from {self.keys[key]}"
        value, detail = compute()
        if self.rank == 0:
            self.cache.save(self.keys[key], to_arrays(value))
        return value, "ran", detail

    # -- geometry ---------------------------------------------------------------------------
    def _volume(self):
        v = self.spec["volume"]
        if v["source"] == "anconeus":
            return fem.anconeus_phantom(), "ran", "bundled anconeus phantom"
        if v["source"] == "inclusion":
            return fem.inclusion_phantom(), "ran", "bundled inclusion phantom"
        spacing = v["spacing"]
        if isinstance(spacing, list) and len(spacing) == 1:
            spacing = spacing[0]
        vol = fem.read_volume(v["source"], spacing=spacing, shape=v["shape"], dtype=v["dtype"],
                              order=v["order"], surface_spacing=v["surface_spacing"],
                              length_unit=v["length_unit"])
        mm = ", ".join(f"{1e3 * h:.4g}" for h in vol.spacing)
        return vol, "ran", f"{v['source']}: {'×'.join(map(str, vol.shape))} voxels of {mm} mm"

    def _segmentation(self):
        v = self.spec["volume"]
        if self.spec["tissues"]:
            from voxmodal.fem.labels import segment_labels

            seg = segment_labels(self.get("volume"), self.tissue_of_label(),
                                 list(self.spec["tissues"]))
        else:
            seg = fem.segment(self.get("volume"), sigma=v["sigma"], threshold=v["threshold"])
        return seg, "ran", (f"threshold {seg.threshold:.4g} ({seg.threshold_rule}): "
                            f"{seg.n_voxels} voxels = {1e6 * seg.tissue_volume:.4g} cm³, "
                            f"dropped {list(seg.dropped)}")

    def _hierarchy(self):
        h, sizes = build_levels(self, self.scene.sizes_needed())
        regions = {**h.regions, **{n: region(r) for n, r in self.spec["regions"].items()
                                   if r["type"] not in ("label", "mask")}}
        h = dataclasses.replace(h, regions=regions)
        skipped = sorted(set(self.spec["mesh"]["sizes"]) - set(sizes), reverse=True)
        return h, "ran", (f"levels {list(h.sizes)}" +
                          (f" (not built: {skipped}, no output needs them)" if skipped else ""))

    def _matrices(self, size: int):
        mesh = self.get("hierarchy")[size]
        t0 = time.perf_counter()
        K, M = fem.assemble(mesh, self.material(size))
        self.assemble_seconds[size] = time.perf_counter() - t0
        return (K, M), "ran", f"{size}x: {mesh.n_dofs} DOF (recomputed: faster than a cache read)"

    # -- analyses ---------------------------------------------------------------------------
    def _static(self):
        sizes, table = self.scene.static_sizes(), setting(self.spec, "static")
        forces, levels, ran = table["forces"], {}, []
        for size in sizes:      # without forces, the first level's strains set every level's
            levels[size], status = self._static_level(size, forces, table["strains"])
            forces = levels[size]["forces"].tolist()
            ran.append(status)
        worst = max(float(r["residual"].max()) for r in levels.values())
        status = "cached" if set(ran) == {"cached"} else "ran"
        scaled = "" if table["forces"] else (f" ({forces[0]:.3g}–{forces[-1]:.3g} N: largest "
                                             f"strains {table['strains']})")
        return levels, status, (f"{len(forces)} load case(s) at {sizes}x{scaled}, max residual "
                                f"{worst:.1e}; {self.support_summary(sizes[0])}")

    def _static_level(self, size: int, forces, strains):
        def compute():
            if self.parallel:
                return self._static_distributed(size, forces, strains), f"on {self.size} ranks"
            bc = self.unit_load(size)
            mesh = self.get("hierarchy")[size]
            K, _ = self.get("matrices", size)
            rows = []
            with fem.StaticSolver(mesh, self.material(size), bc, K) as solver, \
                    warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)      # the report states it
                forces_n = forces or strain_forces(strains, self.unit_strain(size, solver))
                for f in forces_n:
                    rows.append(solver.solve(fem.BoundaryConditions(bc.fixed, bc.values,
                                                                    f * bc.forces)))
            return {"forces": np.array(forces_n, float), "dofs": np.array(mesh.n_dofs),
                    "displacement": np.array([r.displacement for r in rows]),
                    "max_strain": np.array([r.max_strain for r in rows]),
                    "residual": np.array([r.residual for r in rows]),
                    "seconds": np.array([self.assemble_seconds.get(size, 0.0),
                                         rows[0].seconds["factor"],
                                         max(r.seconds["solve"] for r in rows)]),
                    "solver": np.array(rows[0].solver)}, ""

        value, status, _ = self.cached(f"static-{size}", compute, lambda v: v, dict)
        return value, status

    def _static_distributed(self, size: int, forces, strains) -> dict:
        bc = self.unit_load(size)
        mesh = self.get("hierarchy")[size]
        out, residuals, seconds = [], [], []
        if not forces:
            forces = strain_forces(strains, self.unit_strain(size))
        for f in forces:
            t0 = time.perf_counter()
            u, res = fem.distributed_static(mesh, self.material(size), fem.BoundaryConditions(
                bc.fixed, bc.values, f * bc.forces))
            seconds.append(time.perf_counter() - t0)
            out.append(u)
            residuals.append(res)
        return {"forces": np.array(forces, float), "residual": np.array(residuals),
                "dofs": np.array(mesh.n_dofs),
                "displacement": np.array(out) if self.rank == 0 else np.zeros(0),
                "max_strain": np.array([self.largest_strain(size, u) for u in out]),
                "seconds": np.array([0.0, max(seconds), max(seconds)]),
                "solver": np.array(f"mumps ({self.size} ranks)")}

    def _modes(self):
        a = self.spec["analysis"]["modes"]
        band = a is not None and a["max_freq_hz"] is not None
        solver = self.spec["solver"]
        size = self.spec["mesh"]["simulate"]
        n = None if band else self.scene.n_modes()

        def compute():
            mesh = self.get("hierarchy")[size]
            fixed = self.fixed_dofs(size)
            if self.parallel:
                basis = distributed_modes(self, size, n)
            else:
                K, M = self.get("matrices", size)
                method = solver["method"]
                if method in ("lobpcg-gmg", "auto"):
                    method = (multigrid_solver if method != "auto" else auto_solver)(self, size)
                with progress_bar("eigenpairs converged", n) as bar:
                    basis = modal.eigenmodes(K, M, n, max_freq_hz=a["max_freq_hz"] if band
                                             else None, fixed_dofs=fixed,
                                             method=method, options=solver["options"],
                                             coordinates=mesh.nodes,
                                             progress=lambda k: bar.update(k - bar.n))
            held = f" ({self.support_summary(size, loaded=False)})"
            solver_line = describe_solver(basis.meta)
            return basis, (f"{basis.n_modes} modes up to {basis.freq_hz[-1]:.4g} Hz{held}, "
                           f"max residual {basis.residuals.max():.1e}; {solver_line}")

        return self.cached("modes", compute, lambda b: b.arrays(), modal.ModalBasis.from_arrays)

    def times(self) -> np.ndarray:
        """The output times of the dynamics and the reference."""
        dt, n = self.scene.times()
        return dt * np.arange(n + 1)

    def modal_model(self, basis: modal.ModalBasis, correct: bool, **kw) -> modal.ModalModel:
        """The modal model of ``basis`` under the scene's load and damping."""
        d = self.spec["damping"]
        size = self.spec["mesh"]["simulate"]
        K = self.get("matrices", size)[0] if correct else None
        return modal.ModalModel(basis, self.excitation(), d["alpha"], d["beta"], K=K,
                                fixed_dofs=self.fixed_dofs(size), static_correction=correct,
                                **kw)

    def _dynamics(self):
        d = setting(self.spec, "dynamics")

        def compute():
            basis = self.get("modes").truncated(d["n_modes"])
            times = self.times()
            res = self.modal_model(basis, d["static_correction"]).simulate(times)
            ms = 1e3 * (res.meta["integrate_seconds"] + res.meta["reconstruct_seconds"])
            return ({"times": times, "displacement": res.displacement},
                    f"{len(times)} frames, {basis.n_modes} modes, {ms:.1f} ms, peak load "
                    f"{self.load_force():.3g} N")

        return self.cached("dynamics", compute, lambda v: v, dict)

    def _reference(self):
        d, ref = self.spec["damping"], setting(self.spec, "reference")
        size = self.spec["mesh"]["simulate"]

        def compute():
            mesh = self.get("hierarchy")[size]
            K, M = self.get("matrices", size)
            system = modal.DirectSystem(K, M, self.fixed_dofs(size), d["alpha"], d["beta"])
            times = self.times()
            with progress_bar(f"{ref['method']} time steps", None) as bar:
                res, change, secs, dt = modal.converged_reference(
                    system, self.excitation(), times, ref["method"], ref["dt"],
                    ref["tolerance"], ref["max_halvings"],
                    omega_max=modal.omega_max_bound(mesh, self.material(size)),
                    progress=bar.update)
            value = {"times": times, "displacement": res.displacement,
                     "seconds": np.array(secs), "dt": np.array(dt),
                     "change": np.array(np.nan if change is None else change)}
            return value, reference_detail(ref, value)

        return self.cached("reference", compute, lambda v: v, dict)

    def _compare(self):
        d = self.spec["damping"]
        ref = self.get("reference")
        basis = self.get("modes")
        size = self.spec["mesh"]["simulate"]
        K, M = self.get("matrices", size)
        reference = modal.Response(ref["times"], ref["displacement"])
        loaded = self.nodes(self.spec["boundary"]["loaded"], size)
        ks = [k for k in self.spec["analysis"]["compare"]["modes"] if k <= basis.n_modes]
        rows = modal.compare(K, M, self.fixed_dofs(size), basis, self.excitation(), reference,
                             float(ref["seconds"]), loaded, ks, d["alpha"], d["beta"])
        return [r.__dict__ for r in rows], "ran", f"{len(rows)} modal variants against the " \
                                                   "reference"

    def _nonlinear(self):
        from .studies import nonlinear_study

        return nonlinear_study(self)

    def _active(self):
        from .studies import active_study

        return active_study(self)

    def _playback(self):
        from voxmodal.render.playback import play_offscreen, playback_model

        p = self.spec["analysis"]["playback"]
        if p["live"] != "off":
            from .live import run_live

            return run_live(self)
        d = self.spec["damping"]
        m = self.spec["mesh"]
        h = self.get("hierarchy")
        basis = self.get("modes").truncated(p["n_modes"])
        model, surface = playback_model(h, m["simulate"], m["show"], basis, self.excitation(),
                                        d["alpha"], d["beta"])
        scale = self.spec["output"]["scale"] or 1.0
        if self.out is None:
            raise fem.VoxmodalError("playback writes a movie: give an output directory")
        path = self.out / f"play.{self.spec['output']['movie']}"
        stats = play_offscreen(model, surface, p["dt"] * np.arange(p["frames"]), path, scale,
                               view=self.spec["output"]["view"])
        self.results.outputs.append(path)
        from .outputs import write_playback

        self.results.outputs += write_playback(self, model, surface,
                                               p["dt"] * np.arange(p["frames"]))
        value = dict(stats.__dict__, simulated=m["simulate"], shown=m["show"])
        return value, "ran", (
            f"simulated at {m['simulate']}x with {stats.n_modes} modes, shown at {m['show']}x "
            f"({stats.surface_points} surface points, float32); simulation + reconstruction: "
            f"{stats.batch_fps:,.0f} frames/s batched, {stats.stream_fps:,.0f} frames/s "
            f"streamed; rendering: {stats.render_fps:.1f} frames/s; {path.name}")

    def _pictures(self):
        from .outputs import pictures

        files = pictures(self)
        self.results.outputs += files
        return files, "ran", ", ".join(p.name for p in files)

    # -- driver -----------------------------------------------------------------------------
    def run(self) -> Results:
        """Run every needed stage, log the rest as skipped, write the reports."""
        need = self.scene.needed_stages()
        if self.parallel and "modes" in need:
            distributed_method(self.spec)   # refused before any work
        if fibre_files(self.spec):          # a bad fibre file, too
            voxel_fibres(self)
        o = self.spec["output"]
        if self.out is not None and self.rank == 0 and (o["vtu"] or o["npz"]):
            check_free_space(self.out, written_bytes(self), "output.dir")
        if self.rank != 0:  # helper ranks take part in the distributed solves only
            for name in ("static", "modes"):
                if name in need:
                    self.get(name)
            return self.results
        for name in STAGES[4:]:
            if name in need:
                self.results.values[name] = self.get(name)
            else:
                self.record(name, "skipped", WHY_NOT[name])
        o = self.spec["output"]
        if self.spec["analysis"]["mesh"] is not None or (self.out and (o["vtu"] or o["npz"])):
            self.get("hierarchy")  # the level table, VTUs and results.npz's coordinates
        for name in STAGES[:4]:
            if not any(key[0] == name for key in self.memo):
                why = ("each rank assembled its own rows in the distributed solves"
                       if self.parallel and name == "matrices" else
                       "every stage that needs it was cached" if name in need else
                       "no output needs it")
                self.record(name, "skipped", why)
        self.results.values["hierarchy"] = self.memo.get(("hierarchy",))
        from .outputs import reports

        self.results.outputs += reports(self)
        self.echo(stage_table(self.results))
        return self.results
