"""The viewer server: what it listens on, what it serves (only the replay), errors."""

import errno
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

from atrias_pin.viz.errors import PortInUseError, VizError
from atrias_pin.viz.server import ViewerServer, access_instructions, start_server
from atrias_pin.viz.synthetic import write_synthetic_run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, robot):
    return write_synthetic_run(tmp_path_factory.mktemp("viz_server") / "run", robot, duration=1.0,
                               rate=200.0)


@pytest.fixture(scope="module")
def server(run_dir):
    srv = start_server(run_dir, port=0, fps=10)
    yield srv
    srv.close()


def _listening(port: int) -> set[str]:
    """Local addresses in LISTEN state on ``port``, from /proc/net/tcp and tcp6."""
    found = set()
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        if not os.path.exists(table):
            continue
        with open(table) as fh:
            next(fh)
            for line in fh:
                fields = line.split()
                address, port_hex = fields[1].split(":")
                if int(port_hex, 16) == port and fields[3] == "0A":  # 0A: TCP_LISTEN
                    raw = bytes.fromhex(address)
                    if width == 8:
                        found.add(socket.inet_ntop(socket.AF_INET, raw[::-1]))
                    else:
                        words = b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
                        found.add(socket.inet_ntop(socket.AF_INET6, words))
    return found


def _non_loopback_address() -> str | None:
    candidates = []
    try:
        candidates.append(socket.gethostbyname(socket.gethostname()))
    except OSError:
        pass
    try:  # the address of the default route's interface (UDP connect sends nothing)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("10.255.255.255", 1))
            candidates.append(s.getsockname()[0])
    except OSError:
        pass
    try:
        out = subprocess.run(["ip", "-4", "-o", "addr"], capture_output=True, text=True, timeout=5)
        candidates += [w.split("/")[0] for line in out.stdout.splitlines()
                       for i, w in enumerate(line.split()) if line.split()[i - 1] == "inet"]
    except (OSError, subprocess.SubprocessError):
        pass
    return next((a for a in candidates if a and not a.startswith("127.") and a != "0.0.0.0"), None)


def _raw_get(port: int, target: str) -> int:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n".encode())
        reply = b""
        while chunk := s.recv(65536):
            reply += chunk
    return int(reply.split(b" ", 2)[1])


def test_listens_on_loopback_only(server):
    assert _listening(server.port) == {"127.0.0.1"}
    address = _non_loopback_address()
    if address is None:
        pytest.skip("this machine has no non-loopback IPv4 address to try")
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection((address, server.port), timeout=3).close()


def test_serves_the_replay_page(server, run_dir):
    with urllib.request.urlopen(server.url, timeout=10) as resp:
        page = resp.read().decode()
        assert resp.status == 200 and resp.headers["Content-Type"].startswith("text/html")
        assert "connect-src 'none'" in resp.headers["Content-Security-Policy"]
    assert "new MeshCat.Viewer" in page and run_dir.name in page
    with urllib.request.urlopen(server.url + "index.html?t=1", timeout=10) as resp:
        assert resp.read().decode() == page


@pytest.mark.parametrize("target", [
    "/../metadata.json", "/%2e%2e/metadata.json", "/..%2fmetadata.json", "../metadata.json",
    "/metadata.json", "/log.parquet", "/animation.html", "/static/", "/index.html/..",
    "//etc/passwd", "/./", "/favicon.ico", "/" + "a" * 300,
])
def test_nothing_else_is_served(server, target):
    assert _raw_get(server.port, target) == 404


def test_only_get_and_head(server):
    with socket.create_connection(("127.0.0.1", server.port), timeout=5) as s:
        s.sendall(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")
        assert s.recv(64).split(b" ")[1] == b"405"
    req = urllib.request.Request(server.url, method="HEAD")
    with urllib.request.urlopen(req, timeout=5) as resp:
        assert resp.status == 200 and resp.read() == b"" and int(resp.headers["Content-Length"]) > 1e5


def test_a_port_in_use_is_a_named_error():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        with pytest.raises(PortInUseError, match=f"port {port} on 127.0.0.1 is already in use"):
            ViewerServer({"/": (b"x", "text/plain")}, "127.0.0.1", port)
    with pytest.raises(VizError, match="host = '203.0.113.7': not an address of this machine"):
        ViewerServer({"/": (b"x", "text/plain")}, "203.0.113.7", 0)
    with pytest.raises(VizError, match=r"port = 70000: must be an integer in \[0, 65535\]"):
        ViewerServer({}, "127.0.0.1", 70000)


def test_instructions_give_the_url_and_the_ssh_tunnel():
    text = access_instructions("127.0.0.1", 7000, "runs/flat")
    assert "http://127.0.0.1:7000/" in text
    assert "ssh -N -L 7000:127.0.0.1:7000 user@" in text
    wide = access_instructions("0.0.0.0", 7001)
    assert "Warning" in wide and "anyone who can reach this machine on port 7001" in wide


def _default_sigint():
    """In the child, before exec: SIGINT back to its default, so that Python installs its Ctrl-C
    handler even when this test runs with SIGINT ignored (a shell's `cmd &` without job control,
    nohup), which the child would otherwise inherit."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_serve_command_prints_the_url_and_stops_on_ctrl_c(run_dir):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-m", "atrias_pin.viz.cli", "view", str(run_dir), "--serve", "--port",
         str(port), "--fps", "10"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_default_sigint)
    try:
        first = proc.stdout.readline()
        assert f"http://127.0.0.1:{port}/" in first, (first, proc.stderr.read() if proc.poll() else "")
        rest = "".join(proc.stdout.readline() for _ in range(3))
        assert f"ssh -N -L {port}:127.0.0.1:{port}" in rest
        assert _listening(port) == {"127.0.0.1"}
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as resp:
            assert resp.status == 200
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
        assert "Traceback" not in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    deadline = time.monotonic() + 5
    while _listening(port) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _listening(port)
