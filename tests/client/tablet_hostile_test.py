#!/usr/bin/env python3
"""reacq-tablet under hostile HTTP clients (issue 32), in the style of metrics_hostile_test.py.

Starts reacq-server (SQLite in a temporary directory, loopback, port 0) and reacq-tablet (plain
HTTP on loopback, port 0, a users file of two people, an audit log, default bounds: 16 KB of
header, 64 fields, 1 MB of body, 128 connections, 10 s per request) and, against the tablet:
  - header floods (64 MB of header lines on one GET, connection after connection for 3 s) and
    200 header fields: closed or 431 after at most the 16 KB;
  - 1 GB chunked bodies to /api/login (repeated for 3 s): 413 after the login's 4 KB limit
    (--max-body-bytes applies to requests with a session), then up to 32 MB more read and
    discarded (so a browser reads the 413), then closed; 120 connections each holding a 1 MB
    body to /api/login (413) and /api/teach without a session (401), the bodies not read;
  - 200 idle sockets held open (over the 128 limit: the longest waiting are closed at once, the
    rest at the request timeout); 50 slowloris sockets trickling one header byte each 0.5 s;
  - a request whose Host is not allowed (DNS rebinding): 421, login included;
  - cross-site POSTs: another Origin, no Origin, Sec-Fetch-Site cross-site, a form's
    Content-Type: 403/415;
  - wrong logins: a backoff per client address (429 with Retry-After; another address is not
    held back);
  - the users file: a short token, a token reused between users or equal to the gateway's own
    server token, an "admin TOKEN" line: each refused at start-up, the token never printed;
while each of the first four attacks runs, a login and a page load must still work, and the
tablet's RSS (sampled every 20 ms) must stay within RSS_BOUND_MB of its value before; each
attack's figures (time to refusal, RSS before, peak and after) are printed. A rename is then
checked in the audit log (user, client address, object) and in the server's log (the user, from
gRPC metadata). Over HTTPS (a second tablet, --tls-reload-interval 1): a TLS 1.1 client is
refused (this client can offer 1.1: seclevel 0), 1.2 is served, HSTS is sent, replaced
certificate files are served to new connections, a broken file is logged and the last good one
kept, a socket that never handshakes is cut at the request timeout.
What it cannot show: a flood from many hosts (every attack here comes from 127.0.0.1), a real
network's loss, attacks inside TLS (renegotiation, many slow handshakes at once), or a browser's
own handling of the headers (the browser test covers the page under its CSP).
  usage: tablet_hostile_test.py BUILD_DIR SOURCE_DIR
"""
import http.client
import json
import os
import re
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import threading
import time

BUILD, SOURCE = sys.argv[1], sys.argv[2]
SERVER = f"{BUILD}/server/reacq-server"
TABLET = f"{BUILD}/client/tablet/reacq-tablet"
CTL = f"{BUILD}/client/cli/reacqctl"
BOX = f"{SOURCE}/samples/box.png"
RSS_BOUND_MB = 40  # the most any one attack may add to the tablet's RSS (its peak)
REQUEST_TIMEOUT_S = 10  # the tablet's default --request-timeout
ATTACK_S = 3  # how long the repeated attacks (header flood, chunked body) run
failures = []
ALICE = "alice-token-" + os.urandom(8).hex()
BOB = "bob-token-" + os.urandom(8).hex()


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


class PeakRss:
    """Samples a process's RSS every 20 ms while in the `with` block."""

    def __init__(self, pid):
        self.pid, self.before, self.peak, self.after = pid, rss_mb(pid), 0.0, 0.0
        self.stop = threading.Event()

    def __enter__(self):
        self.peak = self.before
        self.thread = threading.Thread(target=self._run)
        self.thread.start()
        return self

    def _run(self):
        while not self.stop.is_set():
            self.peak = max(self.peak, rss_mb(self.pid))
            time.sleep(0.02)

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join()
        self.after = rss_mb(self.pid)

    def text(self):
        return f"RSS {self.before:.0f} -> peak {self.peak:.0f} -> {self.after:.0f} MB"

    def ok(self):
        return self.peak - self.before < RSS_BOUND_MB


def request(port, method, path, body=None, headers=None, timeout=5.0, source=None):
    """(status, headers dict, body bytes) of one request on a new connection."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout,
                                      source_address=(source, 0) if source else None)
    try:
        h = {"Host": f"127.0.0.1:{port}"}
        h.update(headers or {})
        conn.request(method, path, body=body, headers=h)
        r = conn.getresponse()
        return r.status, {k.lower(): v for k, v in r.getheaders()}, r.read()
    finally:
        conn.close()


def login(port, token, origin=None, source=None, extra=None):
    headers = {"Content-Type": "application/json",
               "Origin": origin if origin is not None else f"http://127.0.0.1:{port}"}
    if origin == "":
        del headers["Origin"]
    headers.update(extra or {})
    return request(port, "POST", "/api/login", json.dumps({"token": token}), headers,
                   source=source)


def still_serves(port, what):
    """A login and a page load, each within 5 s; the check names `what` is running."""
    start = time.monotonic()
    try:
        status, _, body = request(port, "GET", "/")
        page = status == 200 and b"/app.js" in body
        lstatus, _, lbody = login(port, ALICE)
        logged = lstatus == 200 and b"csrf" in lbody
    except OSError as e:
        page = logged = False
        lstatus = str(e)
    check(page and logged, f"during {what}: a page load and a login work "
          f"(login {lstatus}, both in {time.monotonic() - start:.2f} s)")


def exchange(port, payload, timeout=15.0):
    """Sends `payload`; (status or None, seconds) once the tablet answers or closes."""
    start = time.monotonic()
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as s:
        try:
            s.sendall(payload)
        except OSError:
            pass  # closed while we send: a refusal too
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


def closed_within(sock, seconds):
    """Seconds until the peer closes `sock` (reading everything), or None if still open."""
    start = time.monotonic()
    sock.settimeout(0.5)
    while time.monotonic() - start < seconds:
        try:
            if not sock.recv(65536):
                return time.monotonic() - start
        except socket.timeout:
            continue
        except OSError:
            return time.monotonic() - start
    return None


def closed_at(socks, since, seconds):
    """For each socket, the seconds from `since` until the peer closed it (or sent something: a
    refusal), watched together; None for those still open after `seconds`."""
    import selectors
    sel = selectors.DefaultSelector()
    out = [None] * len(socks)
    for i, s in enumerate(socks):
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ, i)
    while sel.get_map() and time.monotonic() - since < seconds:
        for key, _ in sel.select(timeout=0.2):
            out[key.data] = time.monotonic() - since
            sel.unregister(key.fileobj)
    sel.close()
    for s in socks:
        s.setblocking(True)
    return out


def start_tablet(server_addr, tmp, *args, name="tablet"):
    out = open(f"{tmp}/{name}.log", "w")
    p = subprocess.Popen([TABLET, "--server", server_addr, "--listen", "127.0.0.1:0", *args],
                         stdout=out, stderr=subprocess.STDOUT)
    for _ in range(300):
        text = open(f"{tmp}/{name}.log").read()
        m = re.search(r"serving http://127\.0\.0\.1:(\d+)/", text)
        if m:
            return p, int(m.group(1))
        if p.poll() is not None:
            break
        time.sleep(0.05)
    p.kill()
    sys.exit(f"reacq-tablet did not start: {open(f'{tmp}/{name}.log').read()}")


def refused_at_start(server_addr, tmp, what, args, expect, secret):
    r = subprocess.run([TABLET, "--server", server_addr, "--listen", "127.0.0.1:0", *args],
                       capture_output=True, text=True, timeout=30)
    out = r.stdout + r.stderr
    check(r.returncode != 0 and expect in out and secret not in out,
          f"{what}: refused at start ({r.returncode}: {out.strip()[:160]!r}), token not printed")


with tempfile.TemporaryDirectory(prefix="reacq-tablet-hostile-") as tmp:
    port_file, server_log = f"{tmp}/port", f"{tmp}/server.log"
    server = subprocess.Popen([SERVER, "--listen", "127.0.0.1:0", f"--port-file={port_file}",
                               "--db", f"{tmp}/objects.db"],
                              stdout=subprocess.DEVNULL, stderr=open(server_log, "w"))
    for _ in range(600):
        if os.path.exists(port_file) or server.poll() is not None:
            break
        time.sleep(0.05)
    if not os.path.exists(port_file):
        server.kill()
        sys.exit("reacq-server did not start: " + open(server_log).read())
    addr = "127.0.0.1:" + open(port_file).read().strip()
    users = f"{tmp}/users.txt"
    with open(users, "w") as f:
        f.write(f"# the people of this site\nalice {ALICE}\nbob {BOB}\n")
    tablet = None
    try:
        # ---- the users file and the login token, at start-up ----------------------------------
        short = "short-token-15c"
        with open(f"{tmp}/short.txt", "w") as f:
            f.write(f"alice {ALICE}\ncarol {short}\n")
        refused_at_start(addr, tmp, "a 15-character token", ["--users-file", f"{tmp}/short.txt"],
                         "at least 16", short)
        with open(f"{tmp}/reused.txt", "w") as f:
            f.write(f"alice {ALICE}\ncarol {ALICE}\n")
        refused_at_start(addr, tmp, "a token reused by two users",
                         ["--users-file", f"{tmp}/reused.txt"], "another user's", ALICE)
        gateway = "gateway-admin-token-" + os.urandom(8).hex()
        with open(f"{tmp}/gateway.token", "w") as f:
            f.write(gateway + "\n")
        with open(f"{tmp}/same.txt", "w") as f:
            f.write(f"alice {gateway}\n")
        refused_at_start(addr, tmp, "a login token equal to the gateway's server token",
                         ["--users-file", f"{tmp}/same.txt", "--token-file",
                          f"{tmp}/gateway.token"], "gateway's own token", gateway)
        with open(f"{tmp}/adminline.txt", "w") as f:
            f.write(f"admin {gateway}\n")
        refused_at_start(addr, tmp, "an 'admin TOKEN' line as --login-token-file",
                         ["--login-token-file", f"{tmp}/adminline.txt"], "auth-tokens", gateway)
        refused_at_start(addr, tmp, "an 'admin TOKEN' line in --users-file",
                         ["--users-file", f"{tmp}/adminline.txt"], "auth-tokens", gateway)

        # Without a token file: a random token in a 0600 file, the path printed, not the token.
        rand_tablet, rand_port = start_tablet(addr, tmp, name="random")
        text = open(f"{tmp}/random.log").read()
        m = re.search(r"login token \(user \"tablet\"\) in (\S+) \(mode 0600", text)
        token_path = m.group(1) if m else ""
        token = open(token_path).read().strip() if token_path else ""
        mode = stat.S_IMODE(os.stat(token_path).st_mode) if token_path else 0
        status = login(rand_port, token)[0] if token else None
        rand_tablet.send_signal(signal.SIGTERM)
        rand_tablet.wait(timeout=20)
        check(len(token) >= 16 and token not in open(f"{tmp}/random.log").read() and
              mode == 0o600 and status == 200 and not os.path.exists(token_path),
              f"no token file: a random token in {token_path} (mode {mode:o}), not printed, "
              f"logs in ({status}), the file removed on exit")

        tablet, port = start_tablet(addr, tmp, "--users-file", users, "--audit-log",
                                    f"{tmp}/audit.log", "--allowed-host", "tablet.test")
        status, headers, body = request(port, "GET", "/")
        check(status == 200 and "'unsafe-inline'" not in headers.get("content-security-policy", "x"),
              f"the page answers ({status}); its CSP has no 'unsafe-inline'")
        check(request(port, "GET", "/app.js")[0] == 200, "the page's script is /app.js")
        still_serves(port, "nothing")
        rss0 = rss_mb(tablet.pid)

        # ---- header flood: 64 MB of 1 KB header lines per connection, connection after
        # connection for ATTACK_S, while a login and a page load are tried -------------------------
        line = b"X-Flood: " + b"f" * 1000 + b"\r\n"
        result = {}

        def repeat(name, attack):
            """Runs attack() (-> (bytes sent, seconds to refusal, status)) for ATTACK_S."""
            runs = []
            start = time.monotonic()
            while time.monotonic() - start < ATTACK_S:
                runs.append(attack())
            result[name] = runs

        def flood():
            start = time.monotonic()
            sent = 0
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
                    s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n")
                    block = line * 1024
                    while sent < 64 << 20:
                        s.sendall(block)
                        sent += len(block)
            except OSError:
                pass  # closed by the tablet: the refusal
            return sent, time.monotonic() - start, None

        with PeakRss(tablet.pid) as rss:
            t = threading.Thread(target=repeat, args=("flood", flood))
            t.start()
            time.sleep(1)
            still_serves(port, "header floods")
            t.join()
        runs = result["flood"]
        check(max(r[0] for r in runs) < 8 << 20 and rss.ok(),
              f"header flood: {len(runs)} connections in {ATTACK_S} s, each cut after at most "
              f"{max(r[0] for r in runs) >> 10} KB sent, in at most {max(r[1] for r in runs):.2f} s;"
              f" {rss.text()}")
        code, seconds = exchange(port, b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n" +
                                 b"".join(b"X-F%d: v\r\n" % i for i in range(200)) + b"\r\n")
        check(code == 431 and seconds < 5, f"200 header fields: {code} in {seconds:.2f} s")

        # ---- a 1 GB chunked body to /api/login, connection after connection for ATTACK_S -------
        def chunked():
            start = time.monotonic()
            sent, code = 0, None
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
                    s.sendall(b"POST /api/login HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                              b"Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n"
                              b"Origin: http://127.0.0.1:%d\r\n\r\n" % port)
                    chunk = b"10000\r\n" + b"z" * 0x10000 + b"\r\n"
                    try:
                        while sent < 1 << 30:
                            s.sendall(chunk)
                            sent += 0x10000
                    except OSError:
                        pass
                    try:
                        m = re.match(rb"HTTP/1\.[01] (\d{3})", s.recv(4096))
                        code = int(m.group(1)) if m else None
                    except OSError:
                        pass
            except OSError:
                pass
            return sent, time.monotonic() - start, code

        with PeakRss(tablet.pid) as rss:
            t = threading.Thread(target=repeat, args=("chunked", chunked))
            t.start()
            time.sleep(1)
            still_serves(port, "1 GB chunked bodies")
            t.join()
        runs = result["chunked"]
        # The tablet reads up to 4 KB (a login's limit), answers 413, then discards up to 32 MB more
        # (so that a browser still uploading reads the 413) and closes.
        check(max(r[0] for r in runs) < 64 << 20 and all(r[2] in (413, None) for r in runs) and
              rss.ok(),
              f"1 GB chunked body: {len(runs)} connections in {ATTACK_S} s, each refused "
              f"({sorted(set(str(r[2]) for r in runs))}) after at most "
              f"{max(r[0] for r in runs) >> 20} MB sent, in at most {max(r[1] for r in runs):.2f} s;"
              f" {rss.text()}")
        code, seconds = exchange(port, b"POST /api/login HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                                 b"Content-Length: 1073741824\r\n\r\n" + b"z" * (1 << 16))
        check(code == 413 and seconds < 5, f"1 GB Content-Length: {code} in {seconds:.2f} s")

        # ---- 120 connections holding a 1 MB body each, before any login ------------------------
        def held_bodies(path):
            """120 connections each send a header announcing 1 MB and 1 MB less one byte;
            (status codes, seconds until the last answer)."""
            socks, codes = [], []
            start = time.monotonic()
            for _ in range(120):
                s = socket.create_connection(("127.0.0.1", port), timeout=10)
                s.sendall(b"POST %s HTTP/1.1\r\nHost: 127.0.0.1\r\nOrigin: http://127.0.0.1:%d\r\n"
                          b"Content-Type: application/json\r\nContent-Length: 1048576\r\n\r\n"
                          % (path.encode(), port))
                try:
                    s.sendall(b"x" * (1048576 - 1))
                except OSError:
                    pass
                socks.append(s)
            for s in socks:
                try:
                    m = re.match(rb"HTTP/1\.[01] (\d{3})", s.recv(4096))
                    codes.append(int(m.group(1)) if m else None)
                except OSError:
                    codes.append(None)
            seconds = time.monotonic() - start
            for s in socks:
                s.close()
            return codes, seconds

        for path, expect in (("/api/login", 413), ("/api/teach", 401)):
            with PeakRss(tablet.pid) as rss:
                codes, seconds = held_bodies(path)
            check(all(c == expect for c in codes) and rss.ok(),
                  f"120 connections each holding a 1 MB body to {path} before login: "
                  f"{sorted(set(str(c) for c in codes))} in {seconds:.2f} s (the body not read: a "
                  f"login's may hold 4 KB, any other body needs a session); {rss.text()}")

        # ---- 200 idle sockets ------------------------------------------------------------------
        with PeakRss(tablet.pid) as rss:
            opened = time.monotonic()
            idle = [socket.create_connection(("127.0.0.1", port), timeout=30) for _ in range(200)]
            time.sleep(0.5)
            still_serves(port, "200 idle sockets")
            closed = closed_at(idle, opened, REQUEST_TIMEOUT_S + 5)
            for s in idle:
                s.close()
        open_left = sum(1 for c in closed if c is None)
        done = [c for c in closed if c is not None]
        check(open_left == 0 and max(done) < REQUEST_TIMEOUT_S + 3 and rss.ok(),
              f"200 idle sockets: {sum(1 for c in done if c < 1)} closed within 1 s (over the "
              f"128-connection limit, the longest waiting), the rest at the request timeout, the "
              f"last {max(done) if done else float('nan'):.1f} s after opening; {open_left} left "
              f"open; {rss.text()}")

        # ---- slowloris: 50 sockets, one header byte each 0.5 s ---------------------------------
        slow = [socket.create_connection(("127.0.0.1", port), timeout=30) for _ in range(50)]
        payload = b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + b"s" * 1000
        cut = [None] * len(slow)
        start = time.monotonic()
        with PeakRss(tablet.pid) as rss:
            probed = False
            for i in range(len(payload)):
                for k, s in enumerate(slow):
                    if cut[k] is None:
                        try:
                            s.send(payload[i:i + 1])
                        except OSError:
                            cut[k] = time.monotonic() - start
                if all(c is not None for c in cut) or time.monotonic() - start > 30:
                    break
                if not probed and time.monotonic() - start > 3:
                    still_serves(port, "50 slowloris sockets")
                    probed = True
                time.sleep(0.5)
                for k, s in enumerate(slow):  # a refusal: a 408, or the socket closed
                    if cut[k] is None:
                        s.setblocking(False)
                        try:
                            s.recv(4096)
                            cut[k] = time.monotonic() - start
                        except BlockingIOError:
                            pass  # still open, nothing said: not cut yet
                        except OSError:
                            cut[k] = time.monotonic() - start
                        s.setblocking(True)
        for s in slow:
            s.close()
        done = [c for c in cut if c is not None]
        check(len(done) == len(slow) and max(done) < REQUEST_TIMEOUT_S + 3 and rss.ok(),
              f"slowloris: {len(done)}/{len(slow)} cut off, the last after "
              f"{max(done) if done else float('nan'):.1f} s; {rss.text()}")
        still_serves(port, "nothing (after the attacks)")
        check(rss_mb(tablet.pid) - rss0 < RSS_BOUND_MB,
              f"after the attacks: RSS {rss0:.0f} -> {rss_mb(tablet.pid):.0f} MB")

        # ---- Host: DNS rebinding ---------------------------------------------------------------
        start = time.monotonic()
        status = request(port, "GET", "/", headers={"Host": "evil.example"})[0]
        lstatus = login(port, ALICE, origin="http://evil.example",
                        extra={"Host": "evil.example"})[0]
        check(status == 421 and lstatus == 421,
              f"Host: evil.example: the page {status}, a login with a matching Origin {lstatus}, "
              f"in {time.monotonic() - start:.2f} s")
        status = request(port, "GET", "/", headers={"Host": f"tablet.test:{port}"})[0]
        lstatus = login(port, ALICE, origin=f"http://tablet.test:{port}",
                        extra={"Host": f"tablet.test:{port}"})[0]
        check(status == 200 and lstatus == 200,
              f"Host: an --allowed-host: the page {status}, a login {lstatus}")

        # ---- cross-site POSTs ------------------------------------------------------------------
        check(login(port, ALICE, origin="http://evil.example")[0] == 403,
              "a login from another Origin: 403")
        check(login(port, ALICE, origin="")[0] == 403, "a login with no Origin: 403")
        check(login(port, ALICE, extra={"Sec-Fetch-Site": "cross-site"})[0] == 403,
              "a login reported cross-site: 403")
        check(login(port, ALICE, extra={"Content-Type": "application/x-www-form-urlencoded"})[0]
              == 415, "a login posted as a form: 415")
        status, headers, body = login(port, ALICE)
        cookie = headers.get("set-cookie", "").split(";")[0]
        csrf = json.loads(body).get("csrf", "")
        good = {"Cookie": cookie, "X-CSRF-Token": csrf, "Content-Type": "application/json",
                "Origin": f"http://127.0.0.1:{port}"}
        for what, change in (("another Origin", {"Origin": "http://evil.example"}),
                             ("no Origin", {"Origin": None}),
                             ("a wrong CSRF token", {"X-CSRF-Token": "x" * 64})):
            h = {k: v for k, v in {**good, **change}.items() if v is not None}
            check(request(port, "POST", "/api/objects/1/rename", '{"name":"evil"}', h)[0] == 403,
                  f"a rename with {what}: 403")
        status, _, body = request(port, "POST", "/api/objects/12345/rename", '{"name":"x"}', good)
        check(status == 404 and b"NOT_FOUND" in body,
              f"a rename of no object reaches the server ({status}: NOT_FOUND there)")
        taught = json.loads(subprocess.run(
            [CTL, "--server", addr, "--json", "teach", "--image", BOX, "--polygon",
             "4,4 319,4 319,218 4,218", "--name", "box"], capture_output=True, text=True,
            timeout=120, check=True).stdout)
        status, _, body = request(port, "POST", f"/api/objects/{taught['id']}/rename",
                                  '{"name":"crate"}', good)
        check(status == 200 and b"crate" in body, f"a proper rename: {status}")
        time.sleep(0.5)
        audit = [json.loads(x) for x in open(f"{tmp}/audit.log").read().splitlines()]
        check(len(audit) >= 2 and audit[-2].get("result") == "NOT_FOUND" and
              audit[-2].get("object", {}).get("id") == 12345,
              f"the refused rename is in the audit log: {audit[-2] if len(audit) > 1 else None}")
        last = audit[-1] if audit else {}
        check(last.get("action") == "rename" and last.get("user") == "alice" and
              last.get("client") == "127.0.0.1" and
              last.get("object", {}).get("id") == taught["id"] and
              last.get("object", {}).get("name") == "crate" and
              last.get("result") == "OK" and "time" in last,
              f"the rename is in the audit log: {last}")
        check(re.search(r"rename.*user=alice", open(server_log).read()) is not None,
              "the server logs the rename with the user (gRPC metadata reacq-user)")
        check(ALICE not in open(f"{tmp}/tablet.log").read() and
              ALICE not in open(f"{tmp}/audit.log").read(), "no token in the tablet's logs")

        # ---- wrong logins: backoff per address -------------------------------------------------
        codes = [login(port, "wrong-token-of-16+chars")[0] for _ in range(5)]
        status, headers, _ = login(port, ALICE)
        retry = int(headers.get("retry-after", "0"))
        other = login(port, BOB, source="127.0.0.2")[0]
        check(codes[:4] == [401] * 4 and codes[4] == 429 and status == 429 and retry >= 1 and
              other == 200,
              f"wrong logins: {codes}, then the right token {status} (Retry-After {retry}); "
              f"from another address {other}")
        time.sleep(retry + 0.2)
        check(login(port, ALICE)[0] == 200, f"after Retry-After the right token logs in")

        check(tablet.poll() is None, "the tablet is still running")

        # ---- TLS: 1.2 or later, HSTS, the certificate reloaded, a silent handshake cut off ------
        for d in ("a", "b"):
            subprocess.run([f"{SOURCE}/scripts/make-dev-certs.sh", "--out", f"{tmp}/certs-{d}"],
                           check=True, capture_output=True, timeout=120)
        live_crt, live_key = f"{tmp}/live.crt", f"{tmp}/live.key"

        def install(d):
            for src, dst in (("server.crt", live_crt), ("server.key", live_key)):
                with open(f"{tmp}/certs-{d}/{src}", "rb") as f:
                    data = f.read()
                with open(dst + ".new", "wb") as f:
                    f.write(data)
                os.replace(dst + ".new", dst)

        def der(d):
            import ssl
            return ssl.PEM_cert_to_DER_cert(open(f"{tmp}/certs-{d}/server.crt").read())

        install("a")
        log = open(f"{tmp}/tls.log", "w")
        tls_tablet = subprocess.Popen([TABLET, "--server", addr, "--listen", "127.0.0.1:0",
                                       "--users-file", users, "--https-cert", live_crt,
                                       "--https-key", live_key, "--tls-reload-interval", "1"],
                                      stdout=log, stderr=subprocess.STDOUT)
        try:
            tport = None
            for _ in range(300):
                m = re.search(r"serving https://127\.0\.0\.1:(\d+)/", open(f"{tmp}/tls.log").read())
                if m:
                    tport = int(m.group(1))
                    break
                time.sleep(0.05)
            check(tport is not None, "reacq-tablet serves HTTPS")
            import ssl
            import warnings

            def tls_get(max_version=None):
                """(TLS version, peer certificate DER, response head) of GET / over TLS."""
                ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
                ctx.check_hostname = False
                ctx.verify_mode = ssl.CERT_NONE
                if max_version is not None:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", DeprecationWarning)
                        ctx.minimum_version = ssl.TLSVersion.TLSv1
                        ctx.maximum_version = max_version
                    ctx.set_ciphers("DEFAULT:@SECLEVEL=0")  # this client may offer TLS 1.1
                with socket.create_connection(("127.0.0.1", tport), timeout=10) as raw:
                    with ctx.wrap_socket(raw) as t:
                        t.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nConnection: close"
                                  b"\r\n\r\n" % tport)
                        head = b""
                        while b"\r\n\r\n" not in head:
                            chunk = t.recv(4096)
                            if not chunk:
                                break
                            head += chunk
                        return t.version(), t.getpeercert(binary_form=True), head

            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", DeprecationWarning)
                    tls11 = tls_get(ssl.TLSVersion.TLSv1_1)[0]
            except (ssl.SSLError, OSError) as e:
                tls11 = f"refused ({type(e).__name__})"
            check(tls11.startswith("refused"), f"a TLS 1.1 client: {tls11}")
            check(tls_get(ssl.TLSVersion.TLSv1_2)[0] == "TLSv1.2", "a TLS 1.2 client is served")
            version, cert, head = tls_get()
            check(version in ("TLSv1.2", "TLSv1.3") and b"200" in head.split(b"\r\n")[0] and
                  b"strict-transport-security: max-age=" in head.lower() and cert == der("a"),
                  f"a TLS client: {version}, {head.splitlines()[0] if head else None}, HSTS, "
                  f"the first certificate")
            silent = socket.create_connection(("127.0.0.1", tport), timeout=30)
            start = time.monotonic()
            install("b")
            time.sleep(2.5)
            version, cert, head = tls_get()
            check(cert == der("b") and b"200" in head,
                  "the certificate files replaced: a new connection gets the new certificate")
            with open(live_crt, "w") as f:
                f.write("not a certificate\n")
            time.sleep(2.5)
            version, cert, head = tls_get()
            check(cert == der("b") and b"200" in head and
                  "are not loaded" in open(f"{tmp}/tls.log").read(),
                  "a broken certificate file: logged, the last good certificate stays")
            cut = closed_within(silent, REQUEST_TIMEOUT_S + 5 - (time.monotonic() - start))
            waited = time.monotonic() - start
            silent.close()
            check(cut is not None and waited < REQUEST_TIMEOUT_S + 3,
                  f"a connection that never starts its TLS handshake: closed after {waited:.1f} s")
        finally:
            tls_tablet.send_signal(signal.SIGTERM)
            try:
                rc = tls_tablet.wait(timeout=30)
            except subprocess.TimeoutExpired:
                tls_tablet.kill()
                rc = "killed"
            check(rc == 0, f"the HTTPS reacq-tablet exits 0 on SIGTERM (got {rc})")
    finally:
        for p, name in ((tablet, "reacq-tablet"), (server, "reacq-server")):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    rc = p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    rc = "killed"
                check(rc == 0, f"{name} exits 0 on SIGTERM (got {rc})")

if failures:
    sys.exit(f"{len(failures)} check(s) failed: {failures}")
print("tablet_hostile_test: all checks passed")
