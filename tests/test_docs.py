"""The docs' numbers come from the results files: every quoted number and table resolves
against its JSON, every results JSON says where it came from, and the constants the prose
names are the code's."""

import json
import math
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))
import quoted  # noqa: E402

PAGES = sorted((ROOT / "docs").glob("*.md"))
ROLE = re.compile(r"\{result\}`([^`]+)`")
TABLE = re.compile(r"```\{results-table\} (\S+)\n((?::\w+:.*\n)*)```")
PROVENANCE = {"commit", "uncommitted_changes", "date", "host", "cpu", "cores", "cores_usable",
              "memory_gb", "threads", "versions", "command"}


def quotes() -> list[tuple[str, str]]:
    return [(page.name, m.group(1)) for page in PAGES for m in ROLE.finditer(page.read_text())]


def tables() -> list[tuple[str, str, dict]]:
    out = []
    for page in PAGES:
        for m in TABLE.finditer(page.read_text()):
            options = dict(re.findall(r":(\w+): (.*)", m.group(2)))
            out.append((page.name, m.group(1), options))
    return out


def test_the_pages_quote_and_tabulate_results():
    assert len(tables()) >= 8
    assert {name for _, name, _ in tables()} <= {p.stem for p in quoted.RESULTS.glob("*.json")}


@pytest.mark.parametrize("page, spec", quotes() or [pytest.param("", "", marks=pytest.mark.skip)])
def test_every_quoted_number_is_its_json_s(page, spec):
    text = quoted.quote(spec)     # resolves to a number, formatted from the file itself
    value, _ = quoted.value_of(spec)
    shown = float(text.replace(",", "").rstrip("%")) / (100 if text.endswith("%") else 1)
    assert math.isclose(shown, value, rel_tol=0.05), (text, value)   # the value, rounded


@pytest.mark.parametrize("page, name, options", tables())
def test_every_table_reads_its_json(page, name, options):
    rows = quoted.table_rows(name, options.get("rows", ""), options.get("where", ""),
                             options["columns"], pivot=options.get("pivot", ""))
    assert len(rows) >= 2 and len({len(r) for r in rows}) == 1      # a header and full rows
    assert any(cell != "—" for row in rows[1:] for cell in row)


def test_a_quote_that_no_longer_matches_fails(tmp_path):
    (tmp_path / "x.json").write_text(json.dumps({"provenance": {}, "results": [{"a": 1}]}))
    assert quoted.quote("x#0/a", tmp_path) == "1"
    for bad in ("x#0/b", "x#1/a", "x#[a=2]/a", "y#0/a"):
        with pytest.raises(quoted.QuoteError):
            quoted.quote(bad, tmp_path)
    (tmp_path / "old.json").write_text(json.dumps([{"a": 1}]))      # no provenance
    with pytest.raises(quoted.QuoteError, match="provenance"):
        quoted.quote("old#0/a", tmp_path)


@pytest.mark.parametrize("path", sorted(quoted.RESULTS.glob("*.json")), ids=lambda p: p.name)
def test_every_results_file_records_its_provenance(path):
    record = json.loads(path.read_text())
    assert set(record) == {"provenance", "results"}
    p = record["provenance"]
    assert PROVENANCE <= set(p)
    assert re.fullmatch(r"[0-9a-f]{40}", p["commit"]) and p["cores"] >= 1
    assert {"voxmodal", "numpy", "scipy", "numba", "PETSc", "SLEPc"} <= set(p["versions"])


def test_the_prose_names_the_code_s_constants():
    from voxmodal.modal.eigen import solvers

    text = (ROOT / "docs" / "performance.md").read_text() + (ROOT / "README.md").read_text()
    stated = {int(n.replace(",", "")) for n in re.findall(r"below ([\d,]+)(?: free)? DOF", text)}
    stated |= {int(n.replace(",", "")) for n in re.findall(r"below ([\d,]+)\s*\|", text)}
    assert stated == {solvers.AUTO_SMALL}
    from voxmodal.modal.eigen.block import BLOCK

    assert {int(n) for n in re.findall(r"(\d+) right-hand sides", text)} == {BLOCK}


def test_the_readme_is_a_five_minute_read():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300
