"""The scene's live views: ``analysis.playback.live = "window"`` (pyvista), ``"web"`` (a page on
localhost that the browser draws with WebGL2, :mod:`render.client`) or ``"web-server"`` (a page
the server renders with VTK, trame: for browsers without WebGL2). All play the same
:class:`render.live.LiveSession`, built here from
the scene: the modes of ``mesh.simulate``, the surfaces of every level from ``mesh.show`` up
to the simulated one (the coarser ones are the fallbacks of a missed frame budget), the
``[load]``'s muscle and joint-angle range, the ``[damping]``."""

from __future__ import annotations

import importlib.util
import socket
from dataclasses import replace

import numpy as np

from voxmodal import fem, modal
from voxmodal.render.live import LiveModel, LiveSession, force_range

from .schema import setting

#: the live active muscle's external slider reaches this fraction of the muscle's own maximal
#: force (σ_max × mean cross-section): on the phantom 0.8 N against its 40 N
ACTIVE_EXTERNAL_FRACTION = 0.02


def check_live(playback: dict) -> None:
    """Refuse, before any work, a live view this machine cannot open or a model its sliders
    cannot drive."""
    from voxmodal.render.backend import has_display

    if playback["model"] == "active" and playback["drive"] == "tissue":
        raise fem.VoxmodalError("analysis.playback.model = 'active' is driven by the muscle's "
                                "own activation: drive = 'tissue' has none (use 'muscle' or "
                                "'auto')")
    if playback["live"] == "window" and not has_display():
        raise fem.VoxmodalError("analysis.playback.live = 'window' needs a display; without "
                                "one, use 'web' (a page on localhost) or a movie ('off')")
    if playback["live"] in ("web", "web-server"):
        need = "aiohttp" if playback["live"] == "web" else "trame"
        if importlib.util.find_spec(need) is None:
            raise fem.VoxmodalError(f"analysis.playback.live = '{playback['live']}' needs "
                                    f"{need}: pip install 'voxmodal[live]'")
        with socket.socket() as probe:
            try:
                probe.bind(("127.0.0.1", playback["port"]))
            except OSError as exc:
                raise fem.VoxmodalError(f"analysis.playback.port = {playback['port']}: not "
                                        f"free on localhost ({exc.strerror})") from None


def live_session(runner) -> LiveSession:
    """The live state of the runner's scene (modes computed or cached first)."""
    spec, p = runner.spec, runner.spec["analysis"]["playback"]
    m, d, load = spec["mesh"], spec["damping"], spec["load"]
    h = runner.get("hierarchy")
    shown = [s for s in h.sizes if m["show"] <= s <= m["simulate"]]
    basis = runner.get("modes").truncated(p["n_modes"])
    muscle = modal.SternMuscle(**load["muscle"])
    nonlinear, max_external = None, None
    if p["model"] == "reduced-stvk":
        from voxmodal.modal.nonlinear import ReducedModels, snapshot_loads

        size, nl = m["simulate"], setting(spec, "nonlinear")
        # snapshots train on the range the sliders play
        loads = snapshot_loads(force_range(muscle), nl["snapshots"])
        nonlinear = ReducedModels.build(h[size], runner.material(size), runner.unit_load(size),
                                        basis, nl["derivative_modes"], loads).stvk
    if p["model"] == "active":
        nonlinear, max_external = active_model(runner, basis)
    model = LiveModel(h, m["simulate"], shown, basis,
                      runner.unit_load(m["simulate"]).forces.ravel(), d["alpha"], d["beta"],
                      muscle, max_external, scale=spec["output"]["scale"],
                      angle_range_deg=sorted((load["angle_from_deg"], load["angle_to_deg"])),
                      nonlinear=nonlinear, warped=p["model"] == "warped",
                      tissue=live_drive(spec) == "tissue", tissue_strain=load["strain"])
    return LiveSession(model, budget_s=p["budget_ms"] / 1000)   # the joint at rest angle


def live_drive(spec: dict) -> str:
    """What the live sliders drive: ``analysis.playback.drive``, with ``"auto"`` resolved —
    ``"muscle"`` for the bundled muscle phantom, a Stern load or the active model (a scene
    with ``[analysis.active]``), ``"tissue"`` (one force along the load) otherwise.

    >>> from voxmodal.render.app.schema import validate
    >>> live_drive(validate({"volume": {"source": "inclusion"}})), live_drive(validate({}))
    ('tissue', 'muscle')
    """
    playback = setting(spec, "playback")
    if playback["drive"] != "auto":
        return playback["drive"]
    muscle = (spec["volume"]["source"] == "anconeus" or spec["load"]["type"] == "stern"
              or playback["model"] == "active"
              or spec["analysis"].get("active") is not None)
    return "muscle" if muscle else "tissue"


def active_model(runner, basis: modal.ModalBasis):
    """(the reduced active muscle of the simulated level, the external slider's range in N).

    Trained (:func:`modal.nonlinear.train_active`) on the full reference's activation sweep of
    the scene's ``active`` stage — computed once, then read from the cache — with its fibres
    (the harmonic potential from the held to the loaded nodes), Blemker's fibre law on the
    scene's material and ``analysis.active.element``'s brick. The external range is
    :data:`ACTIVE_EXTERNAL_FRACTION` of the muscle's own maximal force, σ_max times its mean
    cross-section (volume over the distance between its attachments): a pull the contracting
    muscle can answer, not the Stern muscle's 60 N applied from outside."""
    from voxmodal.modal.nonlinear import train_active

    from .studies import active_material, active_muscle, sweep_result

    size = runner.spec["mesh"]["simulate"]
    mesh, bc = runner.get("hierarchy")[size], runner.unit_load(size)
    value = runner.get("active")
    muscle = active_muscle(runner, size)
    # the fixed nodes hold the origin; the activation loads the muscle (no external load)
    reduced = train_active(mesh, active_material(runner, size), replace(bc, forces=0 * bc.forces),
                           muscle, basis.vectors, basis.omega,
                           activations=value["training_activations"],
                           reference=sweep_result(value))
    held, loaded = bc.fixed.any(axis=1), np.abs(bc.forces).sum(axis=1) > 0
    length = float(np.linalg.norm(mesh.nodes[held].mean(axis=0) -
                                  mesh.nodes[loaded].mean(axis=0)))
    volume = runner.get("segmentation").tissue_volume
    return reduced, ACTIVE_EXTERNAL_FRACTION * muscle.sigma_max * volume / max(length, 1e-9)


def run_live(runner) -> tuple[dict, str, str]:
    """Open the scene's live view and play until it is closed (the stage's value, status,
    detail)."""
    p = runner.spec["analysis"]["playback"]
    session = live_session(runner)
    if p["live"] == "window":  # pragma: no cover - blocks; tests drive LiveWindow themselves
        from voxmodal.render.window import LiveWindow

        LiveWindow(session, runner.get("segmentation").density,
                   view=runner.spec["output"]["view"], off_screen=False).show()
        return {}, "ran", "live window closed"
    view = runner.spec["output"]["view"]
    if p["live"] == "web":
        from voxmodal.render.client import serve_client

        serve_client(session, port=p["port"], view=view,
                     density=runner.get("segmentation").density, echo=runner.echo)
    else:
        from voxmodal.render.web import serve

        serve(session, port=p["port"], view=view, echo=runner.echo)
    return {}, "ran", "live page served until stopped"
