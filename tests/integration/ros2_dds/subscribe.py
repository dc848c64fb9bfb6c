#!/usr/bin/env python3
"""A ROS 2 subscriber that is not vgyro's: Eclipse Cyclone DDS (PyPI `cyclonedds` 11.0.1,
which bundles its C library), with the ROS 2 message types declared here as IDL
dataclasses under their DDS names (rosidl's `pkg::msg::dds_::Name_`). For
tests/integration/ros2_dds.rs and the cost measurement in the README's ROS 2 section.

    subscribe.py --domain D --prefix /vgyro --gyros N --idle-s 2 --timeout-s 60

Subscribes to `rt<prefix>/imu`, `rt<prefix>/gyro<i>` (i < N) and `rt<prefix>/health`
(sensor-data QoS: best effort, keep last), prints `ready` on stderr once its readers
exist, and ends `idle-s` after the last sample (or at `timeout-s`); then prints JSON on
stdout: every sample with its receive time (ns since the UNIX epoch; an Imu also with its
DDS source timestamp, when vgyro wrote it), floats as their IEEE 754 bits so JSON carries
them exactly.

Discovery over loopback without multicast: run with CYCLONEDDS_URI naming a config that
sets the `lo` interface, AllowMulticast false and the peer 127.0.0.1
(tests/integration/ros2_dds/cyclonedds.xml).
"""
import argparse
import json
import struct
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64
    y: t.float64
    z: t.float64
    w: t.float64


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Imu_(IdlStruct, typename="sensor_msgs::msg::dds_::Imu_"):
    header: Header
    orientation: Quaternion
    orientation_covariance: t.array[t.float64, 9]
    angular_velocity: Vector3
    angular_velocity_covariance: t.array[t.float64, 9]
    linear_acceleration: Vector3
    linear_acceleration_covariance: t.array[t.float64, 9]


@dataclass
class Vector3Stamped_(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3Stamped_"):
    header: Header
    vector: Vector3


@dataclass
class KeyValue_(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str
    value: str


@dataclass
class DiagnosticStatus_(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: t.byte
    name: str
    message: str
    hardware_id: str
    values: t.sequence[KeyValue_]


@dataclass
class DiagnosticArray_(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header
    status: t.sequence[DiagnosticStatus_]


def bits(xs):
    return [struct.unpack("<q", struct.pack("<d", float(x)))[0] for x in xs]


def stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def vec(v):
    return [v.x, v.y, v.z]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--prefix", default="/vgyro")
    ap.add_argument("--gyros", type=int, default=0)
    ap.add_argument("--idle-s", type=float, default=2.0)
    ap.add_argument("--timeout-s", type=float, default=60.0)
    a = ap.parse_args()
    dp = DomainParticipant(a.domain)
    qos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1000))
    readers = {"imu": DataReader(dp, Topic(dp, f"rt{a.prefix}/imu", Imu_), qos=qos)}
    readers["health"] = DataReader(
        dp, Topic(dp, f"rt{a.prefix}/health", DiagnosticArray_), qos=qos
    )
    for i in range(a.gyros):
        readers[f"gyro{i}"] = DataReader(
            dp, Topic(dp, f"rt{a.prefix}/gyro{i}", Vector3Stamped_), qos=qos
        )
    # Woken by data (a wait set), so the receive time is not a polling period late.
    ws = WaitSet(dp)
    for r in readers.values():
        ws.attach(ReadCondition(r, SampleState.NotRead | ViewState.Any | InstanceState.Any))
    print("ready", file=sys.stderr, flush=True)
    out = {k: [] for k in readers}
    t0 = time.monotonic()
    last = None
    while True:
        now = time.monotonic()
        if now - t0 > a.timeout_s or (last is not None and now - last > a.idle_s):
            break
        got = False
        for name, r in readers.items():
            for m in r.take(N=1000):
                recv = time.time_ns()
                if not hasattr(m, "header"):
                    continue  # an InvalidSample: the writer went away
                got = True
                if name == "imu":
                    out[name].append(
                        {
                            "stamp": stamp(m.header),
                            "recv": recv,
                            # vgyro's DDS write time (RTPS source timestamp), same clock.
                            "sent": m.sample_info.source_timestamp,
                            "frame_id": m.header.frame_id,
                            "q": bits(
                                [m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w]
                            ),
                            "q_cov": bits(m.orientation_covariance),
                            "w": bits(vec(m.angular_velocity)),
                            "w_cov": bits(m.angular_velocity_covariance),
                            "a": bits(vec(m.linear_acceleration)),
                        }
                    )
                elif name == "health":
                    out[name].append(
                        {
                            "stamp": stamp(m.header),
                            "status": [
                                {
                                    "level": int(s.level),
                                    "name": s.name,
                                    "message": s.message,
                                    "values": {kv.key: kv.value for kv in s.values},
                                }
                                for s in m.status
                            ],
                        }
                    )
                else:
                    out[name].append({"stamp": stamp(m.header), "v": bits(vec(m.vector))})
        if got:
            last = time.monotonic()
        else:
            ws.wait(duration(milliseconds=50))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
