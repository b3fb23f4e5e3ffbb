"""The command line at its edges (issue 10, items 10-12): fail at once on a bad target, one line
and the right exit status for every failure, Ctrl-C as 130, outputs written as a set, the
README's cross-check passing out of the box, ``--version``."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hcbf_qp import __version__, cli
from hcbf_qp.errors import CaseFileError, UnknownNameError

ROOT = Path(__file__).resolve().parents[1]
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def _unwritable(tmp_path: Path) -> list[Path]:
    """Places no run can write to, whoever runs the tests."""
    places = [tmp_path / "a_file" / "sub"]  # under a file
    (tmp_path / "a_file").write_text("x")
    if Path("/proc/self").exists():
        places.append(Path("/proc/hcbf-qp-no-such/out"))  # cannot be created, not even by root
    if not IS_ROOT:
        ro = tmp_path / "read_only"
        ro.mkdir()
        ro.chmod(0o555)
        places.append(ro / "out")
    return places


def _one_error_line(err: str, command: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"hcbf-qp {command}: error: "), err
    assert "Traceback" not in err


def _forbid(monkeypatch, module: str, name: str) -> list[int]:
    """Make ``module.name`` fail the test if anything calls it (the run must not start)."""
    import importlib

    calls: list[int] = []
    mod = importlib.import_module(module)

    def boom(*a, **k):
        calls.append(1)
        raise AssertionError(f"{module}.{name} ran although the target was bad")

    monkeypatch.setattr(mod, name, boom)
    return calls


# ---------------------------------------------------------------------------
# --version
# ---------------------------------------------------------------------------


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"hcbf-qp {__version__}"
    out = subprocess.run([sys.executable, "-m", "hcbf_qp.cli", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == f"hcbf-qp {__version__}"


# ---------------------------------------------------------------------------
# item 10: fail at once, exit 2, one line
# ---------------------------------------------------------------------------


def test_reproduce_bad_out_fails_before_the_run(tmp_path, monkeypatch, capsys):
    calls = _forbid(monkeypatch, "hcbf_qp.sim.reproduce", "run_cohort")
    targets = [tmp_path / "a_file", *_unwritable(tmp_path)]
    for target in targets:
        code = cli.main(["reproduce", "--operators", "1", "--out", str(target), "--no-progress"])
        assert code == 2, target
        err = capsys.readouterr().err
        _one_error_line(err, "reproduce")
        assert "--out=" in err
    assert not calls
    # the library call fails at once too
    from hcbf_qp.errors import InvalidInputError
    from hcbf_qp.sim.reproduce import reproduce

    with pytest.raises(InvalidInputError, match="out_dir"):
        reproduce(None, tmp_path / "a_file")
    assert not calls


def test_crosscheck_bad_json_target_fails_before_the_run(tmp_path, monkeypatch, capsys):
    calls = _forbid(monkeypatch, "hcbf_qp.crosscheck", "crosscheck")
    (tmp_path / "folder").mkdir()
    for target in [tmp_path / "folder", *(p / "cc.json" for p in _unwritable(tmp_path))]:
        code = cli.main(["crosscheck", "--cases", "3", "--json", str(target), "--no-progress"])
        assert code == 2, target
        err = capsys.readouterr().err
        _one_error_line(err, "crosscheck")
        assert "--json" in err
    assert not calls


def test_compare_bad_json_target_fails_before_the_run(tmp_path, monkeypatch, capsys):
    calls = _forbid(monkeypatch, "hcbf_qp.compare", "compare")
    for target in (p / "cmp.json" for p in _unwritable(tmp_path)):
        code = cli.main(["compare-formulations", "circle", "--json", str(target), "--no-progress"])
        assert code == 2
        _one_error_line(capsys.readouterr().err, "compare-formulations")
    assert not calls


def test_compare_unknown_backend_exits_2_listing_the_known_ones(monkeypatch, capsys):
    calls = _forbid(monkeypatch, "hcbf_qp.compare", "compare")
    code = cli.main(["compare-formulations", "circle", "--backend", "bogus", "--no-progress"])
    assert code == 2 and not calls
    err = capsys.readouterr().err
    _one_error_line(err, "compare-formulations")
    from hcbf_qp.solvers import REGISTRY

    for spec in REGISTRY:
        assert repr(spec.name) in err
    monkeypatch.undo()
    from hcbf_qp.compare import compare

    with pytest.raises(UnknownNameError, match="bogus"):
        compare(["circle"], backend="bogus")


NO_RATE = '''
from hcbf_qp.formulations.circle import Circle


class NoRate(Circle):
    """The circle, but params() forgets the radius' rate."""

    name = "norate"

    def params(self, ctx):
        return {"x_h": ctx.x_h, "alpha": ctx.alpha}, {"x_h": ctx.xh_dot}


FORMULATION = NoRate
'''


def test_compare_whose_runs_all_raised_exits_1(tmp_path, capsys):
    f = tmp_path / "norate.py"
    f.write_text(NO_RATE)
    code = cli.main(["compare-formulations", str(f), "--operators", "1", "--no-paper", "--no-progress"])
    assert code == 1  # was 0
    captured = capsys.readouterr()
    assert "every run raised" in captured.err and "Traceback" not in captured.err
    # one formulation that runs is enough for success (without --strict)
    code = cli.main(["compare-formulations", str(f), "circle", "--operators", "1", "--no-paper",
                     "--no-progress"])
    assert code == 0


def test_missing_rate_under_crosscheck_is_the_clear_message(tmp_path, capsys):
    f = tmp_path / "norate.py"
    f.write_text(NO_RATE)
    code = cli.main(["compare-formulations", str(f), "--crosscheck", "--cases", "4", "--operators", "1",
                     "--no-progress"])
    assert code == 2  # was a raw KeyError traceback
    err = capsys.readouterr().err
    _one_error_line(err, "compare-formulations")
    assert "missing 'alpha'" in err and "rate" in err and "norate" in err
    from hcbf_qp.errors import InvalidInputError
    from hcbf_qp.formulation import crosscheck_formulation

    with pytest.raises(InvalidInputError, match=r"rates=.*missing 'alpha'"):
        crosscheck_formulation(str(f), cases=4)


# ---------------------------------------------------------------------------
# crosscheck --file: typed errors for hostile files; n != 2 refused at load
# ---------------------------------------------------------------------------

ENTRY = dict(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=2.0, alpha_dot=0.0, xh_dot=[0.0, 0.0],
             u_c=[-1.0, 0.0], K=1.0, C=1.0, alpha_max=4.0)


@pytest.mark.parametrize(
    "content, match",
    [
        (b"\xff\xfe[1]", r"UTF-8.*byte 0"),
        ("[" * 100_000 + "]" * 100_000, r"nested at most 16 deep.*nested 100000 deep"),
        ('[{"x_a": [' + "1" * 5000 + ", 0]}]", r"at most 400 digits.*5000"),
        (json.dumps([{**ENTRY, "x_a": [0.0, 0.0, 0.0], "x_h": [1.0, 0.0, 0.0], "xh_dot": [0.0] * 3,
                      "u_c": [0.0] * 3}]), r"cases\[0\]\.x_a.*length 2.*planar"),
        (json.dumps([{**ENTRY, "x_a": [0.0]}]), r"cases\[0\]\.x_a.*length 2"),
    ],
    ids=["not-utf8", "deep", "long-int", "3-d", "1-d"],
)
def test_hostile_case_files_are_typed_errors(tmp_path, capsys, content, match):
    from hcbf_qp.crosscheck import load_cases

    p = tmp_path / "cases.json"
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    with pytest.raises(CaseFileError, match=match):
        load_cases(p)
    code = cli.main(["crosscheck", "--file", str(p), "--no-progress"])
    assert code == 2
    _one_error_line(capsys.readouterr().err, "crosscheck")


def test_crosscheck_file_at_extreme_magnitude(tmp_path, capsys):
    """Issue 10 item 7 through ``crosscheck --file``: was a ZeroDivisionError traceback."""
    p = tmp_path / "big.json"
    p.write_text(json.dumps([{**ENTRY, "alpha": 1e300, "alpha_max": 1e300}]))
    out = tmp_path / "cc.json"
    code = cli.main(["crosscheck", "--file", str(p), "--routes", "batched", "symbolic", "shield:closed_form",
                     "--json", str(out), "--no-progress"])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    routes = {r["name"]: r for r in json.loads(out.read_text())["routes"]}
    assert routes["closed_form"]["u_b"] == [[0.0, 0.0]]  # Q = 1 > I = 0: inactive, exactly
    assert routes["batched"]["u_b"] == [[0.0, 0.0]] and routes["batched"]["within_tolerance"]
    # the float64-only routes refuse the radius with a typed error, reported per case
    assert routes["symbolic"]["status"] == ["NumericalRangeError"]
    assert code == 1


def test_a_good_case_file_still_loads_with_a_bom_and_strings(tmp_path):
    from hcbf_qp.crosscheck import load_cases

    p = tmp_path / "cases.json"
    p.write_bytes(b"\xef\xbb\xbf" + json.dumps([ENTRY]).encode())
    assert len(load_cases(p)) == 1
    p.write_text(json.dumps([{**ENTRY, "note [[[[[[[[[[[[[[[[[[": 1}]))  # brackets inside a string
    with pytest.raises(CaseFileError, match="unknown note"):  # not a depth error
        load_cases(p)


# ---------------------------------------------------------------------------
# Ctrl-C: one line, exit 130, for every command
# ---------------------------------------------------------------------------


def test_keyboard_interrupt_is_one_line_and_130(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    for name in list(cli._COMMANDS):
        monkeypatch.setitem(cli._COMMANDS, name, cli._COMMANDS[name].__class__(
            name, cli._COMMANDS[name].help, cli._COMMANDS[name].args, interrupted))
    for argv in (["crosscheck"], ["reproduce"], ["compare-formulations"]):
        assert cli.main(argv) == 130
        err = capsys.readouterr().err
        assert err.strip() == f"hcbf-qp {argv[0]}: interrupted"


def test_ctrl_c_on_a_real_run(tmp_path):
    """A real SIGINT during ``reproduce``: one line, 130, and the output folder untouched."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text('{"old": true}\n')
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "hcbf_qp.cli", "reproduce", "--operators", "4", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    # wait for the progress bar (the run has started), then interrupt
    assert proc.stderr is not None
    seen = ""
    while "simulated runs" not in seen:
        ch = proc.stderr.read(1)
        if not ch:
            break
        seen += ch
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    if proc.returncode == 0:  # pragma: no cover - the run beat the signal on a very fast machine
        pytest.skip("the run finished before the interrupt")
    assert proc.returncode == 130
    tail = (seen + err).replace("\r", "\n").splitlines()
    assert tail[-1] == "hcbf-qp reproduce: interrupted"
    assert "Traceback" not in seen + err
    assert (out / "metrics.json").read_text() == '{"old": true}\n'
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]  # no staging left behind


# ---------------------------------------------------------------------------
# item 11: a run's outputs as a set
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cohort():
    from hcbf_qp.sim.reproduce import CohortConfig, run_cohort

    return run_cohort(CohortConfig(operators=1, seed=2))


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_an_interrupt_while_writing_leaves_the_previous_set(cohort, tmp_path, monkeypatch):
    from hcbf_qp import plots
    from hcbf_qp.sim.reproduce import OUTPUT_FILES, write_results

    out = tmp_path / "results"
    first = write_results(cohort, out)
    assert [p.name for p in first] == list(OUTPUT_FILES)
    before = _snapshot(out)
    real = plots.save_figure
    calls = []

    def dies_on_the_second(fig, path, dpi=130):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt  # midway: metrics, CSV, table and one figure already written
        return real(fig, path, dpi)

    monkeypatch.setattr(plots, "save_figure", dies_on_the_second)
    other = dataclasses.replace(cohort, config=dataclasses.replace(cohort.config, seed=99))
    assert json.loads(json.dumps(other.to_dict()))["config"]["seed"] == 99  # a different set
    with pytest.raises(KeyboardInterrupt):
        write_results(other, out)
    assert len(calls) == 2
    assert _snapshot(out) == before  # every file of the first run, byte for byte, nothing else


def test_a_run_without_figures_removes_the_stale_ones(cohort, tmp_path):
    from hcbf_qp.sim.reproduce import write_results

    out = tmp_path / "results"
    write_results(cohort, out)
    (out / "notes.txt").write_text("mine")  # not ours: kept
    files = write_results(cohort, out, figures=False)
    assert [p.name for p in files] == ["metrics.json", "metrics.csv", "table1.txt"]
    assert sorted(p.name for p in out.iterdir()) == ["metrics.csv", "metrics.json", "notes.txt", "table1.txt"]


def test_json_outputs_are_atomic(tmp_path, monkeypatch):
    """``--json`` goes through hcbf_qp.atomic: a failure while writing keeps the old file."""
    from hcbf_qp import atomic

    target = tmp_path / "cc.json"
    target.write_text("old")
    real = atomic.write_bytes

    def torn(path, data):
        with atomic.atomic_path(path) as tmp:
            tmp.write_bytes(data[: len(data) // 2])
            raise KeyboardInterrupt

    monkeypatch.setattr(atomic, "write_bytes", torn)
    code = cli.main(["crosscheck", "--cases", "3", "--routes", "symbolic", "--json", str(target),
                     "--no-progress"])
    assert code == 130
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cc.json"]
    monkeypatch.setattr(atomic, "write_bytes", real)
    assert cli.main(["crosscheck", "--cases", "3", "--routes", "symbolic", "--json", str(target),
                     "--no-progress"]) == 0
    assert json.loads(target.read_text())["cases"] == 3


# ---------------------------------------------------------------------------
# item 12: the README's cross-check passes out of the box
# ---------------------------------------------------------------------------


def test_readme_crosscheck_passes_out_of_the_box(tmp_path, monkeypatch, capsys):
    readme = (ROOT / "README.md").read_text()
    cmd = re.search(r"^hcbf-qp crosscheck[^\n#]*", readme, re.M)
    assert cmd, "the README shows a cross-check command"
    argv = cmd.group(0).split()[1:]
    monkeypatch.chdir(tmp_path)
    code = cli.main([*argv, "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0, out  # was 1: casadi_qpoases' hot starts fell outside their tolerance
    from hcbf_qp.crosscheck import OPT_IN_ROUTES, available_routes

    for name in OPT_IN_ROUTES:
        if name in available_routes():  # left out by default, and said so
            assert f"{name:<22} not run: known to be inaccurate" in out
            assert f"opt in with --routes {name}" in out
    if "--json" in argv:
        doc = json.loads((tmp_path / argv[argv.index("--json") + 1]).read_text())
        assert {d["name"] for d in doc["left_out"]} == set(OPT_IN_ROUTES) & set(available_routes())


def test_help_names_the_opt_in_routes(capsys):
    from hcbf_qp.crosscheck import OPT_IN_ROUTES

    with pytest.raises(SystemExit):
        cli.main(["crosscheck", "--help"])
    text = " ".join(capsys.readouterr().out.split()).replace("- ", "-")
    for name in OPT_IN_ROUTES:
        assert name in text


def test_opt_in_route_runs_when_named():
    from hcbf_qp.crosscheck import OPT_IN_ROUTES, available_routes, crosscheck, default_routes, random_cases

    assert not set(default_routes()) & set(OPT_IN_ROUTES)
    assert set(default_routes()) | (set(OPT_IN_ROUTES) & set(available_routes())) == set(available_routes())
    named = [r for r in OPT_IN_ROUTES if r in available_routes()]
    if not named:
        pytest.skip("no opt-in route installed")
    rep = crosscheck(random_cases(5), named)
    assert [r.name for r in rep.routes] == ["closed_form", *named] and not rep.left_out
