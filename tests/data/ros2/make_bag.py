#!/usr/bin/env python3
# SPDX-License-Identifier: MPL-2.0
"""Writes tests/data/ros2/walk, a ROS 2 bag (rosbag2, MCAP storage) for posesidecar's tests,
with rosbags (PyPI, Apache-2.0), a ROS 2 bag library of its own, so that the bag is written by
that ecosystem's tools and not by our code:

    python3 -m venv /tmp/rb && /tmp/rb/bin/pip install rosbags==0.11.9
    /tmp/rb/bin/python tests/data/ros2/make_bag.py

A robot drives a circle of 1 m radius about its odometry's origin at 0.5 rad/s for 6 s, its
heading along the circle, stamps from 1,700,000,000 s (epoch time, as a robot's clock gives):
- /tf (tf2_msgs/msg/TFMessage): map -> odom at 2 Hz (2 m along x, turned 30 degrees about z),
  odom -> base_link at 20 Hz;
- /tf_static: base_link -> camera_optical, once (0.2 m ahead, 0.4 m up; z forward, x right,
  y down, as ROS's optical frames are);
- /camera/pose (geometry_msgs/msg/PoseStamped): camera_optical in map at 10 Hz;
- /odom (nav_msgs/msg/Odometry): base_link in odom at 20 Hz;
- /camera/image (sensor_msgs/msg/Image): a 2x2 image at 1 Hz, a type posesidecar does not read.
tests/posesidecar.rs computes the same poses and checks what posesidecar reads against them.
"""

import math
import shutil
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

T0 = 1_700_000_000
DURATION = 6.0
OUT = Path(__file__).resolve().parent / "walk"

store = get_typestore(Stores.ROS2_HUMBLE)
Time = store.types["builtin_interfaces/msg/Time"]
Header = store.types["std_msgs/msg/Header"]
Vector3 = store.types["geometry_msgs/msg/Vector3"]
Point = store.types["geometry_msgs/msg/Point"]
Quaternion = store.types["geometry_msgs/msg/Quaternion"]
Transform = store.types["geometry_msgs/msg/Transform"]
TransformStamped = store.types["geometry_msgs/msg/TransformStamped"]
TFMessage = store.types["tf2_msgs/msg/TFMessage"]
Pose = store.types["geometry_msgs/msg/Pose"]
PoseStamped = store.types["geometry_msgs/msg/PoseStamped"]
PoseWithCovariance = store.types["geometry_msgs/msg/PoseWithCovariance"]
Twist = store.types["geometry_msgs/msg/Twist"]
TwistWithCovariance = store.types["geometry_msgs/msg/TwistWithCovariance"]
Odometry = store.types["nav_msgs/msg/Odometry"]
Image = store.types["sensor_msgs/msg/Image"]


def stamp(t):
    ns = round(t * 1e9)
    return Time(sec=T0 + ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def yaw(deg):
    h = math.radians(deg) / 2
    return (0.0, 0.0, math.sin(h), math.cos(h))


def mul(a, b):
    x1, y1, z1, w1 = a
    x2, y2, z2, w2 = b
    return (
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    )


def rotate(q, v):
    x, y, z = mul(mul(q, (*v, 0.0)), (-q[0], -q[1], -q[2], q[3]))[:3]
    return (x, y, z)


def compose(a, b):
    (pa, qa), (pb, qb) = a, b
    r = rotate(qa, pb)
    return ((pa[0] + r[0], pa[1] + r[1], pa[2] + r[2]), mul(qa, qb))


MAP_ODOM = ((2.0, 0.0, 0.0), yaw(30.0))
# Optical axes in the robot's: z forward (its x), x right (its -y), y down (its -z).
BASE_CAMERA = ((0.2, 0.0, 0.4), (-0.5, 0.5, -0.5, 0.5))


def odom_base(t):
    a = 0.5 * t
    return ((math.cos(a), math.sin(a), 0.0), yaw(math.degrees(a) + 90.0))


def camera_in_map(t):
    return compose(compose(MAP_ODOM, odom_base(t)), BASE_CAMERA)


def transform(t, parent, child, p):
    (x, y, z), (qx, qy, qz, qw) = p
    return TransformStamped(
        header=Header(stamp=stamp(t), frame_id=parent),
        child_frame_id=child,
        transform=Transform(
            translation=Vector3(x=x, y=y, z=z),
            rotation=Quaternion(x=qx, y=qy, z=qz, w=qw),
        ),
    )


def pose(p):
    (x, y, z), (qx, qy, qz, qw) = p
    return Pose(
        position=Point(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)
    )


def main():
    shutil.rmtree(OUT, ignore_errors=True)
    messages = []  # (t, topic, message)
    for k in range(int(DURATION * 2) + 1):
        t = k / 2
        messages.append((t, "/tf", TFMessage(transforms=[transform(t, "map", "odom", MAP_ODOM)])))
    for k in range(int(DURATION * 20) + 1):
        t = k / 20
        messages.append(
            (t, "/tf", TFMessage(transforms=[transform(t, "odom", "base_link", odom_base(t))]))
        )
        messages.append(
            (
                t,
                "/odom",
                Odometry(
                    header=Header(stamp=stamp(t), frame_id="odom"),
                    child_frame_id="base_link",
                    pose=PoseWithCovariance(pose=pose(odom_base(t)), covariance=np.zeros(36)),
                    twist=TwistWithCovariance(
                        twist=Twist(
                            linear=Vector3(x=0.5, y=0.0, z=0.0),
                            angular=Vector3(x=0.0, y=0.0, z=0.5),
                        ),
                        covariance=np.zeros(36),
                    ),
                ),
            )
        )
    for k in range(int(DURATION * 10) + 1):
        t = k / 10
        messages.append(
            (
                t,
                "/camera/pose",
                PoseStamped(header=Header(stamp=stamp(t), frame_id="map"), pose=pose(camera_in_map(t))),
            )
        )
    for k in range(int(DURATION) + 1):
        messages.append(
            (
                float(k),
                "/camera/image",
                Image(
                    header=Header(stamp=stamp(k), frame_id="camera_optical"),
                    height=2,
                    width=2,
                    encoding="rgb8",
                    is_bigendian=0,
                    step=6,
                    data=np.full(12, 128, dtype=np.uint8),
                ),
            )
        )
    messages.append(
        (
            0.0,
            "/tf_static",
            TFMessage(transforms=[transform(0.0, "base_link", "camera_optical", BASE_CAMERA)]),
        )
    )
    types = {
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/odom": "nav_msgs/msg/Odometry",
        "/camera/pose": "geometry_msgs/msg/PoseStamped",
        "/camera/image": "sensor_msgs/msg/Image",
    }
    with Writer(OUT, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {
            topic: writer.add_connection(topic, msgtype, typestore=store)
            for topic, msgtype in types.items()
        }
        # Logged in the order a recorder receives them: by time.
        for t, topic, msg in sorted(messages, key=lambda m: m[0]):
            data = store.serialize_cdr(msg, types[topic])
            writer.write(connections[topic], (T0 * 10**9) + round(t * 1e9), data)


if __name__ == "__main__":
    main()
