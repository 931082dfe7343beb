"""A camera endpoint for an Intel RealSense (D415 / D435 / D455), for `scenegrasp-robot --camera`.

    pip install pyrealsense2
    python client/examples/realsense_camera.py --port 8765 --width 848 --height 480
    scenegrasp-robot ... --camera http://127.0.0.1:8765

Serves GET /capture as the cell's camera endpoint does (scenegrasp_client.cameras.HttpDepthCamera):
an .npz with ``depth`` (H, W) float32 metres (0 = no reading) and ``K`` (3, 3) of the depth
stream. An example: no RealSense is attached where this project is tested, so this file is
checked by the linter only. The camera's pose is not its business: put the calibrated
camera-to-base pose (fixed camera) or the hand-eye transform (camera on the hand) in the cell file.
"""

from __future__ import annotations

import argparse
import io
from http.server import BaseHTTPRequestHandler, HTTPServer

import numpy as np


def main() -> None:
    import pyrealsense2 as rs

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--port", type=int, default=8765)
    p.add_argument("--width", type=int, default=848)
    p.add_argument("--height", type=int, default=480)
    args = p.parse_args()

    pipeline, config = rs.pipeline(), rs.config()
    config.enable_stream(rs.stream.depth, args.width, args.height, rs.format.z16, 30)
    profile = pipeline.start(config)
    scale = profile.get_device().first_depth_sensor().get_depth_scale()  # m per z16 unit (usually 0.001)
    intr = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
    K = np.array([[intr.fx, 0.0, intr.ppx], [0.0, intr.fy, intr.ppy], [0.0, 0.0, 1.0]])

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 (http.server's name)
            if self.path != "/capture":
                self.send_error(404)
                return
            frame = pipeline.wait_for_frames().get_depth_frame()
            depth = np.asanyarray(frame.get_data()).astype(np.float32) * scale
            buf = io.BytesIO()
            np.savez(buf, depth=depth, K=K)
            self.send_response(200)
            self.send_header("Content-Type", "application/octet-stream")
            self.send_header("Content-Length", str(buf.getbuffer().nbytes))
            self.end_headers()
            self.wfile.write(buf.getvalue())

    try:
        HTTPServer(("127.0.0.1", args.port), Handler).serve_forever()
    finally:
        pipeline.stop()


if __name__ == "__main__":
    main()
