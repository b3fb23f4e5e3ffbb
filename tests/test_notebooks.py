"""Every notebook in ``notebooks/`` is committed clean and executes without error.

Each ``notebooks/*.ipynb`` (found by glob, so a notebook added later is picked up) is

* checked as committed: valid nbformat v4, outputs stripped, and at least one code cell tagged
  ``checks`` (a cell that re-checks the notebook's claims and raises if one fails);
* executed top to bottom with nbclient: kernel ``python3``, 120 s per cell, working directory
  ``notebooks/``, ``MPLBACKEND=Agg``. Any cell error fails the test, including errors that
  IPython only records as an ``error`` output (a figure that fails to render), and the
  notebook must not create or change files next to it. The executed copy is written to
  ``build/notebooks/`` (atomically), where the documentation site (``docs/conf.py``) finds it.
  A deprecated name of hcbf-qp is an error there: a first cell (removed again before the
  checks) turns :class:`~hcbf_qp.errors.HcbfDeprecationWarning` into an exception, so no
  notebook reads an old alias (``docs/names.md``; other packages' deprecations stay warnings).

Deselect with ``-k "not notebook"`` (about 40 s in all on 2 cores).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from hcbf_qp.atomic import write_text

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = Path(__file__).resolve().parents[1]
NB_DIR = ROOT / "notebooks"
EXECUTED_DIR = ROOT / "build" / "notebooks"  # read by docs/conf.py
NOTEBOOKS = sorted(NB_DIR.glob("*.ipynb"))
CHECK_TAG = "checks"
CELL_TIMEOUT = 120  # s
_IGNORED = {".ipynb_checkpoints", "__pycache__"}
_NO_DEPRECATED = (
    "import warnings\n"
    "from hcbf_qp.errors import HcbfDeprecationWarning\n"
    "warnings.simplefilter('error', HcbfDeprecationWarning)"
)


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """``{relative path: (size, mtime_ns)}`` of the files under ``folder``."""
    out = {}
    for p in folder.rglob("*"):
        if p.is_file() and not _IGNORED.intersection(p.relative_to(folder).parts):
            st = p.stat()
            out[str(p.relative_to(folder))] = (st.st_size, st.st_mtime_ns)
    return out


def _check_cells(nb) -> list:
    return [c for c in nb.cells if c.cell_type == "code" and CHECK_TAG in c.metadata.get("tags", [])]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_committed_clean(path: Path) -> None:
    nb = nbformat.read(path, as_version=nbformat.NO_CONVERT)
    assert nb.nbformat == 4, f"{path.name}: nbformat {nb.nbformat}, expected 4"
    nbformat.validate(nb)
    dirty = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and (c.outputs or c.execution_count)]
    assert not dirty, f"{path.name}: cells {dirty} carry outputs; commit notebooks with outputs stripped"
    assert nb.metadata.get("kernelspec", {}).get("name") == "python3", f"{path.name}: kernel must be python3"
    assert _check_cells(nb), f"{path.name}: no code cell tagged {CHECK_TAG!r} (one that raises on failure)"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path: Path, monkeypatch: pytest.MonkeyPatch, record_property) -> None:
    monkeypatch.setenv("MPLBACKEND", "Agg")  # inherited by the kernel
    nb = nbformat.read(path, as_version=4)
    nb.cells.insert(0, nbformat.v4.new_code_cell(_NO_DEPRECATED))
    before = _snapshot(NB_DIR)
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(NB_DIR)}},
    )
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError on the first failing cell
    record_property("seconds", round(time.perf_counter() - t0, 1))
    nb.cells.pop(0)  # the warnings filter: not part of the notebook

    errors = [
        (i, o.get("ename"), o.get("evalue"))
        for i, c in enumerate(nb.cells)
        if c.cell_type == "code"
        for o in c.outputs
        if o.output_type == "error"
    ]
    assert not errors, f"{path.name}: error outputs {errors}"
    unrun = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and c.execution_count is None]
    assert not unrun, f"{path.name}: cells {unrun} did not run"
    checks = _check_cells(nb)
    assert checks, f"{path.name}: no code cell tagged {CHECK_TAG!r}"
    assert all(c.execution_count is not None for c in checks), f"{path.name}: the checks cell did not run"
    after = _snapshot(NB_DIR)
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    assert not changed, f"{path.name} wrote into notebooks/: {changed} (write to a temporary directory)"
    # The documentation site shows these executed copies as they are (it never re-runs them).
    EXECUTED_DIR.mkdir(parents=True, exist_ok=True)
    write_text(EXECUTED_DIR / path.name, nbformat.writes(nb))


def test_a_deprecated_name_fails_a_notebook_and_other_deprecations_do_not(tmp_path: Path) -> None:
    """The first cell of :func:`test_notebook_executes` makes an old alias an error, only hcbf-qp's."""
    cells = [
        _NO_DEPRECATED,
        "import warnings\nwarnings.warn('another package', DeprecationWarning)",  # stays a warning
        "from hcbf_qp import paper\n"
        "r = paper.proposed_law(x_a=[0, 0], x_h=[1, 0], alpha=2, alpha_dot=0, xh_dot=[0, 0], u_c=[-1, 0],"
        " K=1, C=1, alpha_max=4)\nr.intervenes",
        "r.active",  # LawResult.active: deprecated
    ]
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    with pytest.raises(nbclient.exceptions.CellExecutionError, match="HcbfDeprecationWarning") as exc:
        client.execute()
    assert "LawResult.active is deprecated" in str(exc.value)
    assert [c.execution_count is not None for c in nb.cells] == [True, True, True, True]
    assert not any(o.output_type == "error" for c in nb.cells[:3] for o in c.outputs)
