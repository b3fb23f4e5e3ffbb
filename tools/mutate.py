"""Mutation testing of the certificate and the shield's policy code (a small script of our own).

    python tools/mutate.py                          # every mutant of the default modules
    python tools/mutate.py --modules hcbf_qp.certificate --limit 50

Each mutant changes one thing in one function: a comparison (``<`` <-> ``<=``, ``>`` <-> ``>=``,
``==`` <-> ``!=``, ``<`` <-> ``>``), an arithmetic operator (``+`` <-> ``-``, ``*`` <-> ``/``), a
boolean operator (``and`` <-> ``or``), a ``not`` removed, a unary minus removed, a numeric
constant changed (``0 -> 1``, ``c -> 2c``), ``True`` <-> ``False``, a returned value replaced by
``None``. The mutant's code is swapped into the live function objects (``__code__``), so every
import of them sees it, and the tests run in this process (``pytest.main``); a mutant that no
test kills is a *survivor*, printed with its place. The module is restored after each mutant.
"""

from __future__ import annotations

import argparse
import ast
import copy
import importlib
import io
import sys
import time
import types
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

DEFAULT_MODULES = ("hcbf_qp.certificate", "hcbf_qp.shield.verdict", "hcbf_qp.shield.policies")
DEFAULT_TESTS = ("tests/test_certificate.py", "tests/test_shield_policies.py", "tests/test_shield_trust.py",
                 "tests/test_shield.py")

_CMP_SWAP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
             ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
_CMP_FLIP = {ast.Lt: ast.Gt, ast.Gt: ast.Lt, ast.LtE: ast.GtE, ast.GtE: ast.LtE}
_BIN_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult}


class _Mutator(ast.NodeTransformer):
    """Counts mutation points; applies the one numbered ``target`` (-1: none, just count)."""

    def __init__(self, target: int = -1) -> None:
        self.target = target
        self.count = 0
        self.applied: tuple[int, str] | None = None
        self._skip_docstring = False

    def _hit(self, node: ast.AST, what: str) -> bool:
        k = self.count
        self.count += 1
        if k == self.target:
            self.applied = (getattr(node, "lineno", 0), what)
            return True
        return False

    def visit_FunctionDef(self, node: ast.FunctionDef) -> ast.AST:
        body = node.body
        first = body[0] if body else None
        if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
            node.body = [body[0], *[self.visit(b) for b in body[1:]]]  # never mutate docstrings
        else:
            node.body = [self.visit(b) for b in body]
        return node

    def visit_Compare(self, node: ast.Compare) -> ast.AST:
        self.generic_visit(node)
        for i, op in enumerate(node.ops):
            for table in (_CMP_SWAP, _CMP_FLIP):
                new = table.get(type(op))
                if new is not None and self._hit(node, f"{type(op).__name__} -> {new.__name__}"):
                    node.ops[i] = new()
        return node

    def visit_BinOp(self, node: ast.BinOp) -> ast.AST:
        self.generic_visit(node)
        new = _BIN_SWAP.get(type(node.op))
        if new is not None and self._hit(node, f"{type(node.op).__name__} -> {new.__name__}"):
            node.op = new()
        return node

    def visit_AugAssign(self, node: ast.AugAssign) -> ast.AST:
        self.generic_visit(node)
        new = _BIN_SWAP.get(type(node.op))
        if new is not None and self._hit(node, f"{type(node.op).__name__}= -> {new.__name__}="):
            node.op = new()
        return node

    def visit_BoolOp(self, node: ast.BoolOp) -> ast.AST:
        self.generic_visit(node)
        new = ast.Or if isinstance(node.op, ast.And) else ast.And
        if self._hit(node, f"{type(node.op).__name__} -> {new.__name__}"):
            node.op = new()
        return node

    def visit_UnaryOp(self, node: ast.UnaryOp) -> ast.AST:
        self.generic_visit(node)
        if isinstance(node.op, (ast.Not, ast.USub)) and self._hit(node, f"drop {type(node.op).__name__}"):
            return node.operand
        return node

    def visit_Constant(self, node: ast.Constant) -> ast.AST:
        v = node.value
        if isinstance(v, bool):
            if self._hit(node, f"{v} -> {not v}"):
                return ast.copy_location(ast.Constant(not v), node)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            new = 1 if v == 0 else v * 2
            if self._hit(node, f"{v!r} -> {new!r}"):
                return ast.copy_location(ast.Constant(type(v)(new)), node)
        return node

    def visit_Return(self, node: ast.Return) -> ast.AST:
        self.generic_visit(node)
        if node.value is not None and not (isinstance(node.value, ast.Constant) and node.value.value is None):
            if self._hit(node, "return None"):
                node.value = ast.Constant(None)
        return node


def _functions(mod: types.ModuleType) -> dict[str, types.FunctionType]:
    out = {}
    for name, obj in vars(mod).items():
        if isinstance(obj, types.FunctionType) and obj.__module__ == mod.__name__:
            out[name] = obj
    return out


def _run_tests(tests: list[str]) -> bool:
    """True when the tests pass (the mutant survives)."""
    buf = io.StringIO()
    with redirect_stdout(buf), redirect_stderr(buf):
        code = pytest.main([*tests, "-x", "-q", "-p", "no:cacheprovider", "-p", "no:randomly",
                            "--no-header", "-W", "ignore"])
    return code == 0


def _differs(new: object, old: types.FunctionType) -> bool:
    if not isinstance(new, types.FunctionType):
        return False
    return new.__code__.co_code != old.__code__.co_code or new.__code__.co_consts != old.__code__.co_consts


def main() -> int:
    """Run every mutant; print the survivors."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--modules", nargs="*", default=list(DEFAULT_MODULES))
    ap.add_argument("--tests", nargs="*", default=list(DEFAULT_TESTS))
    ap.add_argument("--limit", type=int, default=0, help="at most this many mutants per module (0: all)")
    ap.add_argument("--start", type=int, default=0, help="first mutant index per module")
    ap.add_argument("--only", type=int, nargs="*", default=None, help="these mutant indices only")
    args = ap.parse_args()
    sys.path.insert(0, str(Path.cwd()))
    if not _run_tests(args.tests):
        print("the tests fail without any mutant: fix them first")
        return 2
    total = killed = 0
    survivors = []
    t0 = time.perf_counter()
    for modname in args.modules:
        mod = importlib.import_module(modname)
        src = Path(mod.__file__).read_text(encoding="utf-8")
        tree = ast.parse(src)
        counter = _Mutator()
        counter.visit(copy.deepcopy(tree))
        funcs = _functions(mod)
        saved = {n: f.__code__ for n, f in funcs.items()}
        stop = counter.count if not args.limit else min(counter.count, args.start + args.limit)
        print(f"{modname}: {counter.count} mutation points; running {args.start}..{stop - 1}", flush=True)
        for i in (args.only if args.only is not None else range(args.start, stop)):
            mut = _Mutator(i)
            new_tree = ast.fix_missing_locations(mut.visit(copy.deepcopy(tree)))
            if mut.applied is None:
                continue
            ns: dict[str, object] = {"__name__": modname, "__package__": mod.__package__,
                                     "__file__": mod.__file__}
            try:
                exec(compile(new_tree, mod.__file__, "exec"), ns)
            except Exception:  # a mutant that does not even import: killed
                total += 1
                killed += 1
                continue
            changed = [n for n, f in funcs.items() if _differs(ns.get(n), f)]
            if not changed:  # a module-level constant: not a function's code
                continue
            total += 1
            try:
                for n in changed:
                    funcs[n].__code__ = ns[n].__code__  # type: ignore[union-attr]
                alive = _run_tests(args.tests)
            except Exception:
                alive = False
            finally:
                for n in changed:
                    funcs[n].__code__ = saved[n]
            line, what = mut.applied
            if alive:
                survivors.append(f"{modname}:{line} ({'/'.join(changed)}): {what}")
                print(f"  SURVIVED #{i} {modname}:{line}: {what}", flush=True)
            else:
                killed += 1
    dt = time.perf_counter() - t0
    print(f"\n{killed} of {total} mutants killed, {len(survivors)} survived ({dt:.0f} s)")
    for s in survivors:
        print("  " + s)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
