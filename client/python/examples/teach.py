#!/usr/bin/env python3
"""Teach an object from an image: teach.py SERVER IMAGE "x1,y1 x2,y2 x3,y3 ..." NAME"""
import sys

import reacq

server, image, polygon, name = sys.argv[1:5]
points = [tuple(float(v) for v in p.split(",")) for p in polygon.split()]
with reacq.Client(server) as client:
    try:
        r = client.teach(image, points, name)
    except reacq.ReacqError as e:
        sys.exit(f"teach.py: {e.code_name}: {e.message}")
    print(f"taught '{r.object.name}' (object {r.object.id}): {r.num_keypoints} keypoints")
