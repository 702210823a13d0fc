"""`reactor capture --camera N | --video FILE --to HOST:PORT`: a person in front of a camera
as actor frames for `reactor run --source udp://HOST:PORT`.

Frames -> MediaPipe (33 body + 2 x 21 hand landmarks: Pose on every frame and Hands where
the pose sees a hand, or Holistic with --graph holistic) -> the SMPL-X fit on the
project's skeleton (height from the landmarks, One-Euro filtered, occluded limbs hold
then relax to rest) -> the 30 fps grid on the capture clock -> the controller's UDP frame.
Nobody in view: no frames (the controller's watchdog holds) and a status line; the next
person starts a new segment. Runs in the capture environment (`make capture`, then
.venv-capture/bin/reactor capture ...): MediaPipe 0.10.21 needs numpy < 2. Prints a JSON
report (frames, landmark and fit times, capture-to-packet latency) at the end.
"""

from __future__ import annotations

import argparse
import json

from controller.capture.env import GRAPHS


def register(subparsers) -> None:
    p = subparsers.add_parser("capture", help="camera or video -> actor frames over UDP (capture env)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--camera", type=int, metavar="N", help="camera device N (/dev/videoN)")
    src.add_argument("--video", metavar="FILE", help="a video file, played at its own rate")
    p.add_argument("--to", help="controller address HOST:PORT to send frames to")
    p.add_argument("--out", help="also write the 30 fps actor frames to this .npz ([T, 56, 3])")
    p.add_argument("--seconds", type=float, help="stop after this many seconds")
    p.add_argument("--no-pace", dest="pace", action="store_false",
                   help="video: every frame as fast as it goes (timed by the video), not in real time")
    p.add_argument("--end", action="store_true",
                   help="send an end-of-stream packet when the video ends (the session then stops)")
    p.add_argument("--height", type=float, help="the subject's height [m] (default: from the landmarks)")
    p.add_argument("--graph", choices=GRAPHS, default=GRAPHS[0],
                   help="MediaPipe graph (default: pose+hands, the faster; holistic also runs the face mesh)")
    p.add_argument("--width", type=int, default=640, help="camera frame width (default: 640)")
    p.add_argument("--frame-height", type=int, default=480, help="camera frame height (default: 480)")
    p.set_defaults(func=run)


def run(args) -> int:
    from controller.capture.frames import camera_frames, video_frames
    from controller.capture.holistic import Landmarker
    from controller.capture.pipeline import Capture, run_capture
    from controller.errors import ControllerError
    from controller.sources.udp import parse_address
    from marrs.mocap.fit import FitConfig, LandmarkFit

    if not args.to and not args.out:
        raise ControllerError("say where the frames go: --to HOST:PORT and/or --out FILE.npz")
    to = parse_address(args.to) if args.to else None
    frames = (camera_frames(args.camera, args.width, args.frame_height) if args.camera is not None
              else video_frames(args.video, pace=args.pace))
    landmarker = Landmarker(static=False, graph=args.graph)
    try:
        capture = Capture(landmarker, LandmarkFit(FitConfig(height=args.height)))
        try:
            report = run_capture(capture, frames, to, args.seconds, end=args.end, out=args.out)
        except KeyboardInterrupt:
            report = capture.report()
    finally:
        landmarker.close()
    source = f"camera {args.camera}" if args.camera is not None else args.video
    print(json.dumps({"source": source, "to": args.to, **report}, indent=1))
    return 0
