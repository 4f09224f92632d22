#!/usr/bin/env python3
"""Every client program prints one JSON form of each message (client/common/json.h).

Starts a real reacq-server (SQLite store in a temporary directory, free loopback port), teaches
the box of samples/box.png, and compares:
  - ObjectInfo with its views: `reacqctl --json get ID`, `reacqctl --json query NAME` and
    `reacq-plan --json "go to the box"` (its "object") must be identical;
  - ObjectInfo in a list: `reacqctl --json list` and the tablet's GET /api/objects;
  - DetectResponse: `reacqctl --json detect IMAGE` and `reacq-stream --json IMAGE` must have the
    same keys at every level (values such as frame ids and timings differ), and the same objects;
  - after the detection (last_seen set), reacqctl and reacq-plan again.
  usage: json_shape_test.py BUILD_DIR SOURCE_DIR
"""
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import urllib.request

BUILD, SOURCE = sys.argv[1], sys.argv[2]
SERVER = f"{BUILD}/server/reacq-server"
CTL = f"{BUILD}/client/cli/reacqctl"
PLAN = f"{BUILD}/client/planner/reacq-plan"
STREAM = f"{BUILD}/client/stream/reacq-stream"
TABLET = f"{BUILD}/client/tablet/reacq-tablet"
BOX = f"{SOURCE}/samples/box.png"
SCENE = f"{SOURCE}/samples/box_in_scene.png"

failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


def shape(value):
    """The keys at every level and the JSON types of the leaves."""
    if isinstance(value, dict):
        return {k: shape(v) for k, v in value.items()}
    if isinstance(value, list):  # the shapes its elements have (not how many)
        return [json.loads(x) for x in sorted({json.dumps(shape(v), sort_keys=True) for v in value})]
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    return type(value).__name__


def run(args, **kw):
    r = subprocess.run(args, capture_output=True, text=True, timeout=120, **kw)
    if r.returncode != 0:
        sys.exit(f"{' '.join(args)} exited {r.returncode}: {r.stderr}")
    return r.stdout


def wait_for(path, proc, what):
    for _ in range(300):
        if os.path.exists(path) and os.path.getsize(path) > 0:
            return
        if proc.poll() is not None:
            sys.exit(f"{what} exited {proc.returncode}")
        time.sleep(0.05)
    sys.exit(f"{what}: no {path}")


with tempfile.TemporaryDirectory(prefix="reacq-json-") as tmp:
    port_file = f"{tmp}/port"
    server = subprocess.Popen([SERVER, "--listen", "127.0.0.1:0", "--port-file", port_file,
                               "--db", f"{tmp}/objects.db"],
                              stdout=subprocess.DEVNULL, stderr=open(f"{tmp}/server.log", "w"))
    tablet = None
    try:
        wait_for(port_file, server, "reacq-server")
        addr = "127.0.0.1:" + open(port_file).read().strip()
        ctl = [CTL, "--server", addr, "--json"]
        taught = json.loads(run(ctl + ["teach", "--image", BOX, "--polygon",
                                       "4,4 319,4 319,218 4,218", "--name", "box"]))
        oid = taught["id"]

        def plan_object():
            out = json.loads(run([PLAN, "--server", addr, "--json", "go to the box"]))
            check(out["status"] == "ok", "reacq-plan grounds 'go to the box'")
            return out["object"]

        got = json.loads(run(ctl + ["get", str(oid)]))
        queried = json.loads(run(ctl + ["query", "box"]))
        planned = plan_object()
        check("view_list" in got and got["views"] == 1, "reacqctl get: views and view_list")
        check(got == queried, "reacqctl get == reacqctl query")
        check(got == planned, "reacqctl get == reacq-plan object")
        taught_object = {k: v for k, v in taught.items() if k not in ("view_id", "view_keypoints")}
        check(got == taught_object, "reacqctl get == reacqctl teach (less view_id, view_keypoints)")

        # The tablet's HTTP API: log in, then list.
        token_file = f"{tmp}/login.token"
        with open(token_file, "w") as f:
            f.write("json-shape-test-login-token\n")
        tablet = subprocess.Popen([TABLET, "--server", addr, "--listen", "127.0.0.1:0",
                                   "--login-token-file", token_file],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        line = tablet.stdout.readline()
        m = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
        if not m:
            sys.exit(f"reacq-tablet did not say where it serves: {line!r}")
        base = f"http://127.0.0.1:{m.group(1)}"
        login = urllib.request.Request(
            base + "/api/login", data=json.dumps({"token": "json-shape-test-login-token"}).encode(),
            headers={"Content-Type": "application/json", "Origin": base}, method="POST")
        with urllib.request.urlopen(login, timeout=30) as r:
            cookie = r.headers["Set-Cookie"].split(";")[0]
        req = urllib.request.Request(base + "/api/objects", headers={"Cookie": cookie})
        with urllib.request.urlopen(req, timeout=30) as r:
            tablet_objects = json.loads(r.read())["objects"]
        listed = json.loads(run(ctl + ["list"]))
        check(listed == tablet_objects, "reacqctl list == reacq-tablet /api/objects")
        check("view_list" not in listed[0], "a list carries no views")

        # DetectResponse: reacqctl detect and reacq-stream on the same image.
        detected = json.loads(run(ctl + ["detect", SCENE]).splitlines()[0])
        streamed = json.loads(run([STREAM, "--server", addr, "--json", "--quiet",
                                   SCENE]).splitlines()[0])
        check(streamed.pop("source_frame") == 1 and streamed.pop("source_name") != "",
              "reacq-stream adds source_frame and source_name")
        check(detected.pop("file") == SCENE, "reacqctl detect adds the file")
        check(len(detected["detections"]) == 1 and detected["detections"][0]["name"] == "box",
              "reacqctl detect finds the box")
        check([d["object_id"] for d in streamed["detections"]] == [oid],
              "reacq-stream finds the box")
        # The first detect may add a view (the scene's box is at 0.8 of its teach scale and the
        # frame gap counts time since issue 30), the second then does not: views_added is
        # compared entry by entry, the rest as a whole.
        added = detected.pop("views_added", []) + streamed.pop("views_added", [])
        check(all(shape(v) == shape(added[0]) for v in added),
              "reacqctl detect and reacq-stream: views_added entries of one shape")
        check(shape(detected) == shape(streamed),
              "reacqctl detect and reacq-stream: one shape: " + json.dumps(shape(detected)) +
              " vs " + json.dumps(shape(streamed)))

        got = json.loads(run(ctl + ["get", str(oid)]))
        check(got["last_seen"] is not None, "last_seen set after the detections")
        check(got == plan_object(), "after detection: reacqctl get == reacq-plan object")
    finally:
        for p in (tablet, server):
            if p is not None and p.poll() is None:
                p.terminate()
                p.wait(timeout=30)

if failures:
    sys.exit(f"{len(failures)} check(s) failed: {failures}")
print("json_shape_test: all checks passed")
