"""fem.kernels: compiled kernels are cached in a per-user folder, not next to the sources."""

import json
import os
import subprocess
import sys

CHILD = """
import json, numba, numpy as np, scipy.sparse as sp
from voxmodal.fem.sparse import submatrix
A = sp.random(30, 30, density=0.2, random_state=0, format="csr") + sp.eye(30)
keep = np.arange(0, 30, 2)
same = abs(submatrix(A, keep) - A[keep][:, keep]).max() == 0
@numba.njit(cache=True)
def theirs(x):
    return x + 1
theirs(1)
print(json.dumps({"same": bool(same), "config_after": numba.config.CACHE_DIR,
                  "theirs": theirs._cache._impl.locator.get_cache_path()}))
"""


def run_child(tmp_path, **env) -> dict:
    (tmp_path / "child.py").write_text(CHILD)    # numba caches only functions from files
    environment = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    out = subprocess.run([sys.executable, "child.py"], capture_output=True, text=True,
                         env={**environment, **env}, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_kernels_cache_in_the_user_folder_and_leave_others_alone(tmp_path):
    got = run_child(tmp_path, XDG_CACHE_HOME=str(tmp_path / "cache"))
    assert got["same"]
    folder = tmp_path / "cache" / "voxmodal" / "numba"
    cached = {p.name.split("-")[0] for p in folder.rglob("*.nbi")}
    assert {"sparse._count", "sparse._fill"} <= cached         # submatrix's two kernels
    # another package's cache=True function is not moved: numba's own choice, the setting back
    assert not got["config_after"]
    assert not got["theirs"].startswith(str(folder))


def test_numba_cache_dir_wins_when_set(tmp_path):
    got = run_child(tmp_path, NUMBA_CACHE_DIR=str(tmp_path / "mine"),
                    XDG_CACHE_HOME=str(tmp_path / "cache"))
    assert got["same"] and got["config_after"] == str(tmp_path / "mine")
    assert any((tmp_path / "mine").rglob("sparse._fill-*.nbi"))
    assert got["theirs"].startswith(str(tmp_path / "mine"))   # numba's own rule: all there
    assert not (tmp_path / "cache").exists()
