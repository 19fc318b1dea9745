#!/usr/bin/env python3
"""The arm-vision red-candy pipeline in Python with opencv-python, for comparison.

Same steps and defaults as `arm_vision::detect` (crates/arm-vision/src/detect.rs): HSV
bands H 0..4 and 170..180, S >= 150, V >= 25; opening 5 px and closing 7 px (elliptic);
external contours; area 300..40000 px^2, circularity >= 0.2, convexity >= 0.75; regions
with convexity < 0.93 split at the cores of their distance transform (fractions 0.5..0.8),
then by area; the mask either on the whole frame or coarse-to-fine (4x subsampled frame
first, exact mask only in windows around what it shows).

Not part of `make test`. Needs `pip install opencv-python-headless numpy`.

    # frames: the ones benches/vision.rs renders
    ARM_VISION_WRITE_FRAMES=/tmp/frames cargo bench --bench vision -- --warm-up-time 1 \\
        --measurement-time 1 pixels_to_plane
    python3 scripts/vision_peer.py /tmp/frames/frame-*.png

Prints, per frame, the red count and the median time per detection on one thread.
"""

import argparse
import sys
import time

import cv2
import numpy as np

BANDS = [((0, 150, 25), (4, 255, 255)), ((170, 150, 25), (180, 255, 255))]
OPEN_PX, CLOSE_PX = 5, 7
MIN_AREA, MAX_AREA = 300.0, 40000.0
MIN_CIRC, MIN_CONV = 0.2, 0.75
SPLIT_BELOW, CORE_FRAC = 0.93, 0.5
K_OPEN = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (OPEN_PX, OPEN_PX))
K_CLOSE = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (CLOSE_PX, CLOSE_PX))


def mask_raw(bgr):
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    m = cv2.inRange(hsv, BANDS[0][0], BANDS[0][1])
    for lo, hi in BANDS[1:]:
        m = cv2.bitwise_or(m, cv2.inRange(hsv, lo, hi))
    return m


def mask_full(bgr):
    m = mask_raw(bgr)
    m = cv2.morphologyEx(m, cv2.MORPH_OPEN, K_OPEN)
    return cv2.morphologyEx(m, cv2.MORPH_CLOSE, K_CLOSE)


def masks_coarse_to_fine(bgr):
    step = 4
    h, w = bgr.shape[:2]
    small = cv2.resize(bgr, (w // step, h // step), interpolation=cv2.INTER_NEAREST)
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask_raw(small), connectivity=8)
    if n > 300:
        return [((0, 0), mask_full(bgr))]
    reach = 2 * (OPEN_PX // 2 + CLOSE_PX // 2)
    outer = reach + step + CLOSE_PX // 2 + 4
    sx, sy = w / small.shape[1], h / small.shape[0]
    wins = []
    for l, t, bw, bh, _ in stats[1:]:
        x0 = max(int(np.floor(l * sx)) - outer, 0)
        y0 = max(int(np.floor(t * sy)) - outer, 0)
        x1 = min(int(np.ceil((l + bw) * sx)) + outer, w)
        y1 = min(int(np.ceil((t + bh) * sy)) + outer, h)
        wins.append([x0, y0, x1, y1])
    merged = True
    while merged:
        merged = False
        for i in range(len(wins)):
            for j in range(i + 1, len(wins)):
                a, b = wins[i], wins[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    wins[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    wins.pop(j)
                    merged = True
                    break
            if merged:
                break
    out = []
    for x0, y0, x1, y1 in wins:
        part = mask_full(bgr[y0:y1, x0:x1])
        if x0 > 0:
            part[:, :reach] = 0
        if y0 > 0:
            part[:reach, :] = 0
        if x1 < w:
            part[:, -reach:] = 0
        if y1 < h:
            part[-reach:, :] = 0
        out.append(((x0, y0), part))
    return out


def shape(c):
    mo = cv2.moments(c)
    area = abs(mo["m00"])
    per = cv2.arcLength(c, True)
    hull_area = cv2.contourArea(cv2.convexHull(c))
    circ = 4 * np.pi * area / per**2 if per > 0 else 0.0
    conv = min(area / hull_area, 1.0) if hull_area > 0 else 0.0
    cen = (mo["m10"] / mo["m00"], mo["m01"] / mo["m00"]) if area > 0 else tuple(c[0][0])
    return {"c": c, "area": area, "circ": circ, "conv": conv, "cen": cen, "bbox": cv2.boundingRect(c)}


def region(s, pad=2):
    x, y, w, h = s["bbox"]
    roi = np.zeros((h + 2 * pad, w + 2 * pad), np.uint8)
    cv2.drawContours(roi, [s["c"]], 0, 255, cv2.FILLED, offset=(pad - x, pad - y))
    return roi, (x - pad, y - pad)


def largest(part, off):
    cs, _ = cv2.findContours(part, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE, offset=off)
    return max((shape(c) for c in cs), key=lambda s: s["area"], default=None)


def split(s):
    roi, off = region(s)
    dist = cv2.distanceTransform(roi, cv2.DIST_L2, 3)
    mx = dist.max()
    f = CORE_FRAC
    while f < 0.86:
        core = (dist > f * mx).astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(core, connectivity=8)
        keep = 0.3 if f > CORE_FRAC else 0.1
        min_core = max(np.pi * ((1 - f) * mx) ** 2 * keep, 4.0)
        ids = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_core]
        if len(ids) >= 2:
            to_core = np.stack([cv2.distanceTransform((labels != i).astype(np.uint8), cv2.DIST_L2, 3) for i in ids])
            owner = np.argmin(to_core, axis=0)
            parts = [largest(((owner == k) & (roi > 0)).astype(np.uint8) * 255, off) for k in range(len(ids))]
            return [p for p in parts if p is not None]
        f += 0.1
    return None


def split_by_area(s, single):
    ratio = s["area"] / single
    if not 1.6 <= ratio <= 8.0:
        return None
    k = int(round(ratio))
    roi, off = region(s)
    mo = cv2.moments(roi, True)
    cx, cy = mo["m10"] / mo["m00"], mo["m01"] / mo["m00"]
    th = 0.5 * np.arctan2(2 * mo["mu11"], mo["mu20"] - mo["mu02"])
    ys, xs = np.nonzero(roi)
    t = (xs - cx) * np.cos(th) + (ys - cy) * np.sin(th)
    order = np.argsort(t, kind="stable")
    parts = []
    for chunk in np.array_split(order, k):
        p = np.zeros_like(roi)
        p[ys[chunk], xs[chunk]] = 255
        q = largest(p, off)
        if q is not None:
            parts.append(q)
    return parts


def detect(bgr, coarse_to_fine=True):
    parts = masks_coarse_to_fine(bgr) if coarse_to_fine else [((0, 0), mask_full(bgr))]
    shapes = []
    for off, m in parts:
        cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE, offset=off)
        shapes += [s for s in map(shape, cs) if s["area"] >= MIN_AREA]
    convex = sorted(s["area"] for s in shapes if s["conv"] >= SPLIT_BELOW)
    single = convex[len(convex) // 2] if convex else None
    blobs = []
    for s in shapes:
        group = [s]
        for _ in range(3):
            nxt, changed = [], False
            for p in group:
                sp = split(p) if p["conv"] < SPLIT_BELOW else None
                if sp:
                    nxt += sp
                    changed = True
                else:
                    nxt.append(p)
            group = nxt
            if not changed:
                break
        if single is not None:
            nxt = []
            for p in group:
                sp = split_by_area(p, single) if p["conv"] < SPLIT_BELOW else None
                nxt += sp if sp else [p]
            group = nxt
        for p in group:
            if MIN_AREA <= p["area"] <= MAX_AREA and p["circ"] >= MIN_CIRC and p["conv"] >= MIN_CONV:
                x, y, w, h = p["bbox"]
                mk = np.zeros((h, w), np.uint8)
                cv2.drawContours(mk, [p["c"]], 0, 255, cv2.FILLED, offset=(-x, -y))
                mean = cv2.mean(bgr[y : y + h, x : x + w], mk)[:3]
                blobs.append({"centroid_px": p["cen"], "area_px": p["area"], "mean_bgr": mean})
    blobs.sort(key=lambda b: (b["centroid_px"][1], b["centroid_px"][0]))
    return blobs


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("frames", nargs="+")
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    cv2.setNumThreads(a.threads)
    print(f"opencv-python {cv2.__version__}, {a.threads} thread(s), {a.runs} runs per frame")
    for path in a.frames:
        bgr = cv2.imread(path, cv2.IMREAD_COLOR)
        if bgr is None:
            sys.exit(f"cannot read {path}")
        for c2f in (True, False):
            blobs = detect(bgr, c2f)
            ts = []
            for _ in range(a.runs):
                t0 = time.perf_counter()
                detect(bgr, c2f)
                ts.append(time.perf_counter() - t0)
            mode = "coarse-to-fine" if c2f else "whole frame"
            print(f"{path}: {bgr.shape[1]}x{bgr.shape[0]} {mode:14s} {len(blobs):2d} red, min {min(ts) * 1e3:.2f} ms, "
                  f"median {np.median(ts) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
