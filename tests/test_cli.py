import re

import pyvista as pv

from render.cli import main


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


def test_mesh_bad_file_is_one_clear_error(tmp_path, capsys):
    bad = tmp_path / "x.raw"
    bad.write_bytes(b"\0" * 10)
    assert main(["mesh", str(bad), "--shape", "2", "2", "2", "--dtype", "uint16"]) == 2
    err = capsys.readouterr().err
    assert "x.raw" in err and "10 bytes" in err and "Traceback" not in err
