"""Drawing a pose onto a frame (for previews)."""
from __future__ import annotations

import cv2
import numpy as np

from capture.pose.roi import rotation_2d
from capture.types import LM, PoseResult

#: BlazePose skeleton edges as (landmark, landmark) names
CONNECTIONS = tuple((LM[a], LM[b]) for a, b in (
    ("left_ear", "left_eye"), ("left_eye", "nose"), ("nose", "right_eye"), ("right_eye", "right_ear"),
    ("mouth_left", "mouth_right"),
    ("left_shoulder", "right_shoulder"), ("left_shoulder", "left_hip"), ("right_shoulder", "right_hip"),
    ("left_hip", "right_hip"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"), ("left_wrist", "left_index"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"), ("right_wrist", "right_index"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("left_ankle", "left_heel"),
    ("left_heel", "left_foot_index"), ("left_ankle", "left_foot_index"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"), ("right_ankle", "right_heel"),
    ("right_heel", "right_foot_index"), ("right_ankle", "right_foot_index"),
))
LEFT_BGR, RIGHT_BGR, MID_BGR = (255, 160, 0), (0, 140, 255), (230, 230, 230)
REJECTED_BGR = (120, 120, 120)


def _side(i: int) -> int:
    name = [n for n, j in LM.items() if j == i][0]
    return 0 if name.startswith("left") else 1 if name.startswith("right") else 2


#: the side of every landmark and the colour slot of every edge, looked up once: live, the
#: preview is drawn in the capture thread for every frame (the name search took 0.7 ms a frame)
_SIDES = tuple(_side(i) for i in range(max(LM.values()) + 1))
_EDGE_SIDES = tuple(_SIDES[a] if _SIDES[a] == _SIDES[b] else 2 for a, b in CONNECTIONS)


def draw_pose(image: np.ndarray, pose: PoseResult, min_visibility: float = 0.3, draw_roi: bool = True) -> np.ndarray:
    """A copy of `image` (H, W, 3) BGR with the skeleton (left blue, right orange), the crop
    and the presence score; a pose the gate rejected is drawn grey."""
    out = image.copy()
    scale = max(1, round(max(image.shape[:2]) / 480))
    pts = pose.landmarks_px
    colours = (LEFT_BGR, RIGHT_BGR, MID_BGR) if pose.present else (REJECTED_BGR,) * 3
    if np.all(np.isfinite(pts[:, :2])):
        px = np.round(pts[:, :2]).astype(int).tolist()
        vis = (np.asarray(pose.visibility) >= min_visibility).tolist()
        for (a, b), side in zip(CONNECTIONS, _EDGE_SIDES):
            if vis[a] and vis[b]:
                cv2.line(out, px[a], px[b], colours[side], 2 * scale, cv2.LINE_AA)
        for i, p in enumerate(px[:len(vis)]):
            if vis[i]:
                cv2.circle(out, p, 2 * scale, colours[_SIDES[i]], -1, cv2.LINE_AA)
    if draw_roi and pose.roi is not None:
        r = pose.roi
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * r.size / 2 @ rotation_2d(r.rotation).T + [r.cx, r.cy]
        cv2.polylines(out, [np.round(corners).astype(np.int32)], True, (80, 200, 80) if pose.present else REJECTED_BGR,
                      scale, cv2.LINE_AA)
    label = f"person {pose.presence:.2f}" if pose.present else f"no person ({pose.presence:.2f})"
    cv2.putText(out, label, (8, 22 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (255, 255, 255), 2 * scale, cv2.LINE_AA)
    return out
