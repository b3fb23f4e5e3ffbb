"""Meta-tests in the style of python-control: the public API documents every parameter, and no
``**kwargs`` swallows a misspelled keyword."""

from __future__ import annotations

import importlib
import inspect
import re

import pytest

PUBLIC_MODULES = [
    "hcbf_qp.paper",
    "hcbf_qp.errors",
    "hcbf_qp.dynamics",
    "hcbf_qp.barrier",
    "hcbf_qp.region",
    "hcbf_qp.barrier_eval",
    "hcbf_qp.barrier_batch",
    "hcbf_qp.constraint_row",
    "hcbf_qp.first_order",
    "hcbf_qp.region_law",
    "hcbf_qp.region_result",
    "hcbf_qp.qp",
    "hcbf_qp.infeasibility",
    "hcbf_qp.solvers",
    "hcbf_qp.solvers.kernel",
    "hcbf_qp.shield",
    "hcbf_qp.certificate",
    "hcbf_qp.shield.assemble",
    "hcbf_qp.shield.policies",
    "hcbf_qp.shield.verdict",
    "hcbf_qp.crosscheck",
    "hcbf_qp.crosscheck_cases",
    "hcbf_qp.formulation",
    "hcbf_qp.compare",
    "hcbf_qp.compare.run",
    "hcbf_qp.compare.pilot",
    "hcbf_qp.compare.stress",
    "hcbf_qp.compare.stress_metrics",
    "hcbf_qp.compare.records",
    "hcbf_qp.compare.comparison",
    "hcbf_qp.compare.table",
    "hcbf_qp.plots",
    "hcbf_qp.sim",
    "hcbf_qp.stats",
    "hcbf_qp.sim.loop",
    "hcbf_qp.experiment.trial",
    "hcbf_qp.experiment.protocol",
    "hcbf_qp.experiment.devices",
    "hcbf_qp.experiment.haptics",
    "hcbf_qp.experiment.window",
    "hcbf_qp.experiment.bench",
    "hcbf_qp.experiment.analysis",
    "hcbf_qp.experiment.commands",
    "hcbf_qp.sweep",
    "hcbf_qp.sweep.spec",
    "hcbf_qp.sweep.run",
    "hcbf_qp.sweep.store",
    "hcbf_qp.sweep.plot",
    "hcbf_qp.sweep.calibrate",
    # issue 16
    "hcbf_qp.classk",
    "hcbf_qp.reldeg",
    "hcbf_qp.hocbf",
    "hcbf_qp.clf",
    "hcbf_qp.vehicles",
    "hcbf_qp.examples.acc",
    "hcbf_qp.examples.double_integrator",
    "hcbf_qp.examples.unicycle",
    "hcbf_qp.examples.rov",
    "hcbf_qp.examples._loop",
    "hcbf_qp.rows",
]

# **kwargs that forward to a validating callee (tested below to reject misspelled keys)
FORWARDING_KWARGS = {
    "hcbf_qp.solvers.get_backend": "options",
    "hcbf_qp.solvers.Backend": "options",
    "hcbf_qp.sim.make_region_law": "params",
    "hcbf_qp.sim.make_controller": "law_params",
    "hcbf_qp.formulation.Formulation": "options",
    "hcbf_qp.formulation.Formulation.excursion": "fields",
    "hcbf_qp.formulation.Formulation.feature_size": "fields",
    "hcbf_qp.formulation.Formulation.inside": "fields",
    "hcbf_qp.formulation.Formulation.region_law": "law",
    "hcbf_qp.formulation.Formulation.shield": "overrides",
    "hcbf_qp.formulation.crosscheck_formulation": "kwargs",
    "hcbf_qp.formulation.make_formulation": "kwargs",
    "hcbf_qp.sim.FormulationLaw": "options",
}


_SECTIONS = ("Parameters", "Other Parameters", "Attributes", "Returns", "Raises", "Yields", "Notes",
             "Examples", "See Also", "References", "Warns")


def _documented_names(doc: str, sections: tuple[str, ...]) -> set[str]:
    """Names listed in the given numpydoc sections (``a, b : type`` lines too)."""
    names: set[str] = set()
    heads = "|".join(re.escape(h) for h in _SECTIONS)
    for sec in sections:
        for m in re.finditer(rf"(?:^|\n)\s*{re.escape(sec)}\n\s*-+\n(.*?)(?=\n\s*(?:{heads})\n\s*-+\n|\Z)",
                             doc, re.S):
            for line in m.group(1).splitlines():
                mm = re.match(r"( *)([A-Za-z_*][A-Za-z0-9_, *]*?)\s*(:|$)", line)
                if mm and len(mm.group(1)) <= 4:
                    for part in mm.group(2).split(","):
                        names.add(part.strip().lstrip("*"))
    return names


def _inherited_protocol_init(cls, init) -> bool:
    """Whether ``init`` is the ``__init__`` that ``typing.Protocol`` puts on a protocol class.

    Not a public constructor (a protocol cannot be instantiated), so it documents nothing.
    """
    return bool(getattr(cls, "_is_protocol", False)) and getattr(init, "__module__", None) in (
        "typing", "typing_extensions")


def _public_callables():
    seen = set()
    for modname in PUBLIC_MODULES:
        mod = importlib.import_module(modname)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if id(obj) in seen:
                continue
            seen.add(id(obj))
            if inspect.isfunction(obj):
                yield f"{modname}.{name}", obj, obj
            elif inspect.isclass(obj) and not issubclass(obj, BaseException):
                init = obj.__dict__.get("__init__")
                if init is not None and inspect.isfunction(init) and not _inherited_protocol_init(obj, init):
                    yield f"{modname}.{name}", init, obj
                # the class's own methods and those it inherits from the library's classes (a
                # shared private base documents them once)
                names: set[str] = set()
                for klass in obj.__mro__:
                    if not klass.__module__.startswith("hcbf_qp"):
                        continue
                    for meth_name, meth in vars(klass).items():
                        if meth_name.startswith("_") or not inspect.isfunction(meth) or meth_name in names:
                            continue
                        names.add(meth_name)  # an override hides the base's method
                        if id(meth) in seen:
                            continue
                        seen.add(id(meth))
                        yield f"{modname}.{name}.{meth_name}", meth, meth


CALLABLES = list(_public_callables())


@pytest.mark.parametrize(("qualname", "fn", "doc_owner"), CALLABLES, ids=[c[0] for c in CALLABLES])
def test_every_parameter_is_documented(qualname, fn, doc_owner):
    sig = inspect.signature(fn)
    params = [p for p in sig.parameters.values()
              if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    if not params:
        return
    doc = inspect.getdoc(doc_owner) or ""
    # a class documents its constructor's parameters as Parameters, or as Attributes when it is
    # a plain record (a dataclass / result type whose fields are its parameters)
    sections = ("Parameters", "Other Parameters", "Attributes") if inspect.isclass(doc_owner) else (
        "Parameters", "Other Parameters")
    documented = _documented_names(doc, sections)
    missing = [p.name for p in params if p.name not in documented]
    assert not missing, f"{qualname}: parameters not documented in its docstring: {missing}"


@pytest.mark.parametrize(("qualname", "fn", "doc_owner"), CALLABLES, ids=[c[0] for c in CALLABLES])
def test_no_kwargs_swallow_keywords(qualname, fn, doc_owner):
    sig = inspect.signature(fn)
    var_kw = [p.name for p in sig.parameters.values() if p.kind is p.VAR_KEYWORD]
    if var_kw:
        assert FORWARDING_KWARGS.get(qualname) == var_kw[0], (
            f"{qualname} takes **{var_kw[0]}: list it in FORWARDING_KWARGS with a test that a "
            "misspelled keyword is rejected"
        )


def test_forwarded_kwargs_reject_misspellings():
    from hcbf_qp import solvers
    from hcbf_qp.errors import UnknownNameError

    with pytest.raises(UnknownNameError, match="primal_toll"):
        solvers.get_backend("daqp_native", primal_toll=1e-9)
    from hcbf_qp.solvers.clarabel_ import ClarabelBackend  # Backend.__init__ itself (core dependency)

    with pytest.raises(UnknownNameError, match="tol_gap_abss"):
        ClarabelBackend(tol_gap_abss=1e-9)
    from hcbf_qp.sim import make_region_law

    with pytest.raises(UnknownNameError, match="alpha_maxx"):
        make_region_law("circle", "closed_form", alpha_maxx=1.0)


def test_formulation_kwargs_reject_misspellings():
    import numpy as np

    from hcbf_qp.errors import UnknownNameError
    from hcbf_qp.formulation import crosscheck_formulation, make_formulation
    from hcbf_qp.sim import make_controller

    with pytest.raises(UnknownNameError, match="axis"):
        make_formulation("ellipse", axis=(1.0, 0.5))
    form = make_formulation("ellipse", axes=(1.0, 0.5), rotate=False)
    with pytest.raises((UnknownNameError, TypeError), match="backendd"):  # Shield's own signature
        form.shield(backendd="closed_form")
    xa, xh, al = np.zeros((2, 2)), np.ones((2, 2)), np.ones(2)
    for meth in (form.excursion, form.inside):
        with pytest.raises(UnknownNameError, match="path_angel"):
            meth(xa, xh, al, path_angel=np.zeros(2))
    with pytest.raises(UnknownNameError, match="path_angel"):
        form.feature_size(al, path_angel=np.zeros(2))
    circ = make_formulation("circle")
    with pytest.raises(UnknownNameError, match="path_angel"):
        circ.excursion(xa, xh, al, path_angel=np.zeros(2))  # the base class's method is checked too
    with pytest.raises(UnknownNameError, match="Kk"):
        crosscheck_formulation("circle", Kk=1.0)
    with pytest.raises(UnknownNameError, match="KK"):
        make_controller("proposed", KK=1.0)
    from hcbf_qp.sim import FormulationLaw

    with pytest.raises(UnknownNameError, match="axis"):
        FormulationLaw("ellipse", axis=(1.0, 0.5))
