"""Issue 29, item 9: ``--executor dask --scheduler`` to a port that is no Dask scheduler.

One that accepts and says nothing hung the sweep for good; one that sends a
banner gave a traceback (its bytes read as a frame size: ``Unable to allocate
2.82 EiB``).  Both are a one-line error within the connect timeout, exit 2.
Local servers on 127.0.0.1 only.
"""

import socket
import subprocess
import sys
import threading

import pytest

pytest.importorskip("distributed")


class _Server:
    """A TCP server on 127.0.0.1 that accepts connections and sends ``banner`` (b"": nothing)."""

    def __init__(self, banner: bytes):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.banner, self.conns = banner, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)          # kept open: the peer sees no end of file
            if self.banner:
                conn.sendall(self.banner)

    def close(self):
        self.sock.close()
        for c in self.conns:
            c.close()


@pytest.fixture
def server(request):
    srv = _Server(request.param)
    yield srv
    srv.close()


def _sweep(port, tmp_path):
    return subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", "--duration", "0.1", "--executor", "dask",
                           "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("server", [b""], indirect=True)
def test_a_port_that_says_nothing_is_refused_within_the_connect_timeout(server, tmp_path):
    res = _sweep(server.port, tmp_path)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == (f"lbkan-fmu: error: --scheduler tcp://127.0.0.1:{server.port}: no Dask handshake "
                                  f"within 5 s (the port accepts connections but sends nothing; is it a Dask "
                                  f"scheduler?)")


@pytest.mark.parametrize("server", [b"SSH-2.0-OpenSSH_9.2p1 Debian-2\r\n"], indirect=True)
def test_a_port_that_sends_a_banner_is_refused_in_one_line(server, tmp_path):
    res = _sweep(server.port, tmp_path)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == (f"lbkan-fmu: error: --scheduler tcp://127.0.0.1:{server.port}: does not speak the "
                                  f"Dask protocol (it sent b'SSH-2.0-'...; is it a Dask scheduler?)")
    assert "Traceback" not in res.stderr
