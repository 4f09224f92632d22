"""Starts a reacq-server with --metrics-listen for the metrics tests (metrics_scrape_test.py,
metrics_hostile_test.py): SQLite in `tmp`, loopback, port 0 for gRPC and metrics."""
import os
import re
import subprocess
import sys
import time


def start(server_bin, tmp):
    """Returns (process, gRPC address, metrics URL, log path); exits when the server does not
    start within 30 s."""
    port_file, log_path = f"{tmp}/port", f"{tmp}/server.log"
    server = subprocess.Popen([server_bin, "--listen", "127.0.0.1:0", f"--port-file={port_file}",
                               "--db", f"{tmp}/objects.db", "--metrics-listen", "127.0.0.1:0"],
                              stdout=subprocess.DEVNULL, stderr=open(log_path, "w"))
    for _ in range(600):
        if os.path.exists(port_file) or server.poll() is not None:
            break
        time.sleep(0.05)
    if not os.path.exists(port_file):
        server.kill()
        sys.exit("reacq-server did not start: " + open(log_path).read())
    addr = "127.0.0.1:" + open(port_file).read().strip()
    url = re.search(r"metrics: serving (http://\S+/metrics)", open(log_path).read()).group(1)
    return server, addr, url, log_path
