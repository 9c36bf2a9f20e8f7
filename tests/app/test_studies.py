"""render.app.studies: the active muscle's sweep in a scene — each stored equilibrium checked
against the active muscle's own equations, the models ranked, the stage cached, the refusals
one line each."""

import json

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.fibres import harmonic_fibres
from voxmodal.fem.hyperelastic import internal_force
from voxmodal.fem.muscle import ActiveMuscle
from voxmodal.render.app.scene import Scene


def active_scene(out, **active) -> dict:
    return {"mesh": {"sizes": [8], "simulate": 8, "show": 8},
            "analysis": {"active": {"activations": [0.25, 1.0], "n_modes": 12, **active}},
            "output": {"dir": str(out), "pictures": ["active"]}}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("active")
    lines = []
    res = Scene.from_dict(active_scene(tmp / "out")).run(cache_dir=tmp / "cache",
                                                         echo=lines.append)
    return tmp, res, lines


def test_each_stored_shape_is_an_equilibrium_of_the_active_muscle(swept):
    """The full reference's fields, put back into the material law at their activation: the
    internal force vanishes on the free DOFs (to 1e-8 of the activation's force at rest)."""
    _, res, _ = swept
    h = res.hierarchy
    mesh = h[8]
    origin, insertion = h.region_nodes("origin", 8), h.region_nodes("insertion", 8)
    muscle = ActiveMuscle(harmonic_fibres(mesh, origin, insertion).directions)
    material = fem.Material(element="q1")                    # the scene's, on the active brick
    free = np.setdiff1d(np.arange(mesh.n_nodes), origin)
    value = res.active
    acts = sorted({r["activation"] for r in value["rows"]})
    assert acts == [0.25, 1.0] and value["full"].shape == (2, mesh.n_nodes, 3)
    for a, u in zip(acts, value["full"]):
        at_rest = np.linalg.norm(internal_force(mesh, material, 0 * u,
                                                muscle.with_activation(a)))
        f = internal_force(mesh, material, u, muscle.with_activation(a))
        assert np.linalg.norm(f[free]) < 1e-8 * at_rest
        assert np.abs(u).max() > 1e-3                          # millimetres: it contracts


def test_the_reduced_model_follows_and_the_linear_one_does_not(swept):
    """The issue's 5% for the reduced active muscle at every activation; the old way (the
    activation's rest force on the linear model) is off by more than its own size at a = 1;
    the full muscle shortens more with more activation."""
    tmp, res, lines = swept
    rows = {(r["activation"], r["model"]): r for r in res.active["rows"]}
    for a in (0.25, 1.0):
        assert rows[a, "reduced-active"]["rel_error"] < 0.05
    assert rows[1.0, "linear"]["rel_error"] > 1.0
    assert 0 < rows[0.25, "full"]["shortening"] < rows[1.0, "full"]["shortening"]
    assert rows[0.25, "reduced-active"]["trained"] and not rows[0.25, "linear"]["trained"]
    written = json.loads((tmp / "out" / "active.json").read_text())
    assert written["rows"] == res.active["rows"] and "full" not in written
    arrays = np.load(tmp / "out" / "results.npz")
    assert np.array_equal(arrays["active_displacement_m"], res.active["full"])
    assert any(line.startswith("active muscle at 8x") for line in lines)
    assert (tmp / "out" / "active.png").stat().st_size > 0


def test_a_rerun_reads_the_sweep_from_the_cache(swept):
    tmp, res, _ = swept
    again = Scene.from_dict(active_scene(tmp / "out")).run(cache_dir=tmp / "cache",
                                                           echo=lambda *_: None)
    assert again.status("active") == "cached"
    assert again.active["rows"] == res.active["rows"]
    assert np.array_equal(again.active["full"], res.active["full"])


@pytest.mark.parametrize("active, message", [
    ({"activations": []}, r"analysis.active.activations = \[\]"),
    ({"activations": [0.0, 0.5]}, r"analysis.active.activations\[0\] = 0.0"),
    ({"activations": [1.5]}, r"analysis.active.activations\[0\] = 1.5"),
    ({"element": "q1-bbar"}, "analysis.active.element = 'q1-bbar'"),
])
def test_bad_active_tables_are_refused_by_key(tmp_path, active, message):
    with pytest.raises(fem.VoxmodalError, match=message):
        Scene.from_dict(active_scene(tmp_path, **active))


def test_an_activation_the_reference_cannot_reach_is_named(tmp_path, monkeypatch):
    """The reference's own stop (its message names the activation it reached) reaches the
    user under the scene's key, and nothing is written."""
    import voxmodal.fem.hyperelastic as hyperelastic

    def stops(*args, **kwargs):
        raise fem.VoxmodalError("Newton did not converge beyond activation 0.929")

    monkeypatch.setattr(hyperelastic, "solve_nonlinear", stops)
    with pytest.raises(fem.VoxmodalError, match=r"analysis.active.activations = \[0.25, 1.0\]"
                                                r": Newton did not converge beyond activation"):
        Scene.from_dict(active_scene(tmp_path / "out")).run(cache_dir=None,
                                                            echo=lambda *_: None)
    assert not (tmp_path / "out" / "summary.json").exists()


def own_volume_scene(tmp_path, **active) -> dict:
    """benchmarks/own_volume.py's labelled forearm (muscle 50 kPa, tendon 5 MPa) at 4x."""
    import importlib.util
    from pathlib import Path

    script = Path(__file__).parents[2] / "benchmarks" / "own_volume.py"
    spec = importlib.util.spec_from_file_location("own_volume", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    volume, _ = module.write(tmp_path / "own")
    return {"volume": {"source": str(volume)},
            "tissues": {"muscle": {"labels": [1], "E": 50e3},
                        "tendon": {"labels": [2], "E": 5e6, "nu": 0.45, "rho": 1120.0}},
            "regions": {"proximal": {"type": "extreme", "axis": "z", "side": "min",
                                     "depth": 2e-3},
                        "distal": {"type": "extreme", "axis": "z", "side": "max",
                                   "depth": 2e-3}},
            "boundary": {"fixed": ["proximal"], "loaded": ["distal"]},
            "mesh": {"sizes": [4], "simulate": 4, "show": 4},
            "analysis": {"active": {"activations": [0.5], "reduced": False, **active}},
            "output": {"dir": ""}}


@pytest.mark.slow   # ~5 s: two sweeps of a label map
def test_only_the_named_tissues_contract(tmp_path):
    """``analysis.active.tissues = ["muscle"]``: the tendon bricks (told apart here by their
    own Young's modulus) carry no fibre, every muscle brick does; the sweep then shortens the
    body less than when the tendons contract too."""
    from voxmodal.fem.cache import ArrayCache
    from voxmodal.render.app.stages import Runner
    from voxmodal.render.app.studies import active_muscle

    def runner(**active):
        return Runner(Scene.from_dict(own_volume_scene(tmp_path, **active)), ArrayCache(None),
                      "", lambda *_: None)

    only = runner(tissues=["muscle"])
    tendon = np.asarray(only.material(4).E) == 5e6
    fibres = active_muscle(only, 4).fibres
    assert 0 < tendon.sum() < len(tendon)
    assert np.all(fibres[tendon] == 0.0)
    assert np.allclose(np.linalg.norm(fibres[~tendon], axis=1), 1.0)
    every = runner()
    assert np.allclose(np.linalg.norm(active_muscle(every, 4).fibres, axis=1), 1.0)

    def shortening(r):
        return next(row["shortening"] for row in r.get("active")["rows"]
                    if row["model"] == "full")

    assert 0 < shortening(only) < shortening(every)


def test_active_tissues_must_be_the_scenes(tmp_path):
    with pytest.raises(fem.VoxmodalError, match=r"analysis.active.tissues: 'bone' is no "
                                                r"tissue \(the scene's: \['muscle', 'tendon'\]\)"):
        Scene.from_dict(own_volume_scene(tmp_path, tissues=["bone"]))
    with pytest.raises(fem.VoxmodalError, match=r"'muscle' is no tissue \(the volume is no "
                                                r"label map\)"):
        Scene.from_dict(active_scene(tmp_path, tissues=["muscle"]))


def harmonic_field(runner, size: int) -> np.ndarray:
    """The harmonic fibres of level ``size`` as a voxel field: each brick's direction on
    every voxel of its block, the nearest brick's on body voxels outside the level (flipped
    on every other voxel layer: fibres are axial)."""
    from scipy.spatial import cKDTree

    seg, mesh = runner.get("segmentation"), runner.get("hierarchy")[size]
    voxels = np.argwhere(seg.mask)
    _, brick = cKDTree((mesh.voxel_index + 0.5) * size).query(voxels + 0.5, p=np.inf)
    field = np.zeros((*seg.mask.shape, 3))
    field[tuple(voxels.T)] = runner.fibres(size).directions[brick]
    field[::2] *= -1.0
    return field


@pytest.mark.slow   # ~10 s: two sweeps at 8x
def test_a_fibre_file_of_the_harmonic_field_contracts_alike(tmp_path):
    """``volume.fibres`` holding the 8x level's own harmonic fibres (written flipped in half
    its voxels, as a NIfTI on the volume's world grid): the bricks get those fibres back, and
    the sweep's equilibrium is the harmonic one's; the file's bytes key the active stage and
    nothing else."""
    import nibabel

    from voxmodal.fem.cache import ArrayCache
    from voxmodal.render.app.stages import Runner

    def scene(**volume):
        s = active_scene("", activations=[0.5], reduced=False)
        return Scene.from_dict({**s, "volume": volume, "output": {"dir": ""}})

    def runner(s):
        return Runner(s, ArrayCache(None), "", lambda *_: None)

    plain = runner(scene())
    seg = plain.get("segmentation")
    affine = fem.Volume(seg.mask, seg.spacing, seg.origin, direction=seg.direction).affine
    affine[:3] *= 1e3                                               # mm in the file
    img = nibabel.Nifti1Image(harmonic_field(plain, 8)[:, :, :, None, :], affine)
    img.header.set_xyzt_units("mm")
    nibabel.save(img, str(tmp_path / "fibres.nii.gz"))
    filed = runner(scene(fibres=str(tmp_path / "fibres.nii.gz")))
    dots = np.einsum("ei,ei->e", filed.fibres(8).directions, plain.fibres(8).directions)
    assert np.abs(np.abs(dots) - 1.0).max() < 1e-12
    full = [next(r for r in x.get("active")["rows"] if r["model"] == "full")
            for x in (plain, filed)]
    assert full[1]["shortening"] == pytest.approx(full[0]["shortening"], rel=1e-9)
    assert full[1]["volume_change"] == pytest.approx(full[0]["volume_change"], rel=1e-9)
    keys = [scene(fibres=str(tmp_path / "fibres.nii.gz")).keys()]
    nibabel.save(nibabel.Nifti1Image(-img.get_fdata(), affine), str(tmp_path / "fibres.nii.gz"))
    keys.append(scene(fibres=str(tmp_path / "fibres.nii.gz")).keys())
    assert keys[0]["active"] != keys[1]["active"]
    assert keys[0]["modes"] == keys[1]["modes"] == scene().keys()["modes"]


def test_a_tissues_own_fibre_file_covers_its_voxels_only(tmp_path):
    """``tissues.muscle.fibres`` on a label map: the muscle's bricks take its direction, the
    tendon's keep none; a contracting tissue with no fibre file is refused by name, and so
    is a muscle voxel the file leaves without a direction."""
    from voxmodal.fem.cache import ArrayCache
    from voxmodal.render.app.stages import Runner
    from voxmodal.render.app.studies import active_muscle

    spec = own_volume_scene(tmp_path)
    shape = fem.read_volume(spec["volume"]["source"]).shape
    d = np.array([0.0, 0.6, 0.8])
    np.save(tmp_path / "muscle.npy", np.broadcast_to(d, (*shape, 3)))
    spec["tissues"]["muscle"]["fibres"] = str(tmp_path / "muscle.npy")

    def runner(**active):
        spec["analysis"]["active"].update(active)
        return Runner(Scene.from_dict(spec), ArrayCache(None), "", lambda *_: None)

    fibres = active_muscle(runner(tissues=["muscle"]), 4).fibres
    tendon = np.asarray(runner().material(4).E) == 5e6
    assert 0 < tendon.sum() < len(tendon)
    assert np.abs(fibres[~tendon] - d).max() < 1e-12 and np.all(fibres[tendon] == 0.0)
    with pytest.raises(fem.VoxmodalError, match=r"analysis.active.tissues: \['tendon'\] "
                                                r"contract but have no fibres: give "
                                                r"tissues.tendon.fibres or volume.fibres"):
        active_muscle(runner(tissues=["muscle", "tendon"]), 4)
    holes = np.broadcast_to(d, (*shape, 3)).copy()
    holes[:] = 0.0
    np.save(tmp_path / "muscle.npy", holes)
    with pytest.raises(fem.VoxmodalError, match=r"muscle.npy: \d+ voxel\(s\) inside tissue "
                                                r"'muscle' have a zero or NaN fibre vector"):
        runner(tissues=["muscle"]).run()
