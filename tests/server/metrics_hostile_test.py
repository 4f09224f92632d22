#!/usr/bin/env python3
"""The --metrics-listen endpoint under hostile or broken HTTP clients (issue 16's endpoint, issue
12's rule: bounded time and memory, the server keeps running).

Starts reacq-server (SQLite in a temporary directory, loopback, port 0 for gRPC and metrics) and,
against the metrics port:
  - garbage bytes, a request line without a version, an unknown method, a 20 KB URI, a 9 KB
    header line: each answered with a 4xx (or the connection closed) in bounded time;
  - a POST with a 1 GB Content-Length: refused (413) without the body being buffered;
  - a header flood (64 MB of header lines on one connection): the server's RSS stays within
    50 MB of its value before;
  - 8 clients that open a connection and never finish their request (slowloris): a scrape is
    still answered, within the read timeout;
  - 100 connections opened and dropped at once;
then checks that /metrics still parses, that gRPC still answers (reacqctl list), and that the
server exits 0 on SIGTERM.
What it cannot show: behaviour under a real network's packet loss, or a flood from many hosts.
  usage: metrics_hostile_test.py BUILD_DIR SOURCE_DIR
"""
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

import metrics_server  # tests/server/metrics_server.py

BUILD, SOURCE = sys.argv[1], sys.argv[2]
SERVER = f"{BUILD}/server/reacq-server"
CTL = f"{BUILD}/client/cli/reacqctl"
failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what, flush=True)
    if not condition:
        failures.append(what)


def rss_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def exchange(port, payload, timeout=10.0):
    """Sends `payload`, returns (status code or None, seconds taken) once the server answers or
    closes the connection."""
    start = time.monotonic()
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as s:
        try:
            s.sendall(payload)
        except OSError:
            pass  # the server may close while we send: that is a refusal too
        data = b""
        try:
            while b"\r\n" not in data:
                chunk = s.recv(4096)
                if not chunk:
                    break
                data += chunk
        except OSError:
            pass
    m = re.match(rb"HTTP/1\.[01] (\d{3})", data)
    return (int(m.group(1)) if m else None), time.monotonic() - start


def scrape(url, timeout=30):
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return r.status, r.read().decode("utf-8")


with tempfile.TemporaryDirectory(prefix="reacq-metrics-hostile-") as tmp:
    server, addr, url, _ = metrics_server.start(SERVER, tmp)
    try:
        mport = int(re.search(r":(\d+)/metrics", url).group(1))
        status, _ = scrape(url)
        check(status == 200, "a first scrape answers 200")
        rss0 = rss_mb(server.pid)

        cases = [
            ("garbage bytes", bytes(range(256)) * 16 + b"\r\n\r\n"),
            ("no HTTP version", b"GET /metrics\r\n\r\n"),
            ("unknown method", b"BREW /metrics HTTP/1.1\r\nHost: x\r\n\r\n"),
            ("20 KB URI", b"GET /" + b"a" * 20000 + b" HTTP/1.1\r\nHost: x\r\n\r\n"),
            ("9 KB header line", b"GET /metrics HTTP/1.1\r\nX-Big: " + b"b" * 9000 +
             b"\r\n\r\n"),
        ]
        for name, payload in cases:
            code, seconds = exchange(mport, payload)
            check((code is None or 400 <= code < 500) and seconds < 8,
                  f"{name}: refused ({code}) in {seconds:.2f} s")

        # A 1 GB body announced, 1 MB sent: refused from the header, not buffered.
        code, seconds = exchange(mport, b"POST /metrics HTTP/1.1\r\nHost: x\r\n"
                                 b"Content-Length: 1073741824\r\n\r\n" + b"z" * (1 << 20))
        check((code in (405, 413) or code is None) and seconds < 8,
              f"1 GB POST body: refused ({code}) in {seconds:.2f} s")

        # A header flood: 64 MB of 1 KB header lines on one connection, as fast as it goes.
        peak = [rss_mb(server.pid)]
        stop = threading.Event()

        def sample():
            while not stop.is_set():
                peak[0] = max(peak[0], rss_mb(server.pid))
                time.sleep(0.02)

        sampler = threading.Thread(target=sample)
        sampler.start()
        line = b"X-Flood: " + b"f" * 1000 + b"\r\n"
        start = time.monotonic()
        sent = 0
        try:
            with socket.create_connection(("127.0.0.1", mport), timeout=10) as s:
                s.sendall(b"GET /metrics HTTP/1.1\r\nHost: x\r\n")
                block = line * 1024
                while sent < 64 << 20 and time.monotonic() - start < 60:
                    s.sendall(block)
                    sent += len(block)
        except OSError:
            pass  # closed by the server: a refusal
        stop.set()
        sampler.join()
        check(peak[0] - rss0 < 50, f"header flood ({sent >> 20} MB sent in "
              f"{time.monotonic() - start:.1f} s): RSS {rss0:.0f} -> peak {peak[0]:.0f} MB")

        # Slowloris: 8 connections that send half a request and wait.
        slow = []
        for _ in range(8):
            s = socket.create_connection(("127.0.0.1", mport), timeout=30)
            s.sendall(b"GET /metrics HTTP/1.1\r\nHost: x\r\n")
            slow.append(s)
        start = time.monotonic()
        try:
            status, _ = scrape(url, timeout=30)
        except OSError as e:
            status = str(e)
        check(status == 200, f"a scrape with 8 stalled clients: {status} in "
              f"{time.monotonic() - start:.2f} s")
        for s in slow:
            s.close()

        # 100 connections opened and dropped.
        for _ in range(100):
            socket.create_connection(("127.0.0.1", mport), timeout=10).close()

        status, text = scrape(url)
        check(status == 200 and "reacq_" in text, "after all that, /metrics still answers")
        check(server.poll() is None, "the server is still running")
        r = subprocess.run([CTL, "--server", addr, "list"], capture_output=True, text=True,
                           timeout=60)
        check(r.returncode == 0, f"gRPC still answers (reacqctl list: {r.returncode})")
    finally:
        if server.poll() is None:
            server.send_signal(signal.SIGTERM)
            try:
                rc = server.wait(timeout=30)
            except subprocess.TimeoutExpired:
                server.kill()
                rc = "killed"
            check(rc == 0, f"reacq-server exits 0 on SIGTERM (got {rc})")

if failures:
    sys.exit(f"{len(failures)} check(s) failed: {failures}")
print("metrics_hostile_test: all checks passed")
