"""The camera's capture process: frames (a camera or a video file) -> MediaPipe Holistic
landmarks -> the SMPL-X fit (marrs.mocap.fit) -> the 30 fps grid -> actor frames over UDP
in the controller's own format. It runs in its own environment (`make capture`:
mediapipe 0.10.21 needs numpy < 2), as it would on a camera machine; `reactor run
--source camera:N | video:FILE` starts it as a child process."""
