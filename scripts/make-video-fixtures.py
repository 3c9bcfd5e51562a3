#!/usr/bin/env python3
"""Write the video fixtures as LeRobot writes a camera (PyAV, yuv420p; AV1 with SVT-AV1 at
LeRobot's settings g=2 crf=30, and H.264 with libx264 and B-frames, as older datasets
have), with PyAV's own decode of some frames beside them (rgb24), which
tests/video.rs compares Funnel's decode against.

    python3 scripts/make-video-fixtures.py fixtures/video   # needs `pip install av numpy`
"""
import json, sys, pathlib
import av, numpy as np

W, H, N, FPS = 64, 48, 40, 30
PICK = [0, 1, 2, 7, 20, 33, 39]


def frames(W=W, H=H, N=N):
    ys, xs = np.mgrid[0:H, 0:W]
    for i in range(N):
        img = np.zeros((H, W, 3), np.uint8)
        img[..., 0] = (xs * 255 // (W - 1) + i * 7) % 256
        img[..., 1] = ys * 255 // (H - 1)
        img[..., 2] = 128
        cx = 4 + (i * 3) % (W - 16)
        img[H // 3:H // 3 + 10, cx:cx + 10] = (250, 250, 20)
        yield img


def write(path, codec, opts, W=W, H=H, N=N):
    out = av.open(str(path), "w")
    s = out.add_stream(codec, FPS, options=opts)
    s.pix_fmt = "yuv420p"
    s.width, s.height = W, H
    for img in frames(W, H, N):
        for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
            out.mux(p)
    for p in s.encode():
        out.mux(p)
    out.close()


def reference(path, ref):
    c = av.open(str(path))
    st = c.streams.video[0]
    rgb, times = [], []
    for i, fr in enumerate(c.decode(st)):
        if i in PICK:
            rgb.append(fr.to_ndarray(format="rgb24").tobytes())
            times.append(float(fr.time))
    ref.with_suffix(".rgb").write_bytes(b"".join(rgb))
    ref.with_suffix(".json").write_text(json.dumps(
        {"width": W, "height": H, "frames": N, "fps": FPS, "picked": PICK, "times": times,
         "codec": st.codec_context.name, "pyav": av.__version__}, indent=1) + "\n")


def main():
    out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "fixtures/video")
    out.mkdir(parents=True, exist_ok=True)
    write(out / "av1.mp4", "libsvtav1", {"g": "2", "crf": "30"})
    write(out / "h264.mp4", "libx264", {"g": "12", "crf": "23", "bf": "2"})
    # One keyframe for 1,100 frames: a seek far into it is refused, stepping is not.
    write(out / "h264-long-gop.mp4", "libx264", {"g": "2000", "keyint_min": "2000", "sc_threshold": "0", "crf": "40", "bf": "0"}, W, H, 1100)
    # A codec Funnel does not decode (HEVC), to be named, not decoded.
    write(out / "hevc.mp4", "libx265", {"crf": "28"}, W, H, 4)
    # For benches/frames.rs: a camera's size as LeRobot records it.
    write(out / "av1-640x480.mp4", "libsvtav1", {"g": "2", "crf": "30"}, 640, 480, 60)
    for name in ["av1", "h264"]:
        reference(out / f"{name}.mp4", out / f"{name}-pyav")


main()
