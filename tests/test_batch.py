"""`gnssins batch` on real Dask components: a scheduler and two workers started as
separate processes (`dask scheduler`, `dask worker`, on 127.0.0.1), against the default
local cluster; a worker killed while it runs a flight; a corrupt recording; resuming.
Every process here is bounded in time and stopped by the fixtures."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gnssins.sim import SimConfig, simulate, write_simulation

DASK = Path(sys.executable).parent / "dask"
LOCAL = ("--host", "127.0.0.1", "--no-dashboard")
#: One thread, no nanny (a killed worker stays dead), named.
WORKER = ("--nthreads", "1", "--no-nanny", "--name")
#: Longest wait for a cluster to come up, a batch to finish (s).
START_S, BATCH_S = 60.0, 300.0


def gnssins(*args, timeout=BATCH_S):
    return subprocess.run(
        [sys.executable, "-m", "gnssins", *args], capture_output=True, text=True, timeout=timeout
    )


def flight(d: Path, name: str, seed: int, duration: float, rate: float) -> Path:
    """A simulated flight in ``d/name`` with its config ``d/name/name.toml`` (report
    off: the batch is about the engine)."""
    sim = simulate(SimConfig(duration_s=duration, rest_s=60.0, imu_rate_hz=rate, seed=seed))
    f = d / name
    write_simulation(sim, f, imu_format="npz", truth_rate_hz=None)
    text = (f / "process.toml").read_text().replace("report = true", "report = false")
    (f / f"{name}.toml").write_text(text)
    return f / f"{name}.toml"


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """Three short flights and one whose IMU file is cut in half."""
    d = tmp_path_factory.mktemp("flights")
    good = [flight(d, f"f{i}", seed=i, duration=400.0, rate=100.0) for i in (1, 2, 3)]
    bad = d / "broken"
    bad.mkdir()
    src = good[0].parent
    (bad / "gnss.pos").write_bytes((src / "gnss.pos").read_bytes())
    data = (src / "imu.npz").read_bytes()
    (bad / "imu.npz").write_bytes(data[: len(data) // 2])
    (bad / "broken.toml").write_text(good[0].read_text())
    return good, bad / "broken.toml"


class Cluster:
    """`dask scheduler` and named `dask worker` processes on 127.0.0.1."""

    def __init__(self, folder: Path, workers: int) -> None:
        self.file = folder / "scheduler.json"
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = []
        self._start(
            "scheduler",
            [str(DASK), "scheduler", *LOCAL, "--port", "0", "--scheduler-file", str(self.file)],
            folder,
        )
        t0 = time.monotonic()
        while not self.file.is_file():
            assert time.monotonic() - t0 < START_S, "the scheduler did not start"
            time.sleep(0.1)
        self.address = json.loads(self.file.read_text())["address"]
        for i in range(workers):
            name = f"w{i + 1}"
            self._start(
                name,
                [str(DASK), "worker", *LOCAL, "--scheduler-file", str(self.file), *WORKER, name],
                folder,
            )
        with self.client() as c:
            c.wait_for_workers(workers, timeout=START_S)

    def _start(self, name: str, cmd: list[str], folder: Path) -> None:
        log = (folder / f"{name}.log").open("w")
        self.logs.append(log)
        self.procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)

    def client(self):
        from distributed import Client

        return Client(self.address, timeout="30s")

    def stop(self) -> None:
        # The workers first: a worker told to stop while its scheduler goes away at the
        # same moment can wait in its own closing until it is killed (20 s each).
        workers = [p for n, p in self.procs.items() if n != "scheduler"]
        for group in (workers, [self.procs["scheduler"]]):
            for p in group:
                if p.poll() is None:
                    p.terminate()
            for p in group:
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
        for log in self.logs:
            log.close()


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path, workers=2)
    try:
        yield c
    finally:
        c.stop()


def rows(folder: Path) -> dict[str, dict]:
    return {r["flight"]: r for r in json.loads((folder / "results.json").read_text())}


def products(folder: Path) -> dict[str, bytes]:
    """The products that do not carry timings."""
    names = ("trajectory.csv", "forward.csv", "reverse.csv", "trajectory.sbet", "trajectory.smrmsg")
    return {n: (folder / n).read_bytes() for n in names}


def no_leftovers(folder: Path) -> None:
    hidden = [p.name for p in folder.iterdir() if p.name.startswith(".")]
    assert hidden == [], hidden


def test_scheduler_and_local_cluster_give_the_same_outputs(flights, cluster, tmp_path):
    good, bad = flights
    configs = [str(c) for c in [*good, bad]]
    r = gnssins(
        "batch", *configs, "--out-root", str(tmp_path / "remote"), "--scheduler", cluster.address
    )
    assert r.returncode == 1, r.stderr  # the corrupt recording
    # Its own one line names the file; the others completed.
    lines = [s for s in r.stderr.splitlines() if "broken" in s]
    assert len(lines) == 1 and "imu.npz" in lines[0], r.stderr
    remote = rows(tmp_path / "remote")
    assert [remote[f"f{i}"]["status"] for i in (1, 2, 3)] == ["ok"] * 3
    assert remote["broken"]["status"] == "failed" and "imu.npz" in remote["broken"]["message"]
    assert all(remote[f"f{i}"]["gnss_used"] > 0 for i in (1, 2, 3))
    csv = (tmp_path / "remote" / "results.csv").read_text().splitlines()
    assert csv[0].startswith("flight,status,verdict,gnss_used,gnss_rejected,separation_rms_m")
    assert len(csv) == 5
    r = gnssins("batch", *configs, "--out-root", str(tmp_path / "local"), "--workers", "2", "-q")
    assert r.returncode == 1
    for i in (1, 2, 3):
        a, b = tmp_path / "remote" / f"f{i}", tmp_path / "local" / f"f{i}"
        assert products(a) == products(b), f"f{i}"
    for d in ("remote", "local"):
        no_leftovers(tmp_path / d)
        assert not (tmp_path / d / "broken").exists()


def test_a_rerun_skips_finished_flights_and_redoes_changed_ones(flights, tmp_path):
    good, _ = flights
    configs = [str(c) for c in good]
    out = tmp_path / "season"
    r = gnssins("batch", *configs, "--out-root", str(out), "--workers", "2", "-q")
    assert r.returncode == 0, r.stderr
    first = rows(out)
    r = gnssins("batch", *configs, "--out-root", str(out), "--workers", "2", "-q")
    assert r.returncode == 0, r.stderr
    again = rows(out)
    assert all(again[n]["status"] == "done earlier" for n in again)
    assert all(again[n]["gnss_used"] == first[n]["gnss_used"] for n in again)
    # A changed config (same values, one comment more) is a new content hash.
    good[1].write_text(good[1].read_text() + "# changed\n")
    r = gnssins("batch", *configs, "--out-root", str(out), "--workers", "2", "-q")
    assert r.returncode == 0, r.stderr
    third = rows(out)
    assert third["f2"]["status"] == "ok"
    assert third["f1"]["status"] == third["f3"]["status"] == "done earlier"


def test_a_killed_worker_s_flight_is_retried_elsewhere(cluster, tmp_path):
    """Two flights of 20 min at 200 Hz (a few seconds each); the worker running one is
    killed (SIGKILL) mid-run: the flight completes on the other worker, byte for byte as
    a clean run, and no staging folder remains."""
    configs = [
        flight(tmp_path, f"long{i}", seed=10 + i, duration=1200.0, rate=200.0) for i in (1, 2)
    ]
    out = tmp_path / "season"
    args = ("--out-root", str(out), "--scheduler", cluster.address, "-q")
    batch = subprocess.Popen(
        [sys.executable, "-m", "gnssins", "batch", *map(str, configs), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with cluster.client() as c:
            victim = None
            t0 = time.monotonic()
            while victim is None:
                assert time.monotonic() - t0 < START_S, "no flight started"
                busy = [(a, keys) for a, keys in c.processing().items() if keys]
                if busy:
                    victim = c.scheduler_info()["workers"][busy[0][0]]["name"]
                    # The key is gnssins-flight-<name>-<digest>.
                    name = busy[0][1][0].split("-")[2]
                time.sleep(0.05)
            # Inside the flight: once its products are being written in their staging
            # folder, and before the flight is done (a flight that ends before the kill
            # leaves the scheduler to recompute a lost result after the batch, which is
            # not what this tests).
            while not any(out.glob(f"..{name}.batch-*")):
                assert time.monotonic() - t0 < START_S, "the flight wrote nothing"
                time.sleep(0.02)
            assert not (out / name).exists(), "the flight ended before the kill"
            os.kill(cluster.procs[victim].pid, signal.SIGKILL)
        _, stderr = batch.communicate(timeout=BATCH_S)
    finally:
        if batch.poll() is None:
            batch.kill()
    assert batch.returncode == 0, stderr
    # SIGKILL is delivered asynchronously: the batch can end before the victim is gone.
    assert cluster.procs[victim].wait(timeout=10) == -signal.SIGKILL
    got = rows(out)
    assert [got[f"long{i}"]["status"] for i in (1, 2)] == ["ok", "ok"]
    no_leftovers(out)
    for i in (1, 2):
        clean = tmp_path / f"clean{i}"
        r = gnssins("process", str(configs[i - 1]), "--out", str(clean), "-q")
        assert r.returncode == 0, r.stderr
        assert products(out / f"long{i}") == products(clean), f"long{i}"


def test_bad_input_is_one_line_each(flights, tmp_path):
    good, _ = flights
    # A config that does not exist is its flight's failure; the other flight completes.
    r = gnssins(
        "batch", str(tmp_path / "nope.toml"), str(good[0]), "--out-root", str(tmp_path / "a"), "-q"
    )
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [
        f"gnssins batch: nope: {tmp_path / 'nope.toml'}: no such file"
    ]
    got = rows(tmp_path / "a")
    assert got["nope"]["status"] == "failed" and got["f1"]["status"] in ("ok", "done earlier")
    # Two configs with one file name cannot share --out-root.
    r = gnssins("batch", str(good[0]), str(good[0]), "--out-root", str(tmp_path / "b"), "-q")
    assert (
        r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1 and "writes into" in r.stderr
    )
    # No scheduler at the address: one line, nothing written.
    r = gnssins(
        "batch",
        str(good[0]),
        "--out-root",
        str(tmp_path / "c"),
        "--scheduler",
        "tcp://127.0.0.1:9",
        "-q",
    )
    assert r.returncode == 1 and "cannot connect" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "c").exists()
    # A flight the simulator refuses: montecarlo says so once.
    r = gnssins(
        "montecarlo", "--runs", "3", "--duration", "10", "--out", str(tmp_path / "mc"), "-q"
    )
    assert r.returncode == 1 and r.stderr.count("too short") == 1, r.stderr
    assert not (tmp_path / "mc").exists()
