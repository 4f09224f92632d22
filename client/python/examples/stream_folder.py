#!/usr/bin/env python3
"""Stream a folder of images on one Detect stream and print the detections:
stream_folder.py SERVER FOLDER [CAMERA]"""
import pathlib
import sys

import reacq

server, folder = sys.argv[1:3]
camera = sys.argv[3] if len(sys.argv) > 3 else "default"
files = sorted(p for p in pathlib.Path(folder).iterdir()
               if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
with reacq.Client(server) as client:
    for path, result in zip(files, client.detect(files, camera=camera)):
        found = ", ".join(f"{d.name} {d.confidence:.2f}" for d in result.detections)
        print(f"{path.name}: {found or 'nothing'} ({result.processing_ms:.0f} ms)")
