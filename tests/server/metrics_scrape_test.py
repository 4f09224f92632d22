#!/usr/bin/env python3
"""Scrapes a running reacq-server's --metrics-listen endpoint and parses the exposition.

Starts reacq-server (SQLite in a temporary directory, loopback, port 0 for gRPC and metrics),
teaches samples/box.png with reacqctl, streams box_in_scene.png on camera "front", makes a call
that fails (NOT_FOUND), then scrapes /metrics and checks:
  - every line follows the text format's grammar (HELP/TYPE before the samples of their family,
    label values escaped), and Debian's python3-prometheus-client parses it;
  - the series of the issue are there with the values the calls imply: frames per camera, the
    Detect histograms (cumulative buckets, +Inf == count), RPCs by status code, active streams,
    queue depth, objects, views, index size, store write latency, RSS.
  usage: metrics_scrape_test.py BUILD_DIR SOURCE_DIR
"""
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

from prometheus_client.parser import text_string_to_metric_families

import metrics_server  # tests/server/metrics_server.py

BUILD, SOURCE = sys.argv[1], sys.argv[2]
SERVER = f"{BUILD}/server/reacq-server"
CTL = f"{BUILD}/client/cli/reacqctl"
STREAM = f"{BUILD}/client/stream/reacq-stream"

failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


NAME = r"[a-zA-Z_:][a-zA-Z0-9_:]*"
LABEL = r'[a-zA-Z_][a-zA-Z0-9_]*="(?:[^"\\\n]|\\\\|\\"|\\n)*"'
SAMPLE = re.compile(rf"^({NAME})(\{{(?:{LABEL})(?:,{LABEL})*\}})? (\S+)$")
VALUE = re.compile(r"^(?:[+-]?(?:\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)|[+-]Inf|NaN)$")


def check_grammar(text):
    """The format's line grammar; returns {family: type}."""
    types, helps, seen_samples = {}, set(), set()
    ok = text.endswith("\n")
    for line in text.splitlines():
        if line.startswith("# HELP "):
            name = line.split(" ")[2]
            ok &= re.fullmatch(NAME, name) is not None and name not in helps
            ok &= name not in seen_samples
            helps.add(name)
        elif line.startswith("# TYPE "):
            parts = line.split(" ")
            ok &= len(parts) == 4 and parts[3] in ("counter", "gauge", "histogram", "summary",
                                                    "untyped")
            ok &= parts[2] not in types and parts[2] not in seen_samples
            types[parts[2]] = parts[3]
        elif line.startswith("#") or not line:
            ok &= False  # no other comments or blank lines are written
        else:
            m = SAMPLE.match(line)
            if not m or not VALUE.match(m.group(3)):
                print("bad line: " + repr(line))
                ok = False
                continue
            name = m.group(1)
            family = re.sub(r"_(bucket|sum|count)$", "", name)
            family = family if family in types else name
            ok &= family in types
            seen_samples.add(family)
    check(ok, "every line follows the exposition grammar")
    return types


def labels_of(sample):
    return tuple(sorted(sample.labels.items()))


with tempfile.TemporaryDirectory(prefix="reacq-metrics-") as tmp:
    server, addr, url, log_path = metrics_server.start(SERVER, tmp)
    try:
        check(url.startswith("http://127.0.0.1:"), "metrics on loopback: " + url)

        def ctl(*args, expect=0):
            r = subprocess.run([CTL, "--server", addr, *args], capture_output=True, text=True,
                               timeout=120)
            if r.returncode != expect:
                sys.exit(f"reacqctl {args}: exit {r.returncode}: {r.stderr}")

        ctl("teach", "--image", f"{SOURCE}/samples/box.png", "--polygon",
            "4,4 319,4 319,218 4,218", "--name", "box")
        r = subprocess.run([STREAM, "--server", addr, "--camera-id", "front", "--quiet",
                            f"{SOURCE}/samples/box_in_scene.png"], capture_output=True, text=True,
                           timeout=120)
        check(r.returncode == 0, "reacq-stream ran: " + r.stderr.strip())
        ctl("get", "99", expect=1)  # NOT_FOUND

        with urllib.request.urlopen(url, timeout=30) as response:
            content_type = response.headers["Content-Type"]
            text = response.read().decode("utf-8")
        check(content_type.startswith("text/plain; version=0.0.4"), "content type " + content_type)
        types = check_grammar(text)
        families = {f.name: f for f in text_string_to_metric_families(text)}
        check(len(families) >= 15, f"prometheus_client parses {len(families)} families")

        def value(name, **labels):
            for family in families.values():
                for s in family.samples:
                    if s.name == name and all(s.labels.get(k) == v for k, v in labels.items()):
                        return s.value
            return None

        check(value("reacq_frames_received_total", camera="front") == 1, "frames received, front")
        check(value("reacq_frames_processed_total", camera="front") == 1,
              "frames processed, front")
        check(types.get("reacq_frames_dropped_total") == "counter", "frames dropped declared")
        for h in ("reacq_detect_processing_seconds", "reacq_detect_latency_seconds"):
            check(types.get(h) == "histogram", h + " is a histogram")
            buckets = [(s.labels["le"], s.value) for s in families[h].samples
                       if s.name == h + "_bucket"]
            counts = [v for _, v in buckets]
            check(counts == sorted(counts) and buckets[-1][0] == "+Inf" and
                  buckets[-1][1] == value(h + "_count") == 1,
                  h + ": cumulative buckets, +Inf == count == 1")
            check(0 < value(h + "_sum") < 60, h + "_sum is a plausible time")
        check(value("reacq_rpc_total", method="Teach", code="OK") == 1, "Teach OK counted")
        check(value("reacq_rpc_total", method="Detect", code="OK") == 1, "Detect OK counted")
        check(value("reacq_rpc_total", method="GetObject", code="NOT_FOUND") == 1,
              "GetObject NOT_FOUND counted")
        check(value("reacq_rpc_seconds_count", method="Teach") == 1, "Teach duration observed")
        check(value("reacq_active_streams", kind="detect") == 0, "no active Detect stream")
        check(value("reacq_queued_frames") == 0, "queue empty")
        check(value("reacq_objects") == 1 and value("reacq_views") >= 1, "objects, views")
        check(value("reacq_index_keypoints") > 100, "index keypoints")
        check(value("reacq_store_write_seconds_count", op="insert_object") == 1,
              "store write latency: insert_object")
        check(value("reacq_store_write_seconds_count", op="update_last_seen") >= 1,
              "store write latency: update_last_seen")
        rss = value("process_resident_memory_bytes")
        check(rss is not None and 10e6 < rss < 4e9, f"RSS {rss}")
        check(value("reacq_build_info") == 1, "build info")
        check(all(not math.isnan(s.value) for f in families.values() for s in f.samples),
              "no NaN")

        # The Grafana dashboard charts only series the server exposes.
        dashboard = json.load(open(f"{SOURCE}/deploy/grafana/reacq.json"))
        exprs = [t["expr"] for p in dashboard["panels"] for t in p["targets"]]
        used = set()
        for e in exprs:
            used |= {n for n in re.findall(r"\b([a-z_:][a-z0-9_:]*)\{", e)}
        exposed = set(types)
        exposed |= {n + suffix for n, t in types.items() if t == "histogram"
                    for suffix in ("_bucket", "_sum", "_count")}
        check(len(exprs) >= 14 and used and used <= exposed,
              f"dashboard: {len(exprs)} queries over {len(used)} series, all exposed; unknown: "
              f"{sorted(used - exposed)}")
    finally:
        if server.poll() is None:
            server.send_signal(signal.SIGTERM)
            server.wait(timeout=30)

if failures:
    sys.exit(f"{len(failures)} check(s) failed: {failures}")
print("metrics_scrape_test: all checks passed")
