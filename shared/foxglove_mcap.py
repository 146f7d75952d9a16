"""Robot recordings as MCAP files that Foxglove opens: link poses and joint states.

Used by motion_retarget (reference clips) and by train (policy rollouts). Built on
mcap-protobuf-support with the Foxglove protobuf schemas:

- link poses: ``foxglove.FrameTransforms`` on ``/tf``, one message per time step
  holding one ``foxglove.FrameTransform`` per link, each from ``world`` to the link
  (world poses, not parent-relative: a MuJoCo rollout has them directly as
  ``xpos``/``xquat`` and the Pinocchio side as ``oMf``; Foxglove's 3D panel resolves
  either form);
- joint states: ``foxglove.JointStates`` on ``/joint_states`` (name, position,
  velocity, optional effort per joint). foxglove-schemas-protobuf 0.4 ships this
  schema, so no private protobuf or JSON channel is needed.

Time stamps are nanoseconds on one recording timeline (``log_time``); the message
``timestamp`` fields carry the same instant.

Reading back: ``read_messages(path)`` yields ``(topic, log_time_ns, message)`` with
the protobuf messages decoded by ``mcap_protobuf.decoder.DecoderFactory``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.writer import Writer

TF_TOPIC = "/tf"
"""Topic of the link poses (foxglove.FrameTransforms)."""
JOINT_STATES_TOPIC = "/joint_states"
"""Topic of the joint states (foxglove.JointStates)."""
WORLD_FRAME = "world"
"""Parent frame of every link pose."""


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(seconds=int(t_ns // 1_000_000_000), nanos=int(t_ns % 1_000_000_000))


class McapRecorder:
    """Writes link poses and joint states to an MCAP file; use as a context manager."""

    def __init__(self, path: str | Path, *, profile: str = ""):
        self.path = Path(path)
        """Output file."""
        self._f = open(self.path, "wb")  # noqa: SIM115  (closed in close())
        self._w = Writer(self._f, profile=profile)
        self._closed = False

    def link_poses(self, t_ns: int, links: Sequence[str], positions: np.ndarray, quats_xyzw: np.ndarray,
                   topic: str = TF_TOPIC, parent: str = WORLD_FRAME) -> None:
        """One FrameTransforms message: ``parent`` -> each link; positions [N, 3] m, quaternions [N, 4] x y z w."""
        positions = np.asarray(positions, dtype=np.float64)
        quats_xyzw = np.asarray(quats_xyzw, dtype=np.float64)
        if positions.shape != (len(links), 3) or quats_xyzw.shape != (len(links), 4):
            raise ValueError(f"link_poses: expected positions [{len(links)}, 3] and quaternions "
                             f"[{len(links)}, 4], got {positions.shape} and {quats_xyzw.shape}")
        stamp = _stamp(t_ns)
        msg = FrameTransforms(transforms=[
            FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=name,
                           translation=Vector3(x=p[0], y=p[1], z=p[2]),
                           rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))
            for name, p, q in zip(links, positions.tolist(), quats_xyzw.tolist(), strict=True)])
        self._w.write_message(topic, msg, log_time=t_ns, publish_time=t_ns)

    def joint_states(self, t_ns: int, names: Sequence[str], position: np.ndarray,
                     velocity: np.ndarray | None = None, effort: np.ndarray | None = None,
                     topic: str = JOINT_STATES_TOPIC) -> None:
        """One JointStates message; arrays [J] in ``names`` order (rad, rad/s, N*m)."""
        n = len(names)
        cols = {"position": position, "velocity": velocity, "effort": effort}
        vals = {}
        for k, v in cols.items():
            if v is not None:
                v = np.asarray(v, dtype=np.float64)
                if v.shape != (n,):
                    raise ValueError(f"joint_states: {k}: expected [{n}], got {v.shape}")
                vals[k] = v.tolist()
        joints = []
        for i, name in enumerate(names):
            joints.append(JointState(name=name, **{k: v[i] for k, v in vals.items()}))
        self._w.write_message(topic, JointStates(timestamp=_stamp(t_ns), joints=joints), log_time=t_ns,
                              publish_time=t_ns)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """An MCAP metadata record (string -> string)."""
        self._w.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def close(self) -> None:
        """Write the index and footer and close the file."""
        if not self._closed:
            self._w.finish()
            self._f.close()
            self._closed = True

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def read_messages(path: str | Path, topics: Sequence[str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """Decoded ``(topic, log_time_ns, protobuf message)`` of an MCAP file, in log-time order."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=topics, log_time_order=True):
            yield channel.topic, message.log_time, decoded


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """Every metadata record of an MCAP file: name -> {key: value}."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
