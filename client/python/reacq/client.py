"""The typed wrapper over the generated stubs: reacq.Client."""
from __future__ import annotations

import os
import pathlib
import threading
import time
from dataclasses import dataclass
from typing import Iterable, Iterator, List, Optional, Sequence, Tuple, Union

import grpc

from reacq.v1 import reacq_pb2 as pb
from reacq.v1 import reacq_pb2_grpc as pb_grpc

# The largest message sent or accepted: the server's default max_message_bytes (a raw
# 4096x4096 BGRA frame plus headroom), as in client/common/channel.h.
MAX_MESSAGE_BYTES = 68 * 1024 * 1024

Image = Union[str, os.PathLike, bytes]
Polygon = Sequence[Tuple[float, float]]


class ReacqError(Exception):
    """A call the server refused or that failed: `code` (grpc.StatusCode), `message` (the
    server's), `code_name` ("NOT_FOUND", ...)."""

    def __init__(self, code: grpc.StatusCode, message: str, method: str = ""):
        self.code = code
        self.message = message
        self.method = method
        super().__init__(f"{method + ': ' if method else ''}{self.code_name}: {message}")

    @property
    def code_name(self) -> str:
        return self.code.name if self.code is not None else "UNKNOWN"


@dataclass
class Tls:
    """TLS to the server: `ca` the PEM CA that signed its certificate (None = the system's),
    `cert`/`key` a client certificate for mutual TLS, `server_name` the name to check when the
    address is not one in the certificate."""

    ca: Optional[str] = None
    cert: Optional[str] = None
    key: Optional[str] = None
    server_name: Optional[str] = None


@dataclass
class Frame:
    """One frame for detect(): an image file or encoded bytes, with optional metadata."""

    image: Image
    timestamp_ns: int = 0  # 0 = when the server receives it
    sequence: int = 0
    camera: str = ""  # "" = the stream's camera


def _read(path: Optional[str]) -> Optional[bytes]:
    return pathlib.Path(path).read_bytes() if path else None


def _image_bytes(image: Image) -> bytes:
    if isinstance(image, (bytes, bytearray)):
        return bytes(image)
    return pathlib.Path(image).read_bytes()


def _polygon(points: Polygon) -> pb.Polygon:
    return pb.Polygon(points=[pb.Point2(x=float(x), y=float(y)) for x, y in points])


class _TokenAuth(grpc.AuthMetadataPlugin):
    def __init__(self, token: str):
        self._header = (("authorization", "Bearer " + token),)

    def __call__(self, context, callback):
        callback(self._header, None)


class _TokenInterceptor(grpc.UnaryUnaryClientInterceptor, grpc.UnaryStreamClientInterceptor,
                        grpc.StreamUnaryClientInterceptor, grpc.StreamStreamClientInterceptor):
    """The bearer token on a plaintext channel (gRPC sends call credentials only over TLS)."""

    def __init__(self, token: str):
        self._header = ("authorization", "Bearer " + token)

    def _with_token(self, details):
        metadata = list(details.metadata or []) + [self._header]
        return details._replace(metadata=metadata) if hasattr(details, "_replace") else \
            _Details(details.method, details.timeout, metadata, details.credentials,
                     getattr(details, "wait_for_ready", None),
                     getattr(details, "compression", None))

    def intercept_unary_unary(self, continuation, details, request):
        return continuation(self._with_token(details), request)

    def intercept_unary_stream(self, continuation, details, request):
        return continuation(self._with_token(details), request)

    def intercept_stream_unary(self, continuation, details, requests):
        return continuation(self._with_token(details), requests)

    def intercept_stream_stream(self, continuation, details, requests):
        return continuation(self._with_token(details), requests)


class _Details(grpc.ClientCallDetails):
    def __init__(self, method, timeout, metadata, credentials, wait_for_ready, compression):
        self.method = method
        self.timeout = timeout
        self.metadata = metadata
        self.credentials = credentials
        self.wait_for_ready = wait_for_ready
        self.compression = compression


class Client:
    """A connection to reacq-server.

    address: "HOST:PORT" (default 127.0.0.1:50051). tls: None/False = plaintext (the server's
    loopback default), True = TLS trusting the system's CAs, a path = TLS trusting that PEM CA,
    or a reacq.Tls. token: the bearer token (default: $REACQ_TOKEN, if set). timeout: seconds
    for each unary call (streams have none).
    """

    def __init__(self, address: str = "127.0.0.1:50051", tls: Union[None, bool, str, Tls] = None,
                 token: Optional[str] = None, timeout: float = 60.0):
        self.address = address
        self.timeout = timeout
        if token is None:
            token = os.environ.get("REACQ_TOKEN") or None
        options = [("grpc.max_receive_message_length", MAX_MESSAGE_BYTES),
                   ("grpc.max_send_message_length", MAX_MESSAGE_BYTES)]
        if tls is True:
            tls = Tls()
        elif isinstance(tls, (str, os.PathLike)):
            tls = Tls(ca=str(tls))
        if tls:
            if bool(tls.cert) != bool(tls.key):
                raise ValueError("Tls: cert and key go together (mutual TLS needs both)")
            credentials = grpc.ssl_channel_credentials(
                root_certificates=_read(tls.ca), private_key=_read(tls.key),
                certificate_chain=_read(tls.cert))
            if token:
                credentials = grpc.composite_channel_credentials(
                    credentials, grpc.metadata_call_credentials(_TokenAuth(token)))
            if tls.server_name:
                options.append(("grpc.ssl_target_name_override", tls.server_name))
            self._channel = grpc.secure_channel(address, credentials, options=options)
        else:
            self._channel = grpc.insecure_channel(address, options=options)
            if token:
                self._channel = grpc.intercept_channel(self._channel, _TokenInterceptor(token))
        self._stub = pb_grpc.ReacquisitionStub(self._channel)

    # ---- lifetime -----------------------------------------------------------------------------
    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- calls --------------------------------------------------------------------------------
    def _call(self, method: str, request):
        try:
            return getattr(self._stub, method)(request, timeout=self.timeout)
        except grpc.RpcError as e:
            raise ReacqError(e.code(), e.details() or "", method) from None

    def teach(self, image: Image, polygon: Polygon, name: str, camera: str = "",
              add_view: bool = False) -> pb.TeachResponse:
        """Teaches `name` from the region of `image` (a file or encoded bytes) inside `polygon`
        ([(x, y), ...], image pixels, at least 3 points). add_view: a new view of the existing
        object `name`. Returns the TeachResponse (object, view_id, num_keypoints)."""
        request = pb.TeachRequest(
            frame=pb.Frame(camera_id=camera, timestamp_ns=time.time_ns(),
                           image=pb.Image(encoded=_image_bytes(image))),
            gesture=_polygon(polygon), name=name, add_view_to_existing=add_view)
        return self._call("Teach", request)

    def detect(self, frames: Iterable[Union[Image, Frame]], camera: str = "default",
               in_flight: int = 1) -> Iterator[pb.DetectResponse]:
        """Streams `frames` (files, encoded bytes or reacq.Frame) on one Detect stream and yields
        one DetectResponse per processed frame, as they arrive. Frames are read lazily, and at
        most `in_flight` are sent and not yet answered (1: every frame is processed, as for a
        recording; 2 for a live camera, whose stale frames the server then drops; 0: no limit).
        A frame the server could not process because of its own failure has error_code set
        (the stream goes on); a bad frame ends the stream with ReacqError."""
        window = threading.Semaphore(in_flight) if in_flight > 0 else None
        done = threading.Event()

        def requests():
            for i, f in enumerate(frames, 1):
                if not isinstance(f, Frame):
                    f = Frame(image=f)
                request = pb.DetectRequest(frame=pb.Frame(
                    camera_id=f.camera or camera, timestamp_ns=f.timestamp_ns,
                    sequence=f.sequence or i, image=pb.Image(encoded=_image_bytes(f.image))))
                while window is not None and not window.acquire(timeout=0.1):
                    if done.is_set():
                        return
                if done.is_set():
                    return
                yield request

        call = self._stub.Detect(requests())
        try:
            for response in call:
                if window is not None:
                    for _ in range(1 + response.frames_dropped):
                        window.release()
                yield response
        except grpc.RpcError as e:
            raise ReacqError(e.code(), e.details() or "", "Detect") from None
        finally:
            done.set()
            call.cancel()

    def watch(self, camera: str = "default", omit_image: bool = False,
              count: int = 0) -> Iterator[pb.WatchResponse]:
        """Yields the camera's processed frames (result, JPEG unless omit_image) as the server
        publishes them; stops after `count` (0 = until the caller stops iterating)."""
        call = self._stub.Watch(pb.WatchRequest(camera_id=camera, omit_image=omit_image))
        received = 0
        try:
            for response in call:
                yield response
                received += 1
                if count and received >= count:
                    return
        except grpc.RpcError as e:
            if e.code() != grpc.StatusCode.CANCELLED:
                raise ReacqError(e.code(), e.details() or "", "Watch") from None
        finally:
            call.cancel()

    def query(self, name: str) -> pb.ObjectInfo:
        """The object named `name` (exact, then case-insensitive); NOT_FOUND names the closest."""
        return self._call("QueryByName", pb.QueryByNameRequest(name=name))

    def list(self) -> List[pb.ObjectInfo]:
        return list(self._call("ListObjects", pb.ListObjectsRequest()).objects)

    def get(self, object_id: int) -> pb.ObjectInfo:
        return self._call("GetObject", pb.GetObjectRequest(id=object_id))

    def rename(self, object_id: int, new_name: str) -> pb.ObjectInfo:
        return self._call("RenameObject", pb.RenameObjectRequest(id=object_id, new_name=new_name))

    def delete(self, object_id: int) -> pb.ObjectInfo:
        """Deletes the object; returns it as it was."""
        return self._call("DeleteObject", pb.DeleteObjectRequest(id=object_id)).object

    def info(self) -> pb.ServerInfo:
        return self._call("GetServerInfo", pb.GetServerInfoRequest())

    def register_camera(self, camera: str, fx: float, fy: float, cx: float, cy: float,
                        distortion: Sequence[float] = ()) -> None:
        self._call("RegisterCamera", pb.RegisterCameraRequest(
            camera_id=camera, calibration=pb.CameraCalibration(
                fx=fx, fy=fy, cx=cx, cy=cy, distortion=list(distortion))))

    def wait_ready(self, timeout: float = 10.0) -> None:
        """Waits until the channel is connected; ReacqError UNAVAILABLE otherwise."""
        try:
            grpc.channel_ready_future(self._channel).result(timeout=timeout)
        except grpc.FutureTimeoutError:
            raise ReacqError(grpc.StatusCode.UNAVAILABLE,
                             f"cannot reach reacq-server at {self.address} within {timeout} s")


def _polygon_json(polygon: pb.Polygon) -> list:
    return [[p.x, p.y] for p in polygon.points]


def _pose_json(p: pb.Pose) -> dict:
    return {"x_m": p.x_m, "y_m": p.y_m, "z_m": p.z_m, "roll_rad": p.roll_rad,
            "pitch_rad": p.pitch_rad, "yaw_rad": p.yaw_rad}


def object_json(o: pb.ObjectInfo) -> dict:
    """The ObjectInfo in the JSON form every reacq program prints (reacqctl --json get, reacq-plan
    --json "object", the tablet's API: client/common/json.h)."""
    j = {"id": o.id, "name": o.name, "views": o.num_views, "num_keypoints": o.num_keypoints,
         "trackable_only": o.trackable_only, "created_ns": o.created_ns, "last_seen": None,
         "world": None}
    if o.HasField("last_seen"):
        s = o.last_seen
        j["last_seen"] = {"timestamp_ns": s.timestamp_ns, "camera_id": s.camera_id,
                          "polygon": _polygon_json(s.polygon), "confidence": s.confidence,
                          "view_id": s.view_id}
        if s.HasField("robot_pose"):
            j["last_seen"]["robot_pose"] = _pose_json(s.robot_pose)
    if o.HasField("world"):
        w = o.world
        j["world"] = {"x_m": w.x_m, "y_m": w.y_m, "z_m": w.z_m, "heading_rad": w.heading_rad}
    if o.views:
        views = []
        for v in o.views:
            view = {"id": v.id, "timestamp_ns": v.timestamp_ns, "camera_id": v.camera_id,
                    "from_user": v.from_user, "num_keypoints": v.num_keypoints,
                    "scale_to_teach": v.scale_to_teach, "gesture": _polygon_json(v.gesture),
                    "image_width": v.image_width, "image_height": v.image_height}
            if v.HasField("robot_pose"):
                view["robot_pose"] = _pose_json(v.robot_pose)
            views.append(view)
        j["view_list"] = views
    return j
