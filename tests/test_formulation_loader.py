"""Loading formulations from files and modules (issue 10, item 13), and the zeroing formulation's
radius checks (item 9): a failed import leaves nothing behind, an edited file is reloaded, the
docs and the help say that loading runs code."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from hcbf_qp import cli
from hcbf_qp.errors import InvalidInputError, OutOfRangeError, UnknownNameError
from hcbf_qp.formulation import Context, load_formulation, make_formulation

ROOT = Path(__file__).resolve().parents[1]

SHAPE = '''
from hcbf_qp.formulations.circle import Circle


class Shape(Circle):
    """A circle under another name."""

    name = "{name}"


FORMULATION = Shape
'''


def _user_modules(stem: str) -> list[str]:
    return [k for k in sys.modules if k.startswith("hcbf_qp_user_formulations.") and f".{stem}_" in k]


@pytest.mark.parametrize("raiser", ["raise SystemExit(3)", "raise RuntimeError('boom')",
                                    "import sys; sys.exit()"])
def test_a_file_that_raises_while_importing_leaves_nothing_behind(tmp_path, raiser):
    f = tmp_path / "broken_shape.py"
    f.write_text(SHAPE.format(name="broken") + "\n" + raiser + "\n")
    for _ in range(2):  # the second attempt must fail again, not "load" a half-imported module
        with pytest.raises(InvalidInputError, match="imports cleanly"):
            load_formulation(str(f))
        assert not _user_modules("broken_shape")


def test_keyboard_interrupt_while_importing_propagates_and_cleans_up(tmp_path):
    f = tmp_path / "ctrl_c_shape.py"
    f.write_text(SHAPE.format(name="ctrlc") + "\nraise KeyboardInterrupt\n")
    with pytest.raises(KeyboardInterrupt):
        load_formulation(str(f))
    assert not _user_modules("ctrl_c_shape")


def test_an_edited_file_is_reloaded(tmp_path):
    f = tmp_path / "edited_shape.py"
    f.write_text(SHAPE.format(name="first"))
    a = load_formulation(str(f))
    assert a.name == "first"
    assert load_formulation(str(f)) is a  # unchanged: reused, not re-run
    f.write_text(SHAPE.format(name="second"))  # same size class, same second: content decides
    b = load_formulation(str(f))
    assert b.name == "second" and b is not a
    assert a.name == "first"  # what was loaded before stays as it was
    assert len(_user_modules("edited_shape")) == 1  # the stale version is dropped
    f.write_text(SHAPE.format(name="broken") + "\nraise SystemExit\n")
    with pytest.raises(InvalidInputError):
        load_formulation(str(f))
    assert _user_modules("edited_shape") == [b.__module__]  # a failed edit leaves the last good one


def test_a_module_that_raises_while_importing(tmp_path, monkeypatch):
    pkg = tmp_path / "edgepkg_hcbf"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "exits.py").write_text("raise SystemExit(1)\n")
    (pkg / "needs.py").write_text("import no_such_module_hcbf_qp\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(InvalidInputError, match="imports cleanly"):
        load_formulation("edgepkg_hcbf.exits:Thing")  # was a raw SystemExit
    assert "edgepkg_hcbf.exits" not in sys.modules
    with pytest.raises(InvalidInputError, match="no_such_module_hcbf_qp"):  # the module exists
        load_formulation("edgepkg_hcbf.needs:Thing")
    with pytest.raises(UnknownNameError):  # nothing of that name
        load_formulation("edgepkg_hcbf.nothing_here:Thing")


def test_docs_and_help_say_loading_runs_code(capsys):
    doc = (ROOT / "docs" / "formulations.md").read_text()
    assert "runs its code" in doc and "trust" in doc
    assert "runs its code" in (load_formulation.__doc__ or "")
    for command, flag in (("reproduce", "--formulation"), ("compare-formulations", "FORMULATION")):
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "runs its code: trusted code only" in text, command
        assert flag in text


# ---------------------------------------------------------------------------
# item 9: the zeroing formulation refuses radii the circle refuses
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def zeroing():
    form = make_formulation("zeroing", alpha_max=1.0)
    return form, form.shield()


def _ctx(alpha):
    return Context(x_a=[0.0, 0.0], x_h=[0.3, 0.0], xh_dot=[0.0, 0.0], alpha=alpha, alpha_dot=0.0,
                   u_c=[-1.0, 0.0])


@pytest.mark.parametrize("alpha, match", [(-0.5, ">= 0"), (2.0, "alpha_max = 1.0"), (True, "bool"),
                                          (float("nan"), "finite")])
def test_zeroing_refuses_radii_outside_0_alpha_max(zeroing, alpha, match):
    form, shield = zeroing
    err = OutOfRangeError if isinstance(alpha, float) and alpha == alpha else InvalidInputError
    with pytest.raises(err, match=match):  # was accepted: u_b = 0.73 at alpha = -0.5
        form.step(shield, _ctx(alpha))


def test_zeroing_in_range_unchanged(zeroing):
    form, shield = zeroing
    # h = a^2 - s = 0.25 - 0.09 = 0.16; row: 2 e.u_b <= -(2 e.u_c) - ... ; by hand:
    # e = x_h - x_a = (0.3, 0); h' = -2 e.(x_h' - u) = 2 * 0.3 * u_x; need h' >= -gamma h = -0.16
    # u_c = (-1, 0): h' = -0.6 < -0.16, so u_b,x = (-0.16 + 0.6) / 0.6 = 0.7333...
    sol = form.step(shield, _ctx(0.5))
    assert sol.u_b[0] == pytest.approx(0.44 / 0.6, rel=1e-12) and sol.u_b[1] == pytest.approx(0.0, abs=1e-15)
    assert form.step(shield, _ctx(1)).u_b[0] == pytest.approx(0.0, abs=1e-15)  # an int radius is fine
    assert form.step(shield, _ctx(1.0)).status.name == "OPTIMAL"
