"""Run inside a fresh venv where only the built wheel is installed: import every module and formulation.

Exits non-zero, naming what failed, if a module or a built-in formulation cannot be imported or
loaded from the installed wheel (a file left out of the package, a missing dependency).
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path

import hcbf_qp
from hcbf_qp.formulation import available_formulations, load_formulation

here = Path(hcbf_qp.__file__).resolve().parent
if "site-packages" not in str(here):
    sys.exit(f"hcbf_qp imported from {here}, not from an installed wheel")
failed = []
optional = {"hcbf_qp.experiment"}  # needs the [bench] extra (SDL); imported when present
for mod in pkgutil.walk_packages(hcbf_qp.__path__, "hcbf_qp."):
    try:
        importlib.import_module(mod.name)
    except ImportError as exc:
        if not any(mod.name.startswith(o) for o in optional):
            failed.append(f"{mod.name}: {exc}")
names = available_formulations()
for name in names:
    try:
        load_formulation(name)
    except Exception as exc:  # report every failure, not only the first
        failed.append(f"formulation {name}: {type(exc).__name__}: {exc}")
if failed:
    sys.exit("wheel check failed:\n  " + "\n  ".join(failed))
print(f"wheel check: hcbf_qp {hcbf_qp.__version__} from {here}")
print(f"wheel check: {len(names)} formulations load: {', '.join(names)}")
