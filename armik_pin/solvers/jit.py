"""Machine code for CasADi functions: the JIT through the system C compiler.

Used by the refinement (:mod:`armik_pin.solvers.refine.pointwise`) and by the
compiled closed form (:mod:`armik_pin.solvers.closed_form.hinted`). CasADi writes the
function's C source and compiles it with the shell compiler (``cc``/``gcc``
on the ``PATH``); evaluations of an expanded ``SX`` function then cost about
1/15 of the interpreted virtual machine.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import warnings

import casadi as ca

from ..exceptions import SolverError

#: Flags every compilation here passes: IEEE arithmetic (no ``-ffast-math``), and no contraction
#: of ``a * b + c`` into a fused multiply-add (the default of some compilers where the base
#: instruction set has one, e.g. arm64), so the machine code rounds as the Python and numpy kernels.
IEEE_FLAGS = ("-ffp-contract=off",)

#: Flags of the C compiler: ``-O1`` compiles several times faster than
#: ``-O3`` for these straight-line functions and runs as fast (measured on
#: the refinement step), plus :data:`IEEE_FLAGS`.
FLAGS = ("-O1", *IEEE_FLAGS)


def have_compiler() -> bool:
    """Whether a C compiler (``cc`` or ``gcc``) is on the ``PATH``."""
    return shutil.which("cc") is not None or shutil.which("gcc") is not None


def compile_function(fun: ca.Function, jit: bool | None, what: str, flags: tuple[str, ...] = FLAGS) -> tuple[ca.Function, bool]:
    """``fun`` compiled by CasADi's JIT through the shell compiler, or as is.

    Args:
        fun: An ``SX`` function.
        jit: ``True``: compile or raise; ``False``: return ``fun``; ``None``:
            compile when a compiler is on the ``PATH``, and fall back to
            ``fun`` with a ``RuntimeWarning`` when the compilation fails.
        what: What the function is, for the messages ("the refinement function").
        flags: The C compiler's flags (default :data:`FLAGS`).

    Returns:
        ``(function, compiled)``.

    Raises:
        SolverError: ``jit=True`` and the compilation failed (the compiler's
            message is kept in ``backend_message``).
    """
    auto = jit is None
    if auto:
        jit = have_compiler()
    if not jit:
        return fun, False
    ins = fun.sx_in()
    # The C source and the shared object go to a private folder of the temporary directory
    # (CasADi's default is the working directory, which may be read-only or a user's data
    # folder). CasADi deletes them when the compiled function is destroyed (at the latest
    # when the process exits; the CLI turns SIGTERM/SIGHUP into a normal exit); what a
    # process killed outright leaves (and the empty folders) the next compilation removes.
    _remove_stale_folders()
    folder = tempfile.mkdtemp(prefix=f"{_FOLDER_PREFIX}{os.getpid()}_")
    options = {
        "jit": True,
        "compiler": "shell",
        "jit_name": "armik_jit",
        "jit_options": {"flags": list(flags), "verbose": False, "directory": folder + os.sep},
    }
    try:
        out = ca.Function(fun.name(), ins, fun.call(ins), fun.name_in(), fun.name_out(), options)
    except RuntimeError as exc:
        if auto:
            warnings.warn(f"CasADi JIT compilation of {what} failed, using it interpreted (slower): {exc}", RuntimeWarning, stacklevel=3)
            return fun, False
        raise SolverError(f"JIT compilation of {what} failed (use jit=False)", solver="casadi", backend_message=str(exc)) from None
    return out, True


#: Flags of the C compiler for :func:`compile_library` (the closed form's
#: loop over samples, run over whole recordings, where the machine code's
#: speed pays for a longer compile: in one process, interleaved, its time per
#: sample was 0.94 µs with ``-O1``, 0.81 µs with ``-O2`` and 0.72 µs with
#: ``-O2`` plus :data:`NATIVE_FLAGS`, compiling in 0.5-0.8 s each), plus
#: :data:`IEEE_FLAGS`: the loop's results are bit for bit those of the Python
#: and numpy kernels.
LIBRARY_FLAGS = ("-O2", *IEEE_FLAGS)
#: Added to :data:`LIBRARY_FLAGS` where the compiler takes them (instructions
#: of the machine it runs on, e.g. SSE4.1's rounding for ``floor``; the library
#: is built at run time on that machine and never shipped); a compiler that
#: refuses them builds with :data:`LIBRARY_FLAGS` alone.
NATIVE_FLAGS = ("-march=native",)


def compile_library(source: str, what: str, flags: tuple[str, ...] = LIBRARY_FLAGS,
                    native: tuple[str, ...] = NATIVE_FLAGS) -> str:
    """Compile C ``source`` into a shared library with the shell compiler; the library's path.

    The files go to a private folder of the temporary directory (as
    :func:`compile_function`'s); the caller loads the library and then
    removes the folder (:func:`remove_library`).

    Args:
        source: The C source (e.g. CasADi-generated code and a driver around it).
        what: What it is, for the messages.
        flags: The compiler's flags (default :data:`LIBRARY_FLAGS`).
        native: Flags tried first on top of ``flags`` (default
            :data:`NATIVE_FLAGS`; a compiler that fails with them is run
            again with ``flags`` alone; ``()``: ``flags`` only).

    Raises:
        SolverError: No compiler, or the compilation failed (its message kept in ``backend_message``).
    """
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SolverError(f"no C compiler (cc/gcc) on the PATH to compile {what}", solver="casadi")
    _remove_stale_folders()
    folder = tempfile.mkdtemp(prefix=f"{_FOLDER_PREFIX}{os.getpid()}_")
    src = os.path.join(folder, "armik_lib.c")
    lib = os.path.join(folder, "armik_lib.so")
    with open(src, "w", encoding="utf-8") as fh:
        fh.write(source)
    tries = [(*flags, *native), flags] if native else [flags]
    for attempt in tries:
        try:
            proc = subprocess.run([cc, *attempt, "-shared", "-fPIC", "-o", lib, src, "-lm"], capture_output=True, text=True)
        except OSError as exc:
            shutil.rmtree(folder, ignore_errors=True)
            raise SolverError(f"compilation of {what} failed", solver="casadi", backend_message=str(exc)) from None
        if proc.returncode == 0:
            break
    if proc.returncode != 0:
        shutil.rmtree(folder, ignore_errors=True)
        raise SolverError(f"compilation of {what} failed", solver="casadi", backend_message=proc.stderr.strip())
    return lib


def remove_library(path: str) -> None:
    """Remove the folder of a library :func:`compile_library` built (once it is loaded)."""
    shutil.rmtree(os.path.dirname(path), ignore_errors=True)


#: Name prefix of the compilation folders (followed by the process id).
_FOLDER_PREFIX = "armik_jit_"


def _remove_stale_folders() -> None:
    """Remove compilation folders of processes that no longer exist."""
    base = tempfile.gettempdir()
    try:
        names = os.listdir(base)
    except OSError:
        return
    for name in names:
        if not name.startswith(_FOLDER_PREFIX):
            continue
        pid = name[len(_FOLDER_PREFIX) :].split("_", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(os.path.join(base, name), ignore_errors=True)
        except OSError:
            pass
