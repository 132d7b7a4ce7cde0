"""Shared test helpers: free loopback ports, waits with deadlines, child processes.

- `peer_buses`: two connected peer buses on loopback.
- `wait_until` polls a predicate until it holds or a deadline passes; `wait_matched`
  waits until a Zenoh publisher on a key has a matching subscriber.
- `ChildProcess` runs a test peer or ``python -m agents ...`` with its output read by
  threads; the `spawn` fixture starts them and stops every one by pid at teardown, and
  the autouse `no_child_left_running` check fails a test that leaves a child running.
- `short_paper`: paper_circle with another duration and seed; `spd_matrix`: a seeded
  symmetric positive-definite matrix (covariances fed to encoders); `make_fix`,
  `make_state`, `make_scan`, `make_health`: valid wire messages; `flight_imu` and
  `ekf_on_truth`: a seeded IMU stream along a trajectory and a filter started on its truth;
  `euler_jacobian_fd`: Euler angles' Jacobian by finite differences.
"""

from __future__ import annotations

import collections
import json
import math
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import zenoh
from hypothesis import settings

from swarm_relnav.wire import Health, NavState, RelativeFix, Scan

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "configs" / "scenarios" / "paper_circle.toml"
POLL_S = 0.01
#: argv prefix of the command line run from this checkout (not an installed console script).
AGENTS = [sys.executable, "-m", "agents"]
MAVLINK_PEERS = Path(__file__).parent / "mavlink_peers"
#: The line an agent process prints when it starts: id, role, epoch, its source, speed.
AGENT_START_RE = re.compile(r"agent (\S+) \((\w+)\) epoch ([0-9.]+) \((.+)\) speed (\S+)")


# No per-example wall-clock deadline: on a shared two-core machine it measures the load.
settings.register_profile("relnav", deadline=None)
settings.load_profile("relnav")


def pytest_sessionstart(session) -> None:
    """Compile (clean checkout) or load the laser kernels once, before any test starts.

    The cache lands beside the modules, so agent processes that tests start later
    load it instead of each compiling for tens of seconds inside a test's timeout.
    """
    from swarm_relnav.laser import ScanGeometry
    from swarm_relnav.laser.warmup import warm_up

    warm_up(ScanGeometry.paper())


# ------------------------------------------------------------------------------ ports
def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def tcp_port() -> int:
    return free_tcp_port()


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()


@pytest.fixture
def peer_buses():
    """Two peer buses on loopback: a listens on a free port, b connects to it (and listens)."""
    from swarm_relnav.bus import RelnavBus, zenoh_config

    port = free_tcp_port()
    a = RelnavBus.open(zenoh_config("peer", listen=[f"tcp/127.0.0.1:{port}"]))
    b = RelnavBus.open(zenoh_config("peer", connect=[f"tcp/127.0.0.1:{port}"],
                                    listen=[f"tcp/127.0.0.1:{free_tcp_port()}"]))
    try:
        yield a, b
    finally:
        b.close()
        a.close()


# ------------------------------------------------------------------------------ waits
def wait_until(predicate: Callable[[], object], timeout_s: float, what: str):
    """Poll ``predicate`` every 10 ms until it returns a truthy value; return that value.

    Raises AssertionError naming ``what`` when ``timeout_s`` (wall, s) passes first.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(POLL_S)


def wait_matched(publisher: zenoh.Publisher, timeout_s: float = 10.0) -> None:
    """Wait until ``publisher`` has a matching subscriber (Zenoh matching status)."""
    wait_until(lambda: publisher.matching_status.matching, timeout_s,
               f"a subscriber matching {publisher.key_expr}")


# -------------------------------------------------------------------------- processes
class ChildProcess:
    """A child process on loopback whose stdout lines and stderr tail are read by threads.

    ``argv`` runs in ``cwd`` with the repository on PYTHONPATH and unbuffered output.
    Every wait has a deadline; on a timeout the process is killed and the error shows its
    stderr.
    """

    def __init__(self, argv: list[str], cwd: Path = REPO) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": os.pathsep.join(
            [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])])}
        self.p = subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.seen: list[str] = []
        self._stderr: collections.deque[str] = collections.deque(maxlen=40)
        self._readers = [threading.Thread(target=self._read_stdout, daemon=True),
                         threading.Thread(target=self._read_stderr, daemon=True)]
        for th in self._readers:
            th.start()

    @property
    def pid(self) -> int:
        return self.p.pid

    def _read_stdout(self) -> None:
        for line in self.p.stdout:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def _read_stderr(self) -> None:
        for line in self.p.stderr:
            self._stderr.append(line)

    def stderr_tail(self) -> str:
        return "".join(self._stderr)

    def _fail(self, what: str) -> AssertionError:
        self.kill()
        for th in self._readers:
            th.join(timeout=2.0)
        return AssertionError(f"{what} from {self.p.args}; stdout {self.seen[-20:]}, "
                              f"stderr {self.stderr_tail()[-2000:]}")

    def line(self, timeout_s: float = 20.0) -> str:
        """The next stdout line, waiting at most ``timeout_s``."""
        try:
            line = self.lines.get(timeout=timeout_s)
        except queue.Empty:
            raise self._fail(f"no output in {timeout_s:g} s") from None
        if line is None:
            self.lines.put(None)
            raise self._fail("end of output")
        self.seen.append(line)
        return line

    def expect(self, pattern: str, timeout_s: float = 20.0) -> re.Match:
        """The first stdout line from now on matching ``pattern``, within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                line = self.line(max(0.0, deadline - time.monotonic()))
            except AssertionError as exc:
                raise AssertionError(f"no line matching {pattern!r}: {exc}") from None
            m = re.search(pattern, line)
            if m:
                return m

    def rest(self, timeout_s: float = 30.0) -> list[str]:
        """Every remaining stdout line, waiting at most ``timeout_s`` for the end."""
        deadline = time.monotonic() + timeout_s
        out = []
        while True:
            try:
                line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise self._fail(f"output not closed in {timeout_s:g} s") from None
            if line is None:
                self.lines.put(None)
                return out
            self.seen.append(line)
            out.append(line)

    def send_signal(self, sig: int) -> None:
        if self.p.poll() is None:
            os.kill(self.pid, sig)

    def wait(self, timeout_s: float) -> int:
        """Exit status, waiting at most ``timeout_s``; killed and an error after that."""
        try:
            return self.p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            raise self._fail(f"still running after {timeout_s:g} s") from None

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 10.0) -> int:
        """Send ``sig`` and return the exit status (killed and an error if it ignores it)."""
        self.send_signal(sig)
        return self.wait(timeout_s)

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait()

    def close(self) -> None:
        """Kill if running, reap, close the pipes."""
        self.kill()
        for th in self._readers:
            th.join(timeout=2.0)
        self.p.stdout.close()
        self.p.stderr.close()

    def __enter__(self) -> ChildProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextmanager
def mavlink_peer(script: str, *args: str) -> Iterator[ChildProcess]:
    """Start a `tests/mavlink_peers` script, wait for its ready line, yield it (then killed
    if still running)."""
    with ChildProcess([sys.executable, str(MAVLINK_PEERS / script), *args]) as proc:
        assert json.loads(proc.line()) == {"ready": True}, proc.stderr_tail()
        yield proc


def peer_report(proc: ChildProcess, timeout_s: float = 30.0) -> dict:
    """The peer's last line (its JSON report), once it has ended by itself with status 0."""
    lines = proc.rest(timeout_s)
    assert proc.wait(5.0) == 0, proc.stderr_tail()
    return json.loads(lines[-1])


def mavlink_received(sock: socket.socket, parser, window_s: float) -> list[tuple[float, object]]:
    """(arrival time, message) of every MAVLink message ``parser`` (a pymavlink
    ``MAVLink``) decodes from datagrams on ``sock`` within ``window_s`` wall s (monotonic)."""
    out = []
    timeout_s = sock.gettimeout()
    sock.settimeout(0.05)
    t_end = time.monotonic() + window_s
    try:
        while time.monotonic() < t_end:
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            t_rx = time.monotonic()
            out += [(t_rx, m) for m in parser.parse_buffer(data) or []]
    finally:
        sock.settimeout(timeout_s)
    return out


@pytest.fixture
def spawn() -> Iterator[Callable[[list[str]], ChildProcess]]:
    """Start `ChildProcess` es; at teardown every one still running is killed by pid."""
    started: list[ChildProcess] = []

    def start(argv: list[str]) -> ChildProcess:
        proc = ChildProcess(argv)
        started.append(proc)
        return proc

    yield start
    for proc in reversed(started):
        proc.close()


def _running_children() -> list[tuple[int, str]]:
    """(pid, command) of this process's children that are not zombies (Linux /proc)."""
    me, out = os.getpid(), []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        state, ppid = stat[stat.rindex(")") + 2:].split()[:2]
        if int(ppid) == me and state != "Z":
            out.append((int(entry), cmd.strip()))
    return out


#: multiprocessing's own servers: started once per interpreter (the campaign's local engine
#: forks its runs from a forkserver) and stopped when the interpreter exits.
_INTERPRETER_HELPERS = ("from multiprocessing.forkserver import main",
                        "from multiprocessing.resource_tracker import main")


@pytest.fixture(autouse=True)
def no_child_left_running() -> Iterator[None]:
    """Fail a test that leaves a child process running; kill those by pid."""
    before = {pid for pid, _ in _running_children()}
    yield
    left = [(pid, cmd) for pid, cmd in _running_children()
            if pid not in before and not any(h in cmd for h in _INTERPRETER_HELPERS)]
    for pid, _ in left:
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
    assert not left, f"test left child processes running: {left}"


# -------------------------------------------------------------------------- factories
def short_paper(tmp_path: Path, duration_s: float, seed: int) -> Path:
    """paper_circle with another duration and seed (the flight is shaped to the duration)."""
    text = PAPER.read_text(encoding="utf-8")
    text, n1 = re.subn(r"^duration_s = .*$", f"duration_s = {duration_s}", text, flags=re.M)
    text, n2 = re.subn(r"^seed = .*$", f"seed = {seed}", text, flags=re.M)
    assert n1 == n2 == 1
    path = tmp_path / f"paper_{duration_s:g}s.toml"
    path.write_text(text, encoding="utf-8")
    return path


def spd_matrix(seed: int, scale: float) -> np.ndarray:
    """A seeded symmetric positive-definite 3x3 matrix, ``scale (A A^T + 0.5 I)``."""
    a = np.random.default_rng(seed).normal(size=(3, 3))
    return scale * (a @ a.T + 0.5 * np.eye(3))


def euler_jacobian_fd(C_nb: np.ndarray, h_rad: float = 1e-6) -> np.ndarray:
    """d(roll, pitch, yaw) / d(rotation vector in n) at ``C_nb`` (3x3), by central
    differences of scipy's z-y-x angles (independent of the library's rotation code)."""
    from scipy.spatial.transform import Rotation

    J = np.empty((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = h_rad
        plus, minus = (Rotation.from_matrix(Rotation.from_rotvec(s * d).as_matrix() @ C_nb)
                       .as_euler("ZYX")[::-1] for s in (1.0, -1.0))
        J[:, k] = (plus - minus) / (2.0 * h_rad)
    return J


def flight_imu(spec, traj, origin, duration_s: float, seed: int) -> tuple[np.ndarray, ...]:
    """IMU samples of ``traj`` at ``spec.rate_hz`` over (0, ``duration_s``], corrupted
    by ``spec``'s error model seeded with ``seed``: ``t`` (N,) s, ``w_ib_b``, ``f_b`` (N, 3)."""
    from swarm_relnav.imu import ImuErrorModel, ideal_imu_batch

    t = np.arange(1, int(round(duration_s * spec.rate_hz)) + 1) / spec.rate_hz
    w, f = ideal_imu_batch(traj, origin, t)
    w_ib_b, f_b = ImuErrorModel(spec, np.random.default_rng(seed)).corrupt_batch(t, w, f)
    return t, w_ib_b, f_b


def ekf_on_truth(spec, origin, traj):
    """An `InsEkf` started at t = 0 on ``traj``'s truth (0.1 m, 0.05 m/s, 0.005 rad std)."""
    from swarm_relnav.ekf import InsEkf
    from swarm_relnav.rotation import dcm_to_quat

    ekf = InsEkf(spec, origin)
    ekf.initialize(0.0, traj.p_n(0.0), traj.v_n(0.0), dcm_to_quat(traj.C_nb(0.0)),
                   pos_std_m=0.1, vel_std_m_s=0.05, att_std_rad=0.005)
    return ekf


# ---------------------------------------------------------------------- wire messages
def make_fix(**kw) -> RelativeFix:
    """A valid laser `RelativeFix`; keyword arguments replace fields."""
    args = dict(src="ugv1", seq=7, t=12.345678901234567, kind="laser", target="uav1",
                p_n=np.array([8.0, 0.1, -5.0]), cov_n=np.diag([0.01, 0.02, 0.03]),
                rel_g=np.array([8.0, 0.1, -4.5]), obs_p_n=np.array([0.0, 0.0, -0.5]),
                n_rays=14, n_scans=3, quality=0.8, method="centroid")
    args.update(kw)
    return RelativeFix(**args)


def make_state(**kw) -> NavState:
    """A valid UAV `NavState`; keyword arguments replace fields."""
    q = np.array([0.9, 0.1, -0.2, 0.3])
    args = dict(src="uav1", seq=0, t=1.0, role="uav", p_n=[1.0, 2.0, -3.0], v_n=[5.0, 0.0, 0.1],
                q_nb=q / np.linalg.norm(q), pos_std_m=[0.2, 0.2, 0.4], aiding="radio")
    args.update(kw)
    return NavState(**args)


def make_scan(**kw) -> Scan:
    """A valid 1080-ray `Scan` (the largest sequence number); keyword arguments replace fields."""
    args = dict(src="ugv1", seq=2**64 - 1, t=3.0, ranges_mm=np.arange(1080, dtype="<u2").tobytes(),
                theta1_rad=-math.pi / 4, dtheta_rad=math.radians(0.25), phi_s_rad=0.5)
    args.update(kw)
    return Scan(**args)


def make_health(**kw) -> Health:
    """A valid `Health`; keyword arguments replace fields."""
    args = dict(src="beacon1", seq=5, t=4.0, subsystems={"radio": "ok", "imu": "degraded"})
    args.update(kw)
    return Health(**args)
