import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from mpi import mpirun, needs_mpirun

from voxmodal import fem
from voxmodal.fem.atomic import TAG
from voxmodal.render.app.cli import main


def test_version(capsys):
    try:
        main(["--version"])
    except SystemExit as exc:
        assert exc.code == 0
    assert re.match(r"voxmodal \d+\.\d+", capsys.readouterr().out)


def test_mesh_writes_levels_matching_the_table(tmp_path, capsys):
    assert main(["mesh", "--sizes", "16", "8", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for size in (16, 8):
        grid = pv.read(tmp_path / f"mesh_{size}.vtu")
        row = next(line for line in out.splitlines() if line.strip().startswith(f"{size}x"))
        voxels, nodes = map(int, row.split()[1:3])
        assert (grid.n_cells, grid.n_points) == (voxels, nodes)
        brick, extent = row.split()[-2:]                      # in mm
        assert brick == "×".join([f"{0.4 * size:.3g}"] * 3)   # the phantom's 0.4 mm voxels
        np.testing.assert_allclose([float(x) for x in extent.split("×")],
                                   1e3 * np.diff(grid.bounds)[::2], rtol=2e-3)


def test_mesh_bad_file_is_one_clear_error(tmp_path, capsys):
    bad = tmp_path / "x.raw"
    bad.write_bytes(b"\0" * 10)
    assert main(["mesh", str(bad), "--shape", "2", "2", "2", "--dtype", "uint16"]) == 2
    err = capsys.readouterr().err
    assert "x.raw" in err and "10 bytes" in err and "Traceback" not in err


def test_static_is_linear_in_the_force_and_notes_the_strain(capsys):
    assert main(["static", "--sizes", "16", "--lods", "16", "--forces", "250", "500",
                 "--no-cache"]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.startswith("16x")]
    (u1, u2) = (float(r[3]) for r in rows)
    assert abs(u2 / u1 - 2.0) < 1e-3
    assert "linear" in out  # the note about strains beyond the linear theory


def test_modes_table_with_petsc_options(tmp_path, capsys):
    args = ["modes", "--sizes", "16", "--lod", "16", "--n-modes", "4", "--no-cache",
            "--out", str(tmp_path), "-modal_eps_ncv", "12"]
    assert main(args) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.strip()[:1].isdigit()]
    freqs = [float(r[1]) for r in rows[:4]]
    assert freqs == sorted(freqs) and all(float(r[3]) < 1e-8 for r in rows[:4])
    grid = pv.read(tmp_path / "modes_16.vtu")
    assert {"mode_001", "mode_004"} <= set(grid.point_data.keys())


def test_compare_writes_errors_that_fall_with_more_modes(tmp_path, capsys):
    import json

    args = ["compare", "--sizes", "8", "--lod", "8", "--duration", "0.1", "--dt", "0.002",
            "--modes", "2", "10", "--no-cache", "--force", "0.01", "--out", str(tmp_path)]
    assert main(args) == 0
    rec = json.loads((tmp_path / "compare.json").read_text())
    err = {(r["n_modes"], r["static_correction"]): r["relative_l2_error"] for r in rec["rows"]}
    assert err[(10, True)] < err[(2, False)]
    assert rec["reference"]["halving_change"] < 1e-3
    assert (tmp_path / "compare.png").stat().st_size > 10_000


def test_compare_nonlinear_ranks_the_models_against_the_full_reference(tmp_path, capsys):
    import json

    # the paper's brick, on which reduced StVK is the reference's own polynomial (the default
    # element's path runs in the large_deformation scene's test)
    args = ["compare", "--nonlinear", "--sizes", "8", "--lod", "8", "--forces", "0.0005",
            "-0.05", "--no-cache", "--out", str(tmp_path), "--element", "q1"]
    assert main(args) == 0
    rec = json.loads((tmp_path / "nonlinear.json").read_text())
    err = {(r["amplitude_n"], r["model"]): r["rel_error"] for r in rec["rows"]}
    assert set(err) == {(f, m) for f in (0.0005, -0.05)
                        for m in ("stvk", "linear", "modal", "warped", "reduced-stvk")}
    reference = {r["amplitude_n"]: r for r in rec["rows"] if r["model"] == "stvk"}
    assert all(r["converged"] for r in reference.values())    # the reference's own Newton
    small = reference[0.0005]      # a small push changes the volume by the order of the strain
    assert 0 < abs(small["volume_change"]) < 3 * small["max_strain"]
    # small load: every model near the reference (the linear ones by the strain, ~3%)
    assert max(err[(0.0005, m)] for m in ("linear", "modal", "warped")) < 0.1
    assert err[(0.0005, "reduced-stvk")] < 1e-5
    # a pull: tension stiffens the sheet, which only the nonlinear model knows (×2.8 off)
    assert min(err[(-0.05, m)] for m in ("linear", "modal", "warped")) > 1.0
    assert err[(-0.05, "reduced-stvk")] < 0.01
    assert "nonlinear comparison at 8x" in capsys.readouterr().out
    assert not (tmp_path / "compare.json").exists()     # not the modal-vs-direct comparison
    # one full snapshot per direction, halfway (at 8x the basis already holds them: the
    # error stays as small; the benchmark measures what they do at 4x)
    assert rec["snapshot_loads_n"] == []
    assert main(args + ["--snapshots", "1", "--models", "reduced-stvk"]) == 0
    trained = json.loads((tmp_path / "nonlinear.json").read_text())
    assert trained["snapshot_loads_n"] == [0.00025, -0.025]
    pulled = [r["rel_error"] for r in trained["rows"]
              if r["model"] == "reduced-stvk" and r["amplitude_n"] == -0.05]
    assert pulled[0] <= 1.01 * err[(-0.05, "reduced-stvk")]


def test_compare_nonlinear_refusals_are_one_line(capsys):
    assert main(["compare", "--nonlinear", "--lod", "8", "--sizes", "8", "--forces", "0"]) == 2
    assert "analysis.nonlinear.forces = [0.0]" in capsys.readouterr().err
    assert main(["compare", "--nonlinear", "--lod", "8", "--sizes", "8", "--snapshots",
                 "-1"]) == 2
    assert "analysis.nonlinear.snapshots = -1" in capsys.readouterr().err
    from voxmodal.render.app import Scene

    with pytest.raises(fem.VoxmodalError, match="derivative_modes = 9: at most n_modes = 4"):
        Scene.from_dict({"analysis": {"nonlinear": {"n_modes": 4, "derivative_modes": 9}}})
    with pytest.raises(fem.VoxmodalError, match="models"):
        Scene.from_dict({"analysis": {"nonlinear": {"models": ["rigid"]}}})
    with pytest.raises(fem.VoxmodalError, match="plays only in a live view"):
        Scene.from_dict({"analysis": {"playback": {"model": "reduced-stvk"}}})
    # the muscle's default 60 N would invert the phantom's bricks: refused before the window
    assert main(["play", "--web", "--model", "reduced-stvk", "--simulate", "8", "--show", "8",
                 "--sizes", "8", "--n-modes", "6", "--port", "8765"]) == 2
    assert "give no valid static shape" in capsys.readouterr().err
    assert main(["play", "--web", "--model", "warped", "--simulate", "8", "--show", "8",
                 "--sizes", "8", "--n-modes", "6", "--port", "8765"]) == 2
    assert "warped modes at the live view's force" in capsys.readouterr().err


def test_render_and_play_write_nonblank_pictures(tmp_path, capsys):
    import imageio.v2 as imageio

    assert main(["render", "--sizes", "16", "8", "--what", "wireframe", "static", "modes",
                 "--simulate", "16", "--show", "8", "--no-cache", "--out", str(tmp_path)]) == 0
    for name in ("lods_wireframe.png", "static_forces.png", "modes.png"):
        img = imageio.imread(tmp_path / name)
        assert img.std() > 5  # not a blank frame
    assert main(["play", "--sizes", "16", "8", "--simulate", "16", "--show", "8", "--frames",
                 "6", "--n-modes", "4", "--no-cache", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "frames/s batched" in out
    frames = imageio.mimread(tmp_path / "play.gif")
    assert len(frames) == 6 and np.abs(frames[0].astype(int) - frames[-1].astype(int)).sum() > 0


def stage_status(out: str, stage: str) -> str:
    row = next(line.split() for line in out.splitlines()
               if line.split()[:1] == [stage] and len(line.split()) == 4)
    return row[1]


def test_static_solves_each_level_through_the_cached_pipeline(tmp_path, capsys):
    args = ["static", "--sizes", "16", "8", "--lods", "16", "8", "--forces", "0.01",
            "--cache-dir", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    rows = {r.split()[0]: r.split() for r in out.splitlines() if r.split()[:1] in (["16x"],
                                                                                  ["8x"])}
    assert set(rows) == {"16x", "8x"} and stage_status(out, "static") == "ran"
    assert float(rows["8x"][3]) > float(rows["16x"][3])  # the finer level is less stiff
    assert main(args) == 0
    again = capsys.readouterr().out
    assert stage_status(again, "static") == "cached"
    assert stage_status(again, "matrices") == "skipped"


def test_modes_of_a_users_volume_need_a_hold_or_free(tmp_path, capsys):
    path = tmp_path / "block.npy"
    np.save(path, np.pad(np.ones((8, 4, 4)), 1))
    base = ["modes", str(path), "--spacing", "0.002", "--sigma", "0", "--sizes", "2", "1",
            "--lod", "1", "--n-modes", "8", "--no-cache"]
    assert main(base) == 2
    err = capsys.readouterr().err
    assert "'origin'" in err and "--free" in err and len(err.strip().splitlines()) == 1
    assert main([*base, "--free"]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.strip()[:1].isdigit()
            and len(line.split()) >= 4]
    assert len(rows) == 8 and sum(r[-1] == "rigid" for r in rows) == 6  # a free body
    assert "free body" in out


def test_help_shows_the_schema_defaults(capsys):
    from voxmodal.render.app.schema import default

    try:
        main(["play", "--help"])
    except SystemExit:
        pass
    text = " ".join(capsys.readouterr().out.split())
    assert f"modes played back (default: {default('analysis.playback.n_modes')})" in text
    assert f"(default: {default('damping.beta')})" in text


FAIL_ON_RANK_0 = """
import sys
from voxmodal.fem import VoxmodalError
from voxmodal.fem.petsc import petsc_modules
import voxmodal.render.app.stages as stages
from voxmodal.render.app.cli import main

if petsc_modules()[0].COMM_WORLD.getRank() == 0:   # rank 1 goes on into the collective solve
    def boom(self):
        raise VoxmodalError("injected failure on rank 0")
    stages.Runner._static = boom
sys.exit(main(["run", sys.argv[1], "--no-cache", "--out", sys.argv[2]]))
"""


@needs_mpirun
def test_an_error_on_one_rank_ends_the_whole_job(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text("[mesh]\nsizes = [8]\nsimulate = 8\nshow = 8\n"
                     "[analysis]\nstatic = { forces = [1.0] }\nmodes = { n = 4 }\n")
    out = mpirun(2, ["-c", FAIL_ON_RANK_0, str(scene), str(tmp_path / "out")], timeout=120)
    assert out.returncode != 0
    lines = [x for x in out.stderr.splitlines() if x.startswith("voxmodal: error")]
    assert lines == ["voxmodal: error (rank 0 of 2): injected failure on rank 0"]
    assert "Traceback" not in out.stderr


def test_fix_zmin_clamps_exactly_one_node_layer(tmp_path, capsys):
    from voxmodal import modal

    bar = np.zeros((6, 6, 42))
    bar[1:5, 1:5, 1:41] = 1.0                       # 8 × 8 × 80 mm at 2 mm voxels
    np.save(tmp_path / "bar.npy", bar)
    args = ["modes", str(tmp_path / "bar.npy"), "--spacing", "0.002", "--sigma", "0",
            "--sizes", "1", "--lod", "1", "--n-modes", "4", "--fix", "zmin", "--no-cache",
            "--out", str(tmp_path / "out"), "--E", "1e6", "--rho", "1000"]
    assert main(args) == 0
    with np.load(tmp_path / "out" / "modes_1.npz") as data:
        basis = modal.ModalBasis.from_arrays(data)
    held = np.all(basis.vectors.reshape(-1, 3, 4) == 0, axis=(1, 2))
    assert held.sum() == 5 * 5                       # one layer of the 4 × 4-voxel section
    # an independent computation: the same clamp by fem.select_nodes
    mesh = fem.VoxelMesh.from_mask(bar.astype(bool), spacing=0.002)
    K, M = fem.assemble(mesh, fem.Material(E=1e6, nu=0.45, rho=1000.0))
    layer = fem.select_nodes(mesh, plane_axis=2, at=mesh.nodes[:, 2].min())
    ref = modal.eigenmodes(K, M, 4, fixed_dofs=fem.BoundaryConditions.empty(mesh).fix(layer)
                           .fixed_dofs)
    np.testing.assert_allclose(basis.omega, ref.omega, rtol=1e-9)
    # Euler–Bernoulli clamped–free: f1 = 1.875² / (2π L²) · sqrt(E I / (ρ A)); the clamp's
    # held cross-section (no Poisson contraction there) makes it slightly above, never below
    L, a = 0.08, 0.008
    f1 = 1.875**2 / (2 * np.pi * L**2) * np.sqrt(1e6 * a**4 / 12 / (1000.0 * a**2))
    assert 1.0 < basis.freq_hz[0] / f1 < 1.15


def test_bad_boundary_specs_are_named(capsys):
    for spec, message in (("top:3", "expected xmin…zmax"), ("box:1,2,3mm", "expected 6 number"),
                          ("zmin:deep", "expected 1 number"),
                          ("box:0,0,0,10,10,10", "need a unit (m, cm, mm, um), e.g. box:0,0"),
                          ("zmin:10", "not taken as metres"),
                          ("box:-1,-1,-1,1,1,1m", "'lo': [-1.0, -1.0, -1.0], 'hi': [1.0, 1.0, "
                                                  "1.0]} holds every node of the 16x level"),
                          ("wmin", "boundary region 'wmin' is not defined")):
        assert main(["modes", "--sizes", "16", "--lod", "16", "--fix", spec]) == 2
        err = capsys.readouterr().err
        assert (spec in err or spec.startswith("box:-1")) and message in err
        assert len(err.splitlines()) == 1


def test_the_log_says_what_is_held_and_loaded_and_no_force_is_lost(tmp_path, capsys):
    args = ["static", "--sizes", "8", "--lods", "8", "--forces", "0.01", "--no-cache"]
    assert main(args) == 0
    line = [t for t in capsys.readouterr().out.splitlines() if "] static" in t][0]
    held, loaded = (int(re.search(rf"(\d+) {w}", line).group(1)) for w in ("nodes held",
                                                                             "loaded"))
    assert held > 0 and loaded > 0 and "the load along (" in line and "left out" not in line
    # a load region that overlaps the held one: the held nodes are left out, the force is not
    assert main(args + ["--load", "origin", "--load", "insertion"]) == 0
    line = [t for t in capsys.readouterr().out.splitlines() if "] static" in t][0]
    assert f"{loaded} loaded ({held} more are held: left out)" in line
    import json

    assert main(args + ["--load", "origin", "--load", "insertion", "--out",
                        str(tmp_path)]) == 0         # and the summary records it
    support = json.loads((tmp_path / "summary.json").read_text())["static"]["8"]["support"]
    assert (support["held_nodes"], support["loaded_nodes"], support["loaded_but_held"]) == (
        held, loaded, held) and abs(np.linalg.norm(support["direction"]) - 1) < 1e-12
    mesh = fem.VoxelMesh.from_mask(np.ones((3, 1, 1), bool), 0.01)
    ends = [fem.select_nodes(mesh, plane_axis=0, at=x) for x in (0.0, 0.03)]
    bc = fem.attachment_conditions(mesh, ends[0], np.concatenate(ends), 2.0, (1.0, 0, 0))
    assert bc.forces[:, 0].sum() == pytest.approx(2.0) and not bc.forces[ends[0]].any()


def test_demo_levels_are_scene_keys_validated_like_the_file(capsys, tmp_path):
    assert main(["demo", "--simulate", "16", "--show", "3", "--out", str(tmp_path)]) == 2
    assert "mesh.show = 3: must be a power of two" in capsys.readouterr().err
    assert main(["demo", "--simulate", "32", "--out", str(tmp_path)]) == 2
    assert "mesh.simulate = 32" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())                  # refused before any work


@pytest.mark.parametrize("sig, status, word", [
    (signal.SIGINT, 130, "interrupted"),
    pytest.param(signal.SIGTERM, 143, "terminated", marks=pytest.mark.slow)])   # ~8 s each
def test_a_signal_ends_a_run_with_one_line_and_no_temporary(tmp_path, sig, status, word):
    """Signalled during the direct reference (after the modes are written): one line, its exit
    status, no traceback, no temporary file anywhere under the output folder."""
    voxmodal = Path(sys.executable).with_name("voxmodal")
    proc = subprocess.Popen([str(voxmodal), "compare", "--sizes", "2", "--lod", "2", "--no-cache",
                             "--out", str(tmp_path / "out")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            # unbuffered: the stage line arrives when printed, not at exit
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    for line in proc.stdout:            # the stage log: signal once the modes are done
        if "] modes" in line:
            break
    time.sleep(0.5)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert err.strip().splitlines()[-1].startswith(f"voxmodal: {word}")
    assert "Traceback" not in err
    assert not [p for p in tmp_path.rglob("*") if TAG in p.name]


def test_the_element_flag_is_a_scene_key_validated_before_work(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:      # argparse's choices, as every listed flag
        main(["static", "--sizes", "16", "--lods", "16", "--element", "q2", "--no-cache"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert stop.value.code == 2 and "--element: invalid choice: 'q2'" in err and "q1-bbar" in err
    assert main(["compare", "--nonlinear", "--lod", "8", "--sizes", "8",
                 "--element", "q1-bbar"]) == 2
    assert "'q1-bbar' has no nonlinear counterpart" in capsys.readouterr().err
    deflection = {}
    for element in ("q1", "q1-incompatible"):
        assert main(["static", "--sizes", "16", "8", "--lods", "8", "--forces", "0.01",
                     "--element", element, "--no-cache"]) == 0
        row = [line.split() for line in capsys.readouterr().out.splitlines()
               if line.strip().startswith("8x")][0]
        deflection[element] = float(row[3])
    assert deflection["q1-incompatible"] > 1.1 * deflection["q1"]   # unlocked: softer


def test_every_command_that_loads_takes_a_direction(tmp_path, capsys):
    from voxmodal.render.app.cli import build_parser, scene_of

    def scene(argv):
        args = build_parser().parse_args(argv)
        args.petsc = {}
        return scene_of(args).spec

    for argv in (["static"], ["compare"], ["render"], ["play"]):
        assert scene([*argv, "--direction", "0", "0", "1"])["load"]["direction"] == [0, 0, 1]
    assert scene(["play"])["load"]["direction"] == "line_of_action"
    # the direction reaches the solve: along +z, the load's resultant is +z
    assert main(["static", "--sizes", "8", "--lods", "8", "--forces", "0.01", "--direction",
                 "0", "0", "1", "--no-cache"]) == 0
    assert "the load along (+0.00, +0.00, +1.00)" in capsys.readouterr().out


def test_a_fibre_file_reaches_the_meshes_and_a_bad_one_is_one_line(tmp_path, capsys):
    """``--fibres``: a uniform field's direction is every brick's in the written VTU (no
    potential: a measured field has none); a field of the wrong shape is refused in one line,
    rc 2, before any file is written."""
    shape = fem.anconeus_phantom().shape
    d = np.array([2.0, -1.0, 2.0]) / 3.0
    np.save(tmp_path / "f.npy", np.broadcast_to(7.0 * d, (*shape, 3)))
    assert main(["mesh", "--sizes", "16", "--fibres", str(tmp_path / "f.npy"),
                 "--out", str(tmp_path / "out")]) == 0
    grid = pv.read(str(tmp_path / "out" / "mesh_16.vtu"))
    assert "fibre_potential" not in grid.point_data
    assert np.abs(grid.cell_data["fibre_direction"] - d).max() < 1e-12
    assert main(["render", "--what", "fibres", "--sizes", "16", "--simulate", "16", "--show",
                 "16", "--fibres", str(tmp_path / "f.npy"), "--out", str(tmp_path / "pic")]) == 0
    import imageio.v2 as imageio

    image = imageio.imread(tmp_path / "pic" / "fibres.png")[..., :3].astype(int)
    image = image[:int(0.8 * len(image))]                     # above the colour bar
    purple = image[..., 2] - image[..., 1] > 25                # viridis at 0°
    greenish = image[..., 1] - image[..., 2] > 25              # viridis beyond ~50°
    assert purple.sum() > 100 and greenish.sum() == 0         # all along the main fibre
    np.save(tmp_path / "g.npy", np.ones((*shape[:2], 3, 3)))
    assert main(["mesh", "--sizes", "16", "--fibres", str(tmp_path / "g.npy"),
                 "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "g.npy: a fibre field of shape" in err[0]
    assert not list((tmp_path / "bad").glob("*.vtu"))
