"""Follow a line drawn on the table with the stylus, on armcore's task kit.

The simulated camera looks down on a sine drawn in pen; the line's centreline is found in
the image, mapped to the table with the camera pose, and traced at 20 mm/s touching the
table. Prints the figure: the measured tip's distance from the drawn line, mm.
Usage: python examples/trace.py [SEED]
"""

import sys

import numpy as np

import armcore

SEED = int(sys.argv[1]) if len(sys.argv) > 1 else 1
PEN = 0.0015  # pen width, m (the task's default)

q_view, cam = armcore.camera_view([0.145, 0.0], 0.15)
rng = np.random.default_rng(SEED)
s = np.linspace(-0.5, 0.5, 200)
u = rng.uniform(0, 2 * np.pi)
amp, waves = rng.uniform(0.08, 0.2), rng.uniform(0.5, 1.5)
# A chord of 50 mm about the table point under the camera's principal point.
k = armcore.c270_intrinsics()  # the principal point: the table point under the camera's axis
centre = armcore.back_project([k["cx"], k["cy"]], cam)[:2]
along = np.c_[s, amp * np.sin(2 * np.pi * waves * s)] * 0.05
rot = np.array([[np.cos(u), -np.sin(u)], [np.sin(u), np.cos(u)]])
line = centre + along @ rot.T

with armcore.Session.simulated(candies=0) as session:
    session.draw([{"line": {"points_m": line, "width_m": PEN}}])
    session.move_to(q_view)
    found = armcore.find_line(session.look(), session.camera_pose(), PEN)
    tips = np.array(session.trace(found, speed=0.02)["tips_m"])

# Distance of every measured tip from the drawn polyline (the table at z = 0).
a, b = line[:-1], line[1:]
t = np.clip(np.einsum("nij,ij->ni", tips[:, None, :2] - a, b - a) / ((b - a) ** 2).sum(1), 0, 1)
d_xy = np.linalg.norm(tips[:, None, :2] - (a + t[..., None] * (b - a)), axis=2).min(1)
d = np.hypot(d_xy, tips[:, 2]) * 1000
print(f"trace: {len(found)} points found, {len(tips)} tips: max {d.max():.3f} mm, rms {np.sqrt((d**2).mean()):.3f} mm")
