#!/usr/bin/env python3
"""Convert a ROS 2 MCAP log (joint states and a camera) into a LeRobot v3.0 dataset laid
out as LeRobot writes one: a row per joint sample, the camera as one AV1 video (PyAV,
SVT-AV1, yuv420p, g=2, crf=30: LeRobot's encoder settings) holding, for each row, the
latest camera frame at or before it, as a LeRobot recorder keeps the newest frame at
each step. The camera's calibration is written beside the dataset as a ROS camera_info
YAML, and its pose (from /tf_static) as the --camera-pose value in camera_pose.txt.

    python3 scripts/mcap-to-lerobot.py fixtures/inspection.mcap OUT
      # needs: pip install mcap mcap-ros2-support av numpy pyarrow
"""
import json, sys, pathlib
import av, numpy as np, pyarrow as pa, pyarrow.parquet as pq
from mcap_ros2.reader import read_ros2_messages

KEY = "observation.images.camera"


def stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def main(log, out):
    out = pathlib.Path(out)
    joints, frames, info, pose, names = [], [], None, None, None
    for m in read_ros2_messages(log, topics=["/joint_states", "/camera/image_raw", "/camera/camera_info", "/tf_static"]):
        r, topic = m.ros_msg, m.channel.topic
        if topic == "/joint_states":
            names = names or list(r.name)
            joints.append((stamp(r.header), list(r.position)))
        elif topic == "/camera/image_raw":
            img = np.frombuffer(bytes(r.data), np.uint8).reshape(r.height, r.step)[:, : r.width * 3]
            frames.append((stamp(r.header), img.reshape(r.height, r.width, 3).copy()))
        elif topic == "/camera/camera_info" and info is None:
            info = r
        elif topic == "/tf_static":
            for t in r.transforms:
                if t.child_frame_id == info_frame(info, frames):
                    pose = t
    t0 = joints[0][0]
    n = len(joints)
    fps = 100
    times = np.array([(s - t0) * 1e-9 for s, _ in joints])
    h, w = frames[0][1].shape[:2]
    # The video: frame i is the newest camera image stamped at or before row i.
    vdir = out / "videos" / KEY / "chunk-000"
    vdir.mkdir(parents=True, exist_ok=True)
    c = av.open(str(vdir / "file-000.mp4"), "w")
    s = c.add_stream("libsvtav1", fps, options={"g": "2", "crf": "30"})
    s.pix_fmt, s.width, s.height = "yuv420p", w, h
    stamps = [f[0] for f in frames]
    k = 0
    for i, (js, _) in enumerate(joints):
        while k + 1 < len(frames) and stamps[k + 1] <= js:
            k += 1
        vf = av.VideoFrame.from_ndarray(frames[k][1], format="rgb24")
        vf.pts = i
        for p in s.encode(vf):
            c.mux(p)
    for p in s.encode():
        c.mux(p)
    c.close()
    duration = n / fps
    # The rows.
    ddir = out / "data" / "chunk-000"
    ddir.mkdir(parents=True, exist_ok=True)
    state = pa.FixedSizeListArray.from_arrays(
        pa.array(np.array([p for _, p in joints], np.float32).ravel()), len(names))
    rows = pa.table({
        "observation.state": state,
        "timestamp": pa.array(times.astype(np.float32)),
        "frame_index": pa.array(np.arange(n, dtype=np.int64)),
        "episode_index": pa.array(np.zeros(n, np.int64)),
        "index": pa.array(np.arange(n, dtype=np.int64)),
        "task_index": pa.array(np.zeros(n, np.int64)),
    })
    pq.write_table(rows, ddir / "file-000.parquet")
    edir = out / "meta" / "episodes" / "chunk-000"
    edir.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table({
        "episode_index": [0], "length": [n], "tasks": [["inspect"]],
        "data/chunk_index": [0], "data/file_index": [0],
        "dataset_from_index": [0], "dataset_to_index": [n],
        f"videos/{KEY}/chunk_index": [0], f"videos/{KEY}/file_index": [0],
        f"videos/{KEY}/from_timestamp": [0.0], f"videos/{KEY}/to_timestamp": [duration],
    }), edir / "file-000.parquet")
    feature = lambda dtype, shape, names=None, **kw: dict(dtype=dtype, shape=shape, names=names, **kw)
    (out / "meta" / "info.json").write_text(json.dumps({
        "codebase_version": "v3.0", "robot_type": "pr2", "total_episodes": 1,
        "total_frames": n, "total_tasks": 1, "chunks_size": 1000, "fps": fps,
        "splits": {"train": "0:1"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": {
            "observation.state": feature("float32", [len(names)], names),
            KEY: feature("video", [h, w, 3], ["height", "width", "channels"], info={
                "video.height": h, "video.width": w, "video.codec": "av1",
                "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "video.fps": fps,
                "video.channels": 3, "has_audio": False}),
            "timestamp": feature("float32", [1]),
            "frame_index": feature("int64", [1]),
            "episode_index": feature("int64", [1]),
            "index": feature("int64", [1]),
            "task_index": feature("int64", [1]),
        },
    }, indent=2) + "\n")
    (out / "meta" / "tasks.jsonl").write_text('{"task_index": 0, "task": "inspect"}\n')
    k9 = ", ".join(repr(float(x)) for x in info.k)
    p12 = ", ".join(repr(float(x)) for x in info.p)
    (out / "camera_info.yaml").write_text(
        f"image_width: {info.width}\nimage_height: {info.height}\ncamera_name: {info.header.frame_id}\n"
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{k9}]\n"
        f"distortion_model: {info.distortion_model}\n"
        f"distortion_coefficients:\n  rows: 1\n  cols: {len(info.d)}\n  data: [{', '.join(repr(float(x)) for x in info.d)}]\n"
        f"projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{p12}]\n")
    t, q = pose.transform.translation, pose.transform.rotation
    (out / "camera_pose.txt").write_text(",".join(repr(float(v)) for v in (t.x, t.y, t.z, q.x, q.y, q.z, q.w)) + "\n")
    print(f"{out}: {n} rows, {len(frames)} camera frames as {n} video frames at {fps} fps")


def info_frame(info, frames):
    return info.header.frame_id if info is not None else "camera_optical_frame"


main(*sys.argv[1:3])
