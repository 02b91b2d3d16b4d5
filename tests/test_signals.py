"""SIGTERM / SIGHUP / SIGKILL of ``armik-pin view`` leave no server listening; the JIT leaves no files."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from armik_pin import ArmModel, simulate_session, write_recording

REPO = Path(__file__).resolve().parents[1]


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.fixture(scope="module")
def rec_path(tmp_path_factory):
    from armik_pin import estimate, write_estimate

    path = tmp_path_factory.mktemp("sig") / "rec.csv"
    arm = ArmModel.default()
    rec = simulate_session(arm, task="reach_forward", duration=0.3, rate=30.0, seed=1)
    write_recording(rec, path)
    # the viewer reads this estimate (no estimation, no compilation in the child)
    write_estimate(estimate(arm, rec), path.with_name("est.csv"))
    return path


def _start_view(rec_path: Path, port: int) -> tuple[subprocess.Popen, int]:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-m", "armik_pin", "view", str(rec_path), "--estimate", str(rec_path.with_name("est.csv")),
         "--port", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=rec_path.parent,
    )  # fmt: skip
    deadline = time.monotonic() + 90
    for line in proc.stdout:
        if "open http" in line:
            break
        if time.monotonic() > deadline:
            break
    children = _children(proc.pid)
    assert len(children) == 1, (children, proc.poll())
    return proc, children[0]


def _gone(child: int, port: int, wait: float = 20.0) -> bool:
    # The kernel closes a dead process's sockets a little after the process is gone (the
    # listening socket's teardown is not synchronous with the exit), so poll both.
    deadline = time.monotonic() + wait
    while (_alive(child) or not _port_free(port)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return not _alive(child) and _port_free(port)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_view_stops_its_server_on_signals(rec_path, sig):
    port = _free_port()
    proc, child = _start_view(rec_path, port)
    assert not _port_free(port)
    proc.send_signal(sig)
    code = proc.wait(timeout=30)
    err = proc.stderr.read()
    assert code == 128 + sig, err
    assert f"stopped by {signal.Signals(sig).name}" in err and "Traceback" not in err
    assert _gone(child, port)


def test_server_exits_when_its_parent_is_killed():
    # SIGKILL cannot be caught: the server itself notices that its parent is gone.
    port = _free_port()
    code = (
        "from armik_pin.viz.server import ViewerServer\n"
        f"s = ViewerServer(port={port})\n"
        "print('up', flush=True)\n"
        "import time; time.sleep(120)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(REPO)))  # fmt: skip
    assert proc.stdout.readline().strip() == "up"
    (child,) = _children(proc.pid)
    proc.kill()
    proc.wait(timeout=10)
    assert _gone(child, port)


def test_jit_leaves_no_files_and_removes_those_of_dead_processes(tmp_path, monkeypatch):
    import tempfile

    import casadi as ca

    from armik_pin.solvers.jit import compile_function, have_compiler

    if not have_compiler():
        pytest.skip("no C compiler (cc/gcc) on the PATH")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    dead = tmp_path / "armik_jit_999999999_abc"  # above the kernel's pid range: no such process
    dead.mkdir()
    (dead / "armik_jit.c").write_text("/* left by a killed run */")
    live = tmp_path / f"armik_jit_{os.getppid()}_abc"
    live.mkdir()
    x = ca.SX.sym("x", 2)
    fun = ca.Function("probe", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[0] ** 2)])
    compiled, ok = compile_function(fun, True, "the probe")
    assert ok
    np.testing.assert_allclose(np.array(compiled([0.3, -1.2])), np.array(fun([0.3, -1.2])), rtol=0, atol=1e-15)
    # the dead process's folder is gone; ours holds CasADi's files until the function goes
    names = sorted(p.name for p in tmp_path.iterdir())
    ours = [n for n in names if n.startswith(f"armik_jit_{os.getpid()}_")]
    assert dead.name not in names and live.name in names and len(ours) == 1
    assert any((tmp_path / ours[0]).iterdir())
    del compiled
    import gc

    gc.collect()
    assert not any((tmp_path / ours[0]).iterdir())  # CasADi removed its files
