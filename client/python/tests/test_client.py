"""reacq.Client against a real reacq-server: each call, the errors, a Detect stream of real
frames, Watch, tokens, and the examples."""
import json
import os
import subprocess
import sys
import threading

import grpc
import pytest

import reacq
from conftest import SAMPLES, SOURCE, start_server, stop_server

BOX = SAMPLES / "box.png"
GESTURE = [(4, 4), (319, 4), (319, 218), (4, 218)]


def test_each_call(client):
    taught = client.teach(BOX, GESTURE, "box", camera="tablet")
    assert taught.object.name == "box" and taught.object.id > 0
    assert taught.num_keypoints > 100 and taught.view_id > 0
    oid = taught.object.id

    assert client.query("box").id == oid
    assert client.query("BOX").id == oid  # case-insensitive
    assert [o.id for o in client.list()] == [oid]
    got = client.get(oid)
    assert got.num_views == 1 and got.views[0].camera_id == "tablet"
    assert reacq.object_json(got)["views"] == 1
    ctl = os.environ.get("REACQ_CTL")
    if ctl:  # the one JSON form of every program (client/common/json.h)
        printed = subprocess.run([ctl, "--server", client.address, "--json", "get", str(oid)],
                                 capture_output=True, text=True, check=True).stdout
        assert json.loads(printed) == reacq.object_json(got)
    assert client.rename(oid, "crate").name == "crate"
    assert client.query("crate").id == oid

    info = client.info()
    assert info.api == "reacq.v1" and info.num_objects == 1 and info.limits.workers > 0
    client.register_camera("front", fx=500, fy=500, cx=256, cy=192)

    assert client.delete(oid).name == "crate"
    assert len(client.list()) == 0


def test_errors_carry_code_and_message(client):
    with pytest.raises(reacq.ReacqError) as e:
        client.get(12345)
    assert e.value.code == grpc.StatusCode.NOT_FOUND and e.value.code_name == "NOT_FOUND"
    assert "12345" in e.value.message
    with pytest.raises(reacq.ReacqError) as e:
        client.teach(BOX, [(0, 0), (1, 1)], "line")  # 2 points: not a polygon
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    with pytest.raises(reacq.ReacqError) as e:
        client.teach(b"not an image", GESTURE, "junk")
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    client.teach(BOX, GESTURE, "twice")
    with pytest.raises(reacq.ReacqError) as e:
        client.teach(BOX, GESTURE, "twice")
    assert e.value.code == grpc.StatusCode.ALREADY_EXISTS
    client.delete(client.query("twice").id)
    with pytest.raises(reacq.ReacqError) as e:  # a bad frame ends the stream with its code
        list(client.detect([b"\x89PNG garbage"]))
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT


def test_unreachable_server():
    with reacq.Client("127.0.0.1:1", timeout=5) as c:
        with pytest.raises(reacq.ReacqError) as e:
            c.list()
    assert e.value.code == grpc.StatusCode.UNAVAILABLE


def test_detect_stream_of_real_frames(client, frames):
    oid = client.teach(BOX, GESTURE, "box").object.id
    results = list(client.detect(frames, camera="front"))
    assert len(results) == len(frames) >= 1
    assert [r.sequence for r in results] == list(range(1, len(frames) + 1))
    found = [r for r in results if any(d.object_id == oid for d in r.detections)]
    # The demo's frames all show the box: the real scene and its warps (closer, rotated, at an
    # angle); at least the scene and most warps are reacquired.
    assert results[0] in found, results[0]
    assert len(found) >= max(1, len(frames) - 1), [len(r.detections) for r in results]
    for r in found:
        d = next(d for d in r.detections if d.object_id == oid)
        assert d.name == "box" and 0 < d.confidence <= 1 and len(d.polygon.points) == 4
        assert r.camera_id == "front" and r.image_width > 0 and r.processing_ms > 0
    seen = client.get(oid).last_seen
    assert seen.camera_id == "front"
    client.delete(oid)


def test_watch_sees_the_detect_stream(client, frames):
    oid = client.teach(BOX, GESTURE, "watched").object.id
    got = []
    ready = threading.Event()

    def watch():
        it = client.watch("cam-w", count=1)
        ready.set()
        got.extend(it)

    t = threading.Thread(target=watch)
    t.start()
    ready.wait(10)
    for _ in range(20):  # until the watcher is registered and receives one
        list(client.detect([frames[0]], camera="cam-w"))
        t.join(0.5)
        if not t.is_alive():
            break
    assert not t.is_alive() and len(got) == 1
    assert got[0].result.camera_id == "cam-w" and got[0].jpeg[:2] == b"\xff\xd8"
    assert any(d.object_id == oid for d in got[0].result.detections)
    client.delete(oid)


def test_tokens(tmp_path):
    tokens = tmp_path / "tokens.txt"
    tokens.write_text("admin " + "a" * 32 + "\ndetect " + "d" * 32 + "\n")
    proc, address = start_server(tmp_path / "s", "--auth-tokens", str(tokens))
    try:
        os.environ.pop("REACQ_TOKEN", None)
        with reacq.Client(address) as c:
            with pytest.raises(reacq.ReacqError) as e:
                c.list()
            assert e.value.code == grpc.StatusCode.UNAUTHENTICATED
        with reacq.Client(address, token="d" * 32) as c:
            assert len(c.list()) == 0
            with pytest.raises(reacq.ReacqError) as e:
                c.teach(BOX, GESTURE, "box")
            assert e.value.code == grpc.StatusCode.PERMISSION_DENIED
            assert len(list(c.detect([SAMPLES / "box_in_scene.png"]))[0].detections) == 0
        with reacq.Client(address, token="a" * 32) as c:
            assert c.teach(BOX, GESTURE, "box").object.name == "box"
    finally:
        stop_server(proc)


def test_examples(server, tmp_path, frames):
    folder = tmp_path / "folder"
    folder.mkdir()
    for f in frames:
        (folder / f.name).write_bytes(f.read_bytes())
    env = dict(os.environ)
    examples = SOURCE / "client" / "python" / "examples"
    for script in examples.glob("*.py"):
        assert len(script.read_text().splitlines()) < 30, script
    taught = subprocess.run(
        [sys.executable, str(examples / "teach.py"), server, str(BOX), "4,4 319,4 319,218 4,218",
         "example box"], capture_output=True, text=True, env=env, timeout=120)
    assert taught.returncode == 0, taught.stderr
    assert "example box" in taught.stdout
    streamed = subprocess.run([sys.executable, str(examples / "stream_folder.py"), server,
                               str(folder)], capture_output=True, text=True, env=env, timeout=120)
    assert streamed.returncode == 0, streamed.stderr
    assert streamed.stdout.count("example box") >= 1, streamed.stdout
    assert streamed.stdout.count("\n") == len(frames)
