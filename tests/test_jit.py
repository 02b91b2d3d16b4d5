"""``armik_pin.solvers.jit.compile_library``: its flag fallback and its error without a compiler.

Apart from the compiled kernels' tests (which skip as a whole without a C
compiler) so that the no-compiler test runs on every machine.
"""

from __future__ import annotations

import pytest

from armik_pin.exceptions import SolverError
from armik_pin.solvers.jit import have_compiler

_SOURCE = "double armik_twice(double x) { return 2.0 * x; }\n"


def _twice(path):
    import ctypes

    lib = ctypes.CDLL(path)
    lib.armik_twice.restype = ctypes.c_double
    lib.armik_twice.argtypes = [ctypes.c_double]
    return lib.armik_twice(1.25)


@pytest.mark.skipif(not have_compiler(), reason="no C compiler (cc/gcc) on the PATH: this test compiles a library")
def test_library_flags_a_compiler_refuses_fall_back_to_the_portable_ones():
    from armik_pin.solvers.jit import compile_library, remove_library

    # a "native" flag no compiler knows: the library is built with the portable flags alone
    path = compile_library(_SOURCE, "a test library", native=("-fno-such-flag-armik",))
    try:
        assert _twice(path) == 2.5
    finally:
        remove_library(path)
    # the portable flags refused as well: our error, with the compiler's message
    with pytest.raises(SolverError, match="compilation of a test library failed") as info:
        compile_library(_SOURCE, "a test library", flags=("-fno-such-flag-armik",), native=())
    assert "no-such-flag-armik" in info.value.backend_message


def test_library_without_a_compiler_is_our_error(monkeypatch):
    """The other side of the test above, on any machine: no cc/gcc on the PATH gives our error naming what."""
    from armik_pin.solvers import jit

    monkeypatch.setattr(jit.shutil, "which", lambda name: None)
    with pytest.raises(SolverError, match="no C compiler .* to compile a test library"):
        jit.compile_library(_SOURCE, "a test library")
