"""The sweep on a real Dask scheduler and worker (subprocesses on 127.0.0.1), a LocalCluster and
in one process: the same table; a worker killed mid-sweep, then resumed, to the same table."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from hcbf_qp import cli
from hcbf_qp.sweep import SweepSpec, run_sweep

DASK = str(Path(sys.executable).with_name("dask"))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def _start_worker(address: str, log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [
            DASK,
            "worker",
            address,
            "--nthreads",
            "1",
            "--no-dashboard",
            "--no-nanny",
            "--host",
            "127.0.0.1",
            "--worker-port",
            str(_free_port()),
        ],
        stdout=subprocess.DEVNULL,
        stderr=log.open("ab"),
    )


def _wait_workers(address: str, n: int) -> None:
    from distributed import Client

    with Client(address, timeout=60) as c:
        c.wait_for_workers(n, timeout=90)


@contextlib.contextmanager
def _scheduler(tmp: Path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    sched = subprocess.Popen(
        [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=(tmp / "scheduler.log").open("ab"),
    )
    try:
        yield address, sched
    finally:
        _stop(sched)


SPEC = {
    "name": "dask-test",
    "seeds": [0, 1],
    "operators": 2,
    "conditions": ["proposed", "simple_hsc"],
    "fixed": {"scenario.t_max": 3.0},
    "axes": {"law.K": [0.5, 2.0]},
}


def _csv(out: Path, name: str = "results") -> bytes:
    return (out / f"{name}.csv").read_bytes()


def test_remote_scheduler_localcluster_and_inline_give_the_same_table(tmp_path):
    import pyarrow.parquet as pq

    spec = SweepSpec.from_dict(SPEC)
    inline = run_sweep(spec, tmp_path / "inline", scheduler="inline", progress=False)
    assert inline.complete and len(inline.computed) == 4 and not inline.errors
    local = run_sweep(spec, tmp_path / "local", workers=2, progress=False)
    assert local.complete and len(local.computed) == 4
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(
        'name = "dask-test"\nseeds = [0, 1]\noperators = 2\nconditions = ["proposed", "simple_hsc"]\n'
        '[fixed]\n"scenario.t_max" = 3.0\n[axes]\n"law.K" = [0.5, 2.0]\n'
    )
    with _scheduler(tmp_path) as (address, _):
        worker = _start_worker(address, tmp_path / "worker.log")
        try:
            _wait_workers(address, 1)
            code = cli.main(
                [
                    "sweep",
                    str(spec_file),
                    "--scheduler",
                    address,
                    "--out",
                    str(tmp_path / "remote"),
                    "--no-progress",
                ]
            )
        finally:
            _stop(worker)
    assert code == 0
    ref = pq.read_table(tmp_path / "inline" / "results.parquet")
    assert ref.num_rows == 4 * 2 * 2 * 4  # points x operators x conditions x areas
    for where in ("local", "remote"):
        assert pq.read_table(tmp_path / where / "results.parquet").equals(ref), where
        assert _csv(tmp_path / where) == _csv(tmp_path / "inline"), where
        assert _csv(tmp_path / where, "differences") == _csv(tmp_path / "inline", "differences"), where
    assert (tmp_path / "remote" / "spec.toml").read_text() == spec_file.read_text()
    # the two gains are different points with different numbers (the table is not trivially equal)
    df = ref.to_pandas()
    a = df[(df["law.K"] == 0.5) & (df.condition == "proposed") & (df.area == "A")].rmse.to_numpy()
    b = df[(df["law.K"] == 2.0) & (df.condition == "proposed") & (df.area == "A")].rmse.to_numpy()
    assert (a != b).any()


def test_worker_killed_mid_sweep_then_resumed_to_the_same_table(tmp_path):
    spec_doc = dict(SPEC, seeds=[0, 1, 2, 3], axes={"law.K": [0.5, 1.0, 2.0]})  # 12 points
    spec = SweepSpec.from_dict(spec_doc)
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(
        'name = "kill"\nseeds = [0, 1, 2, 3]\noperators = 2\nconditions = ["proposed", "simple_hsc"]\n'
        '[fixed]\n"scenario.t_max" = 3.0\n[axes]\n"law.K" = [0.5, 1.0, 2.0]\n'
    )
    out = tmp_path / "out"
    points_dir = out / "points"
    with _scheduler(tmp_path) as (address, _):
        worker = _start_worker(address, tmp_path / "worker.log")
        client = None
        try:
            _wait_workers(address, 1)
            env = dict(os.environ)
            client = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "hcbf_qp.cli",
                    "sweep",
                    str(spec_file),
                    "--scheduler",
                    address,
                    "--out",
                    str(out),
                    "--no-progress",
                ],
                stdout=subprocess.DEVNULL,
                stderr=(tmp_path / "client.log").open("ab"),
                env=env,
            )
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                n = len(list(points_dir.glob("*.json"))) if points_dir.is_dir() else 0
                if n >= 2 or client.poll() is not None:
                    break
                time.sleep(0.05)
            worker.send_signal(signal.SIGKILL)
            worker.wait(10)
            time.sleep(0.5)  # whatever the client still receives, it writes whole
            client.send_signal(signal.SIGKILL)
            client.wait(10)
            done_before = {p.stem for p in points_dir.glob("*.json")}
            assert 2 <= len(done_before) < 12, "the kill did not land mid-sweep"
            worker = _start_worker(address, tmp_path / "worker2.log")
            _wait_workers(address, 1)
            resumed = run_sweep(spec, out, scheduler=address, progress=False)
        finally:
            _stop(worker)
            if client is not None:
                _stop(client)
    assert resumed.complete and not resumed.lost and not resumed.errors
    assert set(resumed.skipped) == done_before  # nothing finished was lost or run again
    assert len(resumed.computed) == 12 - len(done_before)
    ref = run_sweep(spec, tmp_path / "ref", scheduler="inline", progress=False)
    assert _csv(out) == _csv(tmp_path / "ref")
    assert _csv(out, "differences") == _csv(tmp_path / "ref", "differences")
    assert ref.results.equals(resumed.results)
