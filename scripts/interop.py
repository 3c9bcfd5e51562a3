"""Interop with real third-party ROS 2 MCAP writers and readers, both directions.

Writes logs with `mcap-ros2-support` and `rosbags` (JointState, Image, CameraInfo,
TFMessage, a rosbag2 folder), checks that `funnel info`/`funnel run` read them, and
reads Funnel's simulator output back with the Python reader. Exit status 0 only if all
checks pass. Usage: python interop.py FUNNEL_BINARY FIXTURE WORKDIR
"""
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
from mcap_ros2.reader import read_ros2_messages
from mcap_ros2.writer import Writer as McapRos2Writer
from rosbags.rosbag2 import StoragePlugin, Writer as BagWriter
from rosbags.typesys import Stores, get_typestore

funnel, fixture, work = sys.argv[1], sys.argv[2], sys.argv[3]
os.makedirs(work, exist_ok=True)
ts = get_typestore(Stores.ROS2_HUMBLE)
T = ts.types
PR2 = ["torso_lift_joint", "r_shoulder_pan_joint", "r_shoulder_lift_joint", "r_upper_arm_roll_joint",
       "r_elbow_flex_joint", "r_forearm_roll_joint", "r_wrist_flex_joint", "r_wrist_roll_joint"]
# A real PR2 publishes many more joints, in its own order.
NAMES = ["head_pan_joint"] + PR2[::-1] + ["l_shoulder_pan_joint", "l_gripper_joint"]
N, RATE = 300, 50.0
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def stamp(i):
    ns = 1_700_000_000_000_000_000 + int(i * 1e9 / RATE)
    return ns, T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def header(i, frame=""):
    return T["std_msgs/msg/Header"](stamp=stamp(i)[1], frame_id=frame)


def positions(i):
    # Two proportional moves between poses, so the log is a small real demonstration.
    a = np.array([0.05, -0.4, 0.3, -0.6, -1.3, 0.2, -0.9, 0.1])
    b = np.array([0.10, -0.8, 0.5, -0.4, -1.0, 0.0, -0.6, 0.3])
    t = i / RATE
    x = a + (b - a) * (1 - math.exp(-3 * t)) if i < N // 2 else b + (a - b) * (1 - math.exp(-3 * (t - N / 2 / RATE)))
    m = dict(zip(PR2, x))
    return np.array([m.get(n, 0.0) for n in NAMES])


def messages():
    for i in range(N):
        ns, _ = stamp(i)
        js = T["sensor_msgs/msg/JointState"](header=header(i), name=NAMES, position=positions(i),
                                             velocity=np.array([], dtype=np.float64), effort=np.array([], dtype=np.float64))
        yield "/joint_states", "sensor_msgs/msg/JointState", js, ns
        if i % 5 == 0:
            img = T["sensor_msgs/msg/Image"](header=header(i, "cam_optical"), height=4, width=6, encoding="rgb8",
                                             is_bigendian=0, step=18, data=np.full(72, i % 255, dtype=np.uint8))
            yield "/cam/image_raw", "sensor_msgs/msg/Image", img, ns
            roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
            info = T["sensor_msgs/msg/CameraInfo"](header=header(i, "cam_optical"), height=4, width=6, distortion_model="plumb_bob",
                                                   d=np.zeros(5), k=np.array([5.0, 0, 3, 0, 5, 2, 0, 0, 1]), r=np.eye(3).flatten(),
                                                   p=np.array([5.0, 0, 3, 0, 0, 5, 2, 0, 0, 0, 1, 0]), binning_x=0, binning_y=0, roi=roi)
            yield "/cam/camera_info", "sensor_msgs/msg/CameraInfo", info, ns
    tf = T["geometry_msgs/msg/TransformStamped"](
        header=header(0, "base_link"), child_frame_id="cam_optical",
        transform=T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=0.1, y=0.0, z=1.4),
                                                   rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
    yield "/tf_static", "tf2_msgs/msg/TFMessage", T["tf2_msgs/msg/TFMessage"](transforms=[tf]), stamp(0)[0]


def to_dict(msg):
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, list):
        return [to_dict(m) for m in msg]
    if hasattr(msg, "__dataclass_fields__"):
        return {k: to_dict(getattr(msg, k)) for k in msg.__dataclass_fields__ if k != "__msgtype__"}
    return msg


# 1. mcap-ros2-support writes a bare .mcap.
p1 = os.path.join(work, "mcap_ros2_writer.mcap")
with open(p1, "wb") as f:
    w = McapRos2Writer(f)
    schemas = {}
    for topic, ty, msg, ns in messages():
        if ty not in schemas:
            schemas[ty] = w.register_msgdef(ty, ts.generate_msgdef(ty, ros_version=2)[0])
        w.write_message(topic=topic, schema=schemas[ty], message=to_dict(msg), log_time=ns, publish_time=ns)
    w.finish()

# 2. rosbags writes the same messages as a rosbag2 folder with MCAP storage, and as a
# sqlite3 bag (Humble's default storage).
def write_with_rosbags(path, version, plugin):
    if os.path.exists(path):
        import shutil
        shutil.rmtree(path)
    with BagWriter(path, version=version, storage_plugin=plugin) as w:
        conns = {}
        for topic, ty, msg, ns in messages():
            if topic not in conns:
                conns[topic] = w.add_connection(topic, ty, typestore=ts)
            w.write(conns[topic], ns, ts.serialize_cdr(msg, ty))


p2 = os.path.join(work, "rosbags_folder")
write_with_rosbags(p2, 9, StoragePlugin.MCAP)
p3 = os.path.join(work, "rosbags_sqlite3")
write_with_rosbags(p3, 8, StoragePlugin.SQLITE3)

runs = {}
for path in (p1, p2, p3):
    name = os.path.basename(path)
    out = subprocess.run([funnel, "info", "--json", path], capture_output=True, text=True)
    check(out.returncode == 0, f"funnel info {name}: {out.stderr.strip()}")
    if out.returncode != 0:
        continue
    info = json.loads(out.stdout)
    counts = {c["topic"]: c["count"] for c in info["channels"]}
    check(counts.get("/joint_states") == N and counts.get("/cam/image_raw") == N // 5, f"{name}: message counts {counts}")
    check(info["modelled_joints"] == PR2 and info["demonstration_problem"] is None, f"{name}: the 8 PR2 arm joints are modelled")
    out = subprocess.run([funnel, "run", "--no-save", "--particles", "100", "--json", path], capture_output=True, text=True)
    check(out.returncode == 0, f"funnel run {name}: {out.stderr.strip()[:300]}")
    if out.returncode == 0:
        r = json.loads(out.stdout)
        check(r["summary"]["samples"] == N, f"{name}: {r['summary']['samples']} samples loaded")
        check(any("velocities:" in n and "differences" in n for n in r["notes"]), f"{name}: velocities derived and said so")
        runs[name] = r
if "rosbags_folder" in runs and "rosbags_sqlite3" in runs:
    a, b = runs["rosbags_folder"], runs["rosbags_sqlite3"]
    check(a["program"] == b["program"] and a["summary"] == b["summary"] and a["steps"] == b["steps"],
          "the same messages as an MCAP bag and a sqlite3 bag give the same program and N_eff")

# 2c. rosbags reads a sqlite3 bag Funnel wrote.
p4 = os.path.join(work, "funnel_sqlite3")
if os.path.exists(p4):
    import shutil
    shutil.rmtree(p4)
out = subprocess.run([funnel, "simulate", "inspection", "--out", p4, "--storage", "sqlite3", "--moves", "4", "--seed", "2"],
                     capture_output=True, text=True)
check(out.returncode == 0, f"funnel simulate --storage sqlite3: {out.stderr.strip()[:300]}")
if out.returncode == 0:
    # rosbags opens only bags whose every topic is CDR: take out Funnel's JSON ground truth
    # and scene (in the database and in metadata.yaml) before reading the rest back.
    import sqlite3
    from ruamel.yaml import YAML
    for db in [f for f in os.listdir(p4) if f.endswith(".db3")]:
        c = sqlite3.connect(os.path.join(p4, db))
        c.execute("DELETE FROM messages WHERE topic_id IN (SELECT id FROM topics WHERE serialization_format != 'cdr')")
        c.execute("DELETE FROM topics WHERE serialization_format != 'cdr'")
        c.commit()
        c.close()
    yaml = YAML()
    with open(os.path.join(p4, "metadata.yaml")) as f:
        meta = yaml.load(f)
    info_ = meta["rosbag2_bagfile_information"]
    kept = [t for t in info_["topics_with_message_count"] if t["topic_metadata"]["serialization_format"] == "cdr"]
    info_["topics_with_message_count"] = kept
    info_["message_count"] = sum(t["message_count"] for t in kept)
    with open(os.path.join(p4, "metadata.yaml"), "w") as f:
        yaml.dump(meta, f)
    from rosbags.rosbag2 import Reader as BagReader
    with BagReader(p4) as r:
        conns = [c for c in r.connections if c.topic == "/joint_states"]
        n, first = 0, None
        for conn, t, raw in r.messages(connections=conns):
            n += 1
            if first is None:
                first = ts.deserialize_cdr(raw, conn.msgtype)
        check(n > 100 and first is not None and list(first.name)[:1] == PR2[:1],
              f"rosbags reads Funnel's sqlite3 bag: {n} JointState, first names {list(first.name) if first else None}")
        check(r.message_count == sum(1 for _ in r.messages()), "rosbags: the bag's metadata counts every message")

# 3. The Python reader reads Funnel's simulator output.
t0 = time.perf_counter()
joints = images = truth = 0
first = None
for m in read_ros2_messages(fixture, topics=["/joint_states", "/camera/image_raw"]):
    topic = m.channel.topic
    if topic == "/joint_states":
        joints += 1
        if first is None:
            first = (list(m.ros_msg.name), list(m.ros_msg.position), list(m.ros_msg.velocity))
    elif topic == "/camera/image_raw":
        images += 1
        assert len(m.ros_msg.data) == m.ros_msg.height * m.ros_msg.step
python_s = time.perf_counter() - t0
check(joints > 4000 and images > 1000, f"Python mcap-ros2 reader: {joints} JointState, {images} Image in {fixture}")
check(first is not None and first[0] == PR2 and len(first[1]) == 8 and len(first[2]) == 8, "first JointState has the 8 arm joints")

# Ground truth is plain JSON on its own channel.
from mcap.reader import make_reader
with open(fixture, "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(topics=["/funnel/ground_truth"]):
        truth += 1
        if truth == 1:
            gt = json.loads(message.data)
            check(schema.encoding == "jsonschema" and set(gt) >= {"sample", "segment", "object", "gain"}, f"ground truth {gt}")
check(truth == joints, f"one ground-truth message per joint sample ({truth})")

out = subprocess.run([funnel, "run", "--no-save", "--particles", "50", "--json", fixture], capture_output=True, text=True)
if out.returncode == 0:
    load_s = json.loads(out.stdout)["timings"]["load_s"]
    print(f"load time of {fixture}: funnel {load_s:.3f} s (JointState, Image, CameraInfo, tf, truth decoded), "
          f"Python mcap-ros2-support {python_s:.3f} s (JointState + Image decoded): ratio {python_s / load_s:.1f}x")

print(f"{len(failures)} failed" if failures else "interop: all checks passed")
sys.exit(1 if failures else 0)
