"""render.app — the application: scene schema, the lazy cached pipeline, reports, the CLI.

It drives :mod:`fem`, :mod:`modal` and the drawing modules of :mod:`render`; nothing below it
imports it. A scene is one study (``scenes/*.toml`` are examples); the ``voxmodal`` command
line turns its flags into a scene and runs the same pipeline.

>>> from voxmodal.render.app import Scene
>>> scene = Scene.from_dict({"mesh": {"sizes": [16], "simulate": 16, "show": 16},
...                          "analysis": {"static": {"forces": [0.01, 0.02]}},
...                          "output": {"dir": ""}})
>>> res = scene.run(cache_dir=None, echo=lambda *_: None)
>>> u = res.static[16]["displacement"]
>>> bool(abs(abs(u[1]).max() / abs(u[0]).max() - 2) < 1e-9)    # linear in the force
True
>>> res.status("modes")
'skipped'
"""

from .results import Results, StageRecord
from .scene import Scene
from .schema import DEFAULT_N_MODES, DEFAULT_SCENE, SCHEMA, default, load_scene, validate

__all__ = ["DEFAULT_N_MODES", "DEFAULT_SCENE", "SCHEMA", "Results", "Scene", "StageRecord",
           "default", "load_scene", "validate"]
