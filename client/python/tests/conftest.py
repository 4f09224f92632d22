"""A real reacq-server for the tests (REACQ_SERVER, on a free loopback port, SQLite in a
temporary directory), and the demo's frames."""
import os
import pathlib
import signal
import subprocess
import time

import pytest

import reacq

SOURCE = pathlib.Path(os.environ.get("REACQ_SOURCE_DIR", pathlib.Path(__file__).parents[3]))
SAMPLES = SOURCE / "samples"


def start_server(tmp: pathlib.Path, *extra: str):
    server = os.environ.get("REACQ_SERVER")
    if not server:
        pytest.skip("REACQ_SERVER (the reacq-server binary) is not set")
    tmp.mkdir(parents=True, exist_ok=True)
    port_file = tmp / "port"
    log = open(tmp / "server.log", "w")
    proc = subprocess.Popen([server, "--listen", "127.0.0.1:0", f"--port-file={port_file}",
                             "--db", str(tmp / "objects.db"), *extra],
                            stdout=subprocess.DEVNULL, stderr=log)
    for _ in range(400):
        if port_file.exists() and port_file.read_text().strip():
            return proc, "127.0.0.1:" + port_file.read_text().strip()
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.kill()
    raise RuntimeError("reacq-server did not start: " + (tmp / "server.log").read_text())


def stop_server(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    proc, address = start_server(tmp_path_factory.mktemp("server"))
    yield address
    stop_server(proc)


@pytest.fixture
def client(server):
    with reacq.Client(server, timeout=60) as c:
        yield c


@pytest.fixture(scope="session")
def frames(tmp_path_factory):
    """box_in_scene.png and warped copies of it (reacq-make-warps), as scripts/demo.sh streams."""
    out = tmp_path_factory.mktemp("frames")
    scene = SAMPLES / "box_in_scene.png"
    warps = os.environ.get("REACQ_MAKE_WARPS", "")
    paths = [scene]
    if warps and os.access(warps, os.X_OK):
        subprocess.run([warps, str(scene), str(out), "4"], check=True, capture_output=True)
        paths += sorted(out.glob("*.png"))
    return paths
