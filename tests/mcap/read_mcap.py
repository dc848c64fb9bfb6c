#!/usr/bin/env python3
"""Reads a vgyro MCAP recording with the independent Python readers (PyPI `mcap` 1.6.0 and
`mcap-ros2-support` 0.6.0) for tests/integration/mcap_out.rs, and prints JSON.

    read_mcap.py full FILE     every message of a finished file, decoded (indexed
                               reader); floats as their IEEE 754 bits
    read_mcap.py stream FILE   the records of a possibly truncated file, streamed; decodes
                               every message until the data ends, and says how it ended

Topics: <prefix>/imu (sensor_msgs/msg/Imu), <prefix>/average and <prefix>/gyro<i>
(geometry_msgs/msg/Vector3Stamped), <prefix>/health (diagnostic_msgs/msg/DiagnosticArray).
"""
import json
import struct
import sys

from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Schema
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.reader import read_ros2_messages


def bits(xs):
    """Each float as its IEEE 754 bits (an integer), so JSON carries it exactly."""
    return [struct.unpack("<q", struct.pack("<d", float(x)))[0] for x in xs]


def fields(topic, m):
    if topic.endswith("/imu"):
        return {
            "stamp": [m.header.stamp.sec, m.header.stamp.nanosec],
            "frame_id": m.header.frame_id,
            "q": bits([m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w]),
            "q_cov": bits(m.orientation_covariance),
            "w": bits([m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]),
            "w_cov": bits(m.angular_velocity_covariance),
            "a": bits([m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z]),
        }
    if topic.endswith("/health"):
        return {
            "stamp": [m.header.stamp.sec, m.header.stamp.nanosec],
            "status": [
                {
                    "level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level),
                    "name": s.name,
                    "message": s.message,
                    "values": {kv.key: kv.value for kv in s.values},
                }
                for s in m.status
            ],
        }
    return {
        "stamp": [m.header.stamp.sec, m.header.stamp.nanosec],
        "v": bits([m.vector.x, m.vector.y, m.vector.z]),
    }


def full(path):
    out = []
    for r in read_ros2_messages(path, log_time_order=False):
        d = fields(r.channel.topic, r.ros_msg)
        d["topic"] = r.channel.topic
        d["schema"] = r.schema.name
        d["log_time"] = r.log_time_ns
        out.append(d)
    return {"messages": out}


def stream(path):
    schemas, channels, decoders = {}, {}, {}
    factory = DecoderFactory()
    n, topics, ended = 0, {}, "end of file"
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels[rec.channel_id]
                    sc = schemas[ch.schema_id]
                    dec = decoders.get(sc.id)
                    if dec is None:
                        dec = decoders[sc.id] = factory.decoder_for(ch.message_encoding, sc)
                    fields(ch.topic, dec(rec.data))
                    n += 1
                    topics[ch.topic] = topics.get(ch.topic, 0) + 1
        except Exception as e:  # the truncated tail
            ended = f"{type(e).__name__}: {e}"
    return {"messages": n, "topics": topics, "ended": ended}


if __name__ == "__main__":
    mode, path = sys.argv[1], sys.argv[2]
    print(json.dumps(full(path) if mode == "full" else stream(path)))
