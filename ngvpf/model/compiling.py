"""How the forms are compiled: NGSolve's expression compiler, or C++ code with a fallback when
no C++ compiler is there."""
from __future__ import annotations

import logging
import os
import shutil
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ngsolve import CoefficientFunction

#: slowdown of the assembly with NGSolve's expression compiler against C++ code (measured on
#: the cutting runs; docs/performance.md)
FAST_SLOWDOWN = "2.5-4x"


def _compiler_on_path():
    """``Compile(realcompile=True)`` calls ``ngscxx``, which pip installs beside the Python
    executable: put that directory on ``PATH`` when the environment is not activated (e.g. a
    run started as ``.venv/bin/python studies/cutting.py``)."""
    if shutil.which("ngscxx") is None:
        here = Path(sys.executable).parent
        if (here / "ngscxx").exists():
            os.environ["PATH"] = f"{here}{os.pathsep}{os.environ.get('PATH', '')}"


def _compile_cpp(cf):
    """``cf`` as C++ code (NGSolve's ``ngscxx`` and a C++ compiler)."""
    _compiler_on_path()
    return cf.Compile(realcompile=True, wait=True)


def compile_real(cf) -> CoefficientFunction | None:
    """``cf.Compile(realcompile=True)``, or ``None`` with a warning on the ``ngvpf`` logger
    when NGSolve's C++ compiler wrapper ``ngscxx`` or a working C++ compiler is missing."""
    try:
        return _compile_cpp(cf)
    except Exception as err:        # NgException: the C++ compiler failed
        msg = (f"C++ compilation of the forms failed ({str(err).strip()[:200]}); falling back "
               f"to NGSolve's expression compiler (solver.backend.compile = 'fast'): the "
               f"assembly is {FAST_SLOWDOWN} slower.  Install a C++ compiler (g++) to avoid "
               f"this, or set compile = 'fast' to silence it.")
        logging.getLogger("ngvpf").warning(msg)
        return None


class FormCompiler:
    """Compiles CoefficientFunctions as ``solver.backend.compile`` says (``"real"``,
    ``"fast"`` or ``"none"``); after a failed C++ compilation it compiles every further form
    with ``"fast"`` (``used`` says which), so that a run warns once."""

    def __init__(self, how: str):
        self.used = how

    def __call__(self, cf):
        if self.used == "real":
            compiled = compile_real(cf)
            if compiled is not None:
                return compiled
            self.used = "fast"
        return cf.Compile() if self.used == "fast" else cf
