"""Python client of reacq-server (the reacq.v1 gRPC API).

    import reacq
    with reacq.Client("127.0.0.1:50051") as c:
        box = c.teach("box.png", [(4, 4), (319, 4), (319, 218), (4, 218)], "box")
        for result in c.detect(["scene1.png", "scene2.png"]):
            for d in result.detections:
                print(d.name, d.confidence)

Messages are the generated protobuf classes of proto/reacq/v1/reacq.proto (reacq.v1.reacq_pb2,
generated at build time with grpc_tools); server errors raise reacq.ReacqError, which carries
the gRPC status code and the server's message.
"""
from reacq.client import Client, Frame, ReacqError, Tls, object_json
from reacq.v1 import reacq_pb2 as pb

__all__ = ["Client", "Frame", "ReacqError", "Tls", "object_json", "pb"]
