#!/usr/bin/env python3
"""The arm-vision candy pipeline in Python with opencv-python, for comparison.

Same steps and defaults as `arm_vision::detect` with the colour model
(crates/arm-vision/src/colour.rs, candies.rs):
1. light: the frame subsampled 8x (area), a maximum filter 136 px wide (elliptic), a box
   blur of the same width, at least 0.75 of the same over 476 px; each pixel times
   220 / (its 8x8 block's estimate), 8.8 fixed point;
2. colours: a table from the top 6 bits of normalised (B, G, R) to the nearest prototype's
   class (the lab model below);
3. per class: mask, opening 5 px, external contours of >= 300 px^2;
4. per region: pixels darker than the class's cut times the region's median brightness
   (max channel, blurred sigma 1.5) removed, opening, distance transform (L2, 5x5);
5. size prior: radius = median height of the distance-transform peaks of all regions;
6. peaks higher than half a radius, >= 1.5 radii apart (highest first); regions smaller
   than 0.35 of a candy dropped;
7. typical candy: the median pixel count of the regions (every colour) with one peak;
   while the largest part of a region (its pixels nearest to one peak) is >= 1.5 typical
   candies and elongated (major / minor standard deviation >= 1.4), it is split in two
   by 2-means;
8. while two or more peaks are left, the peak whose part is least of the region's colour
   is dropped if under 0.65 of it (the paper in the gap between four candies);
9. each pixel of a region to its nearest peak; one candy (centroid, area) per part.

Not part of `make test`. Needs `pip install opencv-python numpy`.

    # frames: the ones benches/vision.rs renders
    ARM_VISION_WRITE_FRAMES=/tmp/frames cargo bench --bench vision -- --warm-up-time 1 \\
        --measurement-time 1 pixels_to_plane
    python3 scripts/vision_peer.py /tmp/frames/frame-*.png
    # the counts on labelled photos, as `arm-cli detect --eval DIR`
    python3 scripts/vision_peer.py --eval ../shared/photos/skittles

Prints, per frame, the candy count and the median time per detection on one thread.
"""

import argparse
import json
import os
import sys
import time

import cv2
import numpy as np

PAPER = 220.0
BLOCK = 8
LIGHT_WINDOW = 136
LIGHT_FLOOR = 0.75
OPEN_PX = 5
MIN_AREA = 300.0
SEP = 1.5
SPLIT_AREA = 1.5
SPLIT_ELONGATION = 1.4
MIN_PART_COLOUR = 0.65
BLUR = 1.5
BITS = 6
BACKGROUND = [[220, 220, 220], [180, 180, 180], [140, 140, 140], [100, 100, 100], [75, 75, 75], [94, 121, 115]]
# (name, prototypes (B, G, R) normalised, shadow cut), as ColourModel::lab().
CLASSES = [
    ("red", [[12, 11, 104], [7, 5, 77], [12, 11, 125], [12, 14, 182], [40, 45, 240]], 0.75),
    ("orange", [[7, 59, 180], [10, 98, 246]], 0.75),
    ("yellow", [[13, 150, 181], [21, 202, 246]], 0.75),
    ("green", [[9, 102, 13], [31, 142, 39]], 0.75),
    ("purple", [[9, 7, 19], [48, 54, 59], [90, 26, 78]], 0.5),
    ("blue", [[181, 65, 21]], 0.75),
    ("pink", [[168, 116, 246]], 0.75),
    ("brown", [[40, 60, 75]], 0.5),
]
K_OPEN = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (OPEN_PX, OPEN_PX))


def build_lut():
    n = 1 << BITS
    step = 256 // n
    q = np.arange(n, dtype=np.int32) * step + step // 2
    b, g, r = np.meshgrid(q, q, q, indexing="ij")
    cells = np.stack([b, g, r], -1).reshape(-1, 3)
    protos = [(p, 0) for p in BACKGROUND] + [(p, i + 1) for i, (_, ps, _) in enumerate(CLASSES) for p in ps]
    best = np.full(len(cells), np.iinfo(np.int32).max, np.int64)
    lut = np.zeros(len(cells), np.uint8)
    for p, cid in protos:
        d = ((cells - np.array(p, np.int32)) ** 2).sum(1)
        better = d < best
        best[better] = d[better]
        lut[better] = cid
    return lut


LUT = build_lut()


def classify(bgr):
    h, w = bgr.shape[:2]
    bw, bh = (w + BLOCK - 1) // BLOCK, (h + BLOCK - 1) // BLOCK
    small = cv2.resize(bgr, (bw, bh), interpolation=cv2.INTER_AREA)

    def paper(window):
        k = max((window // BLOCK) | 1, 3)
        ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        return cv2.blur(cv2.dilate(small, ker, borderType=cv2.BORDER_REPLICATE), (k, k), borderType=cv2.BORDER_REPLICATE)

    far = cv2.convertScaleAbs(paper(LIGHT_WINDOW * 7 // 2), alpha=LIGHT_FLOOR)
    bg = np.maximum(paper(LIGHT_WINDOW), far)
    gains = np.round(PAPER * 256.0 / np.maximum(bg.astype(np.float64), PAPER / 8.0)).astype(np.uint32)
    full = np.repeat(np.repeat(gains, BLOCK, 0), BLOCK, 1)[:h, :w]
    norm = np.minimum((bgr.astype(np.uint32) * full) >> 8, 255).astype(np.uint8)
    q = norm >> (8 - BITS)
    idx = (q[..., 0].astype(np.int32) << (2 * BITS)) | (q[..., 1].astype(np.int32) << BITS) | q[..., 2]
    return LUT[idx], norm.max(2)


def regions(labels, bright):
    if BLUR > 0:
        bright = cv2.GaussianBlur(bright, (0, 0), BLUR, borderType=cv2.BORDER_REPLICATE)
    counts = np.bincount(labels.ravel(), minlength=len(CLASSES) + 1)
    out = []
    for i, (name, _, cut) in enumerate(CLASSES):
        if counts[i + 1] < MIN_AREA:
            continue
        m = cv2.morphologyEx(cv2.compare(labels, i + 1, cv2.CMP_EQ), cv2.MORPH_OPEN, K_OPEN)
        cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        for c in cs:
            mo = cv2.moments(c)
            area = abs(mo["m00"])
            if area < MIN_AREA:
                continue
            x, y, bw, bh = cv2.boundingRect(c)
            roi = np.zeros((bh + 4, bw + 4), np.uint8)
            cv2.drawContours(roi, [c], 0, 255, cv2.FILLED, offset=(2 - x, 2 - y))
            core = roi.copy()
            own = np.zeros(roi.shape, bool)
            own[2:-2, 2:-2] = labels[y : y + bh, x : x + bw] == i + 1
            if cut > 0:
                br = np.zeros(roi.shape, np.uint8)
                br[2:-2, 2:-2] = bright[y : y + bh, x : x + bw]
                vals = np.sort(br[roi > 0])
                med = float(vals[(len(vals) - 1) // 2]) if len(vals) else 0.0
                core[br < cut * med] = 0
                core = cv2.morphologyEx(core, cv2.MORPH_OPEN, K_OPEN)
            dt = cv2.distanceTransform(core, cv2.DIST_L2, 5)
            cen = (mo["m10"] / mo["m00"], mo["m01"] / mo["m00"]) if area > 0 else (x, y)
            out.append({"name": name, "area": area, "roi": roi, "dt": dt, "max": float(dt.max()), "off": (x - 2, y - 2), "cen": cen, "own": own})
    return out


def local_maxima(dt, win, floor):
    k = max(int(round(win)) | 1, 3)
    dil = cv2.dilate(dt, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    ys, xs = np.nonzero((dt > floor) & (dt >= dil - 1e-3))
    return xs, ys, dt[ys, xs]


def radius(regs):
    mx = sorted(r["max"] for r in regs if r["area"] >= 2 * MIN_AREA) or sorted(r["max"] for r in regs)
    if not mx:
        return None
    r0 = mx[len(mx) // 2]
    vals = np.sort(np.concatenate([local_maxima(r["dt"], r0, 0.5 * r0)[2] for r in regs]))
    return max(float(vals[len(vals) // 2]) if len(vals) else r0, 1.0)


def peaks(dt, r):
    xs, ys, v = local_maxima(dt, r, 0.5 * r)
    order = np.lexsort((xs, ys, -v))
    acc = []
    for i in order:
        if all((xs[i] - u) ** 2 + (ys[i] - w) ** 2 >= (SEP * r) ** 2 for u, w in acc):
            acc.append((int(xs[i]), int(ys[i])))
    return acc


def typical_area(regs, fallback):
    one = [np.count_nonzero(g["roi"]) for g in regs if len(g["pk"]) == 1]
    if len(one) >= 3:
        return float(np.sort(one)[len(one) // 2])
    per = np.sort([np.count_nonzero(g["roi"]) / len(g["pk"]) for g in regs if g["pk"]])
    return float(per[len(per) // 2]) if len(per) else fallback


def owners(pts, pk):
    p = np.array(pk, np.float64)
    return np.argmin(((pts[:, None, :] - p[None]) ** 2).sum(2), 1)


def elongation(sel):
    if len(sel) < 3:
        return 1.0
    ev = np.linalg.eigvalsh(np.cov(sel.T, bias=True))
    return float(np.sqrt(ev[1] / max(ev[0], 1e-9)))


def two_means(sel):
    m = sel.mean(0)
    c = np.array([m, sel[int(np.argmax(((sel - m) ** 2).sum(1)))]])
    for _ in range(10):
        own = np.argmin(((sel[:, None, :] - c[None]) ** 2).sum(2), 1)
        for j in range(2):
            if (own == j).any():
                c[j] = sel[own == j].mean(0)
    return [(int(round(x)), int(round(y))) for x, y in c]


def refine(g, pts, typical):
    pk = list(g["pk"])
    if len(pts) >= SPLIT_AREA * typical:
        if not pk:
            pk = [(int(round(g["cen"][0] - g["off"][0])), int(round(g["cen"][1] - g["off"][1])))]
        for _ in range(int(min(np.ceil(len(pts) / max(typical, 1.0)), 256))):
            own = owners(pts, pk)
            cnt = np.bincount(own, minlength=len(pk))
            split = None
            for j in sorted(range(len(pk)), key=lambda j: -cnt[j]):
                if cnt[j] < SPLIT_AREA * typical:
                    break
                if elongation(pts[own == j]) >= SPLIT_ELONGATION:
                    split = j
                    break
            if split is None:
                break
            sel = pts[own == split]
            pk = pk[:split] + pk[split + 1 :] + two_means(sel)
    mine = g["own"][pts[:, 1].astype(int), pts[:, 0].astype(int)]
    while len(pk) >= 2:
        own = owners(pts, pk)
        frac = np.bincount(own, weights=mine, minlength=len(pk)) / np.maximum(np.bincount(own, minlength=len(pk)), 1)
        k = int(np.argmin(frac))
        if frac[k] >= MIN_PART_COLOUR:
            break
        del pk[k]
    return pk


def detect(bgr, wanted=None):
    labels, bright = classify(bgr)
    regs = regions(labels, bright)
    r = radius(regs)
    if r is None:
        return []
    single = np.pi * r * r
    regs = [g for g in regs if g["area"] >= 0.35 * single]
    for g in regs:
        g["pk"] = peaks(g["dt"], r)
    typical = typical_area(regs, single)
    blobs = []
    for g in regs:
        if wanted and g["name"] not in wanted:
            continue
        ys, xs = np.nonzero(g["roi"])
        pts = np.stack([xs, ys], 1).astype(np.float64)
        pk = refine(g, pts, typical)
        if len(pk) < 2:
            blobs.append({"colour": g["name"], "centroid_px": g["cen"], "area_px": g["area"]})
            continue
        owner = owners(pts, pk)
        for k in range(len(pk)):
            part = np.zeros_like(g["roi"])
            part[ys[owner == k], xs[owner == k]] = 255
            cs, _ = cv2.findContours(part, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE, offset=g["off"])
            best = max(cs, key=cv2.contourArea, default=None)
            if best is None:
                continue
            mo = cv2.moments(best)
            if mo["m00"] > 0:
                blobs.append({"colour": g["name"], "centroid_px": (mo["m10"] / mo["m00"], mo["m01"] / mo["m00"]), "area_px": mo["m00"]})
    blobs.sort(key=lambda b: (b["centroid_px"][1], b["centroid_px"][0]))
    return blobs


def evaluate(folder):
    labels = json.load(open(os.path.join(folder, "labels.json")))
    red_exact = within = 0
    for name in sorted(labels):
        bgr = cv2.imread(os.path.join(folder, name), cv2.IMREAD_COLOR)
        if bgr is None:
            sys.exit(f"cannot read {name}")
        blobs = detect(bgr)
        want = {k: v for k, v in labels[name].items() if k in dict((c[0], 0) for c in CLASSES)}
        got = {k: sum(b["colour"] == k for b in blobs) for k in want}
        red_exact += got.get("red") == want.get("red")
        within += all(abs(got[k] - want[k]) <= 1 for k in want)
        print(f"{name:20}", "  ".join(f"{k} {got[k]:3}/{want[k]:<3}{' ' if got[k] == want[k] else '*'}" for k in want))
    n = len(labels)
    print(f"{n} photos: red count exact on {red_exact} of {n}; every colour within one on {within} of {n}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("frames", nargs="*")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--eval", metavar="DIR")
    a = ap.parse_args()
    cv2.setNumThreads(a.threads)
    if a.eval:
        evaluate(a.eval)
        return
    print(f"opencv-python {cv2.__version__}, numpy {np.__version__}, {a.threads} thread(s), {a.runs} runs per frame")
    for path in a.frames:
        bgr = cv2.imread(path, cv2.IMREAD_COLOR)
        if bgr is None:
            sys.exit(f"cannot read {path}")
        for wanted, mode in ((["red"], "red"), (None, "all colours")):
            blobs = detect(bgr, wanted)
            ts = []
            for _ in range(a.runs):
                t0 = time.perf_counter()
                detect(bgr, wanted)
                ts.append(time.perf_counter() - t0)
            print(
                f"{path}: {bgr.shape[1]}x{bgr.shape[0]} {mode:11s} {len(blobs):2d} candies, "
                f"min {min(ts) * 1e3:.2f} ms, median {np.median(ts) * 1e3:.2f} ms"
            )


if __name__ == "__main__":
    main()
