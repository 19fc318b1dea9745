"""Touch the centres of circles drawn on the table, on armcore's task kit.

Three circles are drawn in pen where the simulated camera looks; each is found in the
image (ellipse fits; circle fits on the table plane) and its centre touched. Prints the
figure: each touch's distance from the true centre, mm.
Usage: python examples/rings.py [SEED]
"""

import sys

import numpy as np

import armcore

SEED = int(sys.argv[1]) if len(sys.argv) > 1 else 1
PEN = 0.0015  # pen width, m

q_view, cam = armcore.camera_view([0.145, 0.0], 0.15)
k = armcore.c270_intrinsics()  # the principal point: the table point under the camera's axis
centre = armcore.back_project([k["cx"], k["cy"]], cam)[:2]
rng = np.random.default_rng(SEED)
angles = rng.uniform(0, 2 * np.pi) + np.array([0, 2, 4]) * np.pi / 3
circles = [(centre + 0.018 * np.array([np.cos(a), np.sin(a)]), rng.uniform(0.005, 0.008)) for a in angles]

with armcore.Session.simulated(candies=0) as session:
    session.draw([{"ring": {"centre_m": c, "radius_m": r, "width_m": PEN}} for c, r in circles])
    session.move_to(q_view)
    rings = armcore.find_rings(session.look(), session.camera_pose(), PEN)
    touched = [np.array(session.touch(ring["centre_m"])["tip_m"]) for ring in rings]

errors = []
for tip in touched:
    c, r = min(circles, key=lambda cr: np.linalg.norm(cr[0] - tip[:2]))
    errors.append(np.hypot(np.linalg.norm(c - tip[:2]), tip[2]) * 1000)
hit = {min(range(3), key=lambda k: np.linalg.norm(circles[k][0] - t[:2])) for t in touched}
print(f"rings: {len(rings)} found, {len(hit)} of {len(circles)} touched: max {max(errors):.3f} mm, mean {np.mean(errors):.3f} mm")
