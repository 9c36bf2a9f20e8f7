"""render.app.joint_study: the active study's joint in a scene — each turned equilibrium
reached again along another path, the moments' signs, the refusals one line each."""

import numpy as np
import pytest

from voxmodal import fem, modal
from voxmodal.fem.fibres import harmonic_fibres
from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear
from voxmodal.fem.joint import elbow_joint
from voxmodal.fem.muscle import ActiveMuscle
from voxmodal.render.app.scene import Scene


def joint_scene(out, muscle=None, **active) -> dict:
    return {"mesh": {"sizes": [16], "simulate": 16, "show": 16},
            "load": {"muscle": muscle or {}},
            "analysis": {"active": {"activations": [0.5, 1.0], "reduced": False,
                                    "joint_angles_deg": [70, 110], **active}},
            "output": {"dir": str(out), "pictures": []}}


@pytest.fixture(scope="module")
def turned(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("joint")
    lines = []
    res = Scene.from_dict(joint_scene(tmp / "out")).run(cache_dir=None, echo=lines.append)
    return res, lines


def test_a_turned_equilibrium_is_the_same_along_another_path(turned):
    """The study turns the joint at full activation from the isometric equilibrium; here the
    activation and the turn rise together from rest, and the moment comes out the same."""
    res, lines = turned
    h = res.hierarchy
    mesh = h[16]
    origin, insertion = h.region_nodes("origin", 16), h.region_nodes("insertion", 16)
    muscle = ActiveMuscle(harmonic_fibres(mesh, origin, insertion).directions, activation=1.0)
    material = fem.Material(element="q1")                     # the scene's active brick
    stern = modal.SternMuscle()
    joint = elbow_joint(mesh, origin, insertion, stern.B, stern.C)
    bc = fem.BoundaryConditions.empty(mesh).fix(origin).fix(joint.nodes)
    delta = np.radians(110) - joint.rest_angle
    u = solve_nonlinear(mesh, material, bc, model=muscle, steps=4,
                        prescribed=joint.prescribed(mesh, bc, delta)).displacement
    moment = joint.moment(mesh, u, internal_force(mesh, material, u, muscle))
    rows = {(r["case"], r["angle_deg"]): r for r in res.active["joint"]["rows"]}
    assert rows["joint", 110.0]["moment"] == pytest.approx(moment, rel=1e-6)
    assert res.active["joint"]["rest_angle_deg"] == pytest.approx(np.degrees(joint.rest_angle))
    assert any("\nthe joint: the insertion turning" in line for line in lines)


def test_the_activated_muscle_pulls_the_joint_closed_and_shortens_as_it_closes(turned):
    res, _ = turned
    rows = res.active["joint"]["rows"]
    iso = {r["activation"]: r for r in rows if r["case"] == "isometric"}
    assert sorted(iso) == [0.5, 1.0]
    assert iso[1.0]["moment"] < iso[0.5]["moment"] < 0          # more activation, more pull
    joint = {r["angle_deg"]: r for r in rows if r["case"] == "joint"}
    assert sorted(joint) == [70.0, 110.0] and all(r["converged"] for r in joint.values())
    assert 70 < res.active["joint"]["rest_angle_deg"] < 110    # 89.8° at 16x: both sides
    assert joint[70.0]["shortening"] > 0 > joint[110.0]["shortening"]
    assert all(r["moment"] < 0 and r["stern_moment"] < 0 for r in joint.values())


@pytest.mark.parametrize("active, muscle, message", [
    ({"joint_angles_deg": [200]}, None,
     r"analysis.active.joint_angles_deg\[0\] = 200.*in \(0, 180\) degrees"),
    ({}, {"B": 0.001}, r"analysis.active.joint_angles_deg \(load.muscle B, C\): joint: "
                       r"distances 1 mm .* make no triangle"),
])
def test_bad_joints_are_refused_by_key(tmp_path, active, muscle, message):
    with pytest.raises(fem.VoxmodalError, match=message):
        Scene.from_dict(joint_scene(tmp_path / "out", muscle, **active)).run(cache_dir=None)


def test_a_turn_the_reference_cannot_follow_is_a_row_saying_where(tmp_path, monkeypatch):
    import voxmodal.fem.joint as joint_module

    real = joint_module.turn_joint

    def stops_closing(mesh, material, bc, muscle, joint, activation, angles_deg, start):
        if angles_deg and angles_deg[0] < np.degrees(joint.rest_angle):
            raise joint_module.JointStopped("the joint stops at 80.0°", 80.0)
        return real(mesh, material, bc, muscle, joint, activation, angles_deg, start)

    monkeypatch.setattr(joint_module, "turn_joint", stops_closing)
    lines = []
    res = Scene.from_dict(joint_scene(tmp_path / "out")).run(cache_dir=None, echo=lines.append)
    rows = res.active["joint"]["rows"]
    stopped = [r for r in rows if not r["converged"]]
    assert [(r["angle_deg"], r["stopped_at_deg"]) for r in stopped] == [(70.0, 80.0)]
    assert [r["angle_deg"] for r in rows if r["case"] == "joint" and r["converged"]] == [110.0]
    assert any("stopped at 80.0" in line for line in lines)
