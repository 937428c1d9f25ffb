#!/usr/bin/env python3
"""An independent phantom for cross-checking the segmentation: numpy and scipy only, sharing no code
and no model with phantom/ (which renders with the same erf edge the fit assumes).

What differs from phantom/: the packing (random positions pushed apart, drawn to the centre, no
force-biased generator), plain overlapping spheres as necks (the lens: neck radius = intersection
circle, no fillet), partial volume by 4^3 supersampling of the exact union, cylindrical marker holes
(radius 1.2-1.8, depth 3-5 voxels) drilled radially, Gaussian blur by scipy.ndimage (box partial
volume then the PSF: edge sigma sqrt(psf^2 + 1/12)), Gaussian noise, and spheres cut by the faces
(centres up to 0.3 R outside the volume, which the segmentation does not seek).

Writes PREFIX.raw with its PREFIX.raw.json sidecar (read by `tomosinter segment PREFIX.raw`), and
the truth: PREFIX_truth.json (edge, psf, snr, grey levels, whole-volume solid fraction),
PREFIX_truth_particles.csv (id,x,y,z,r in voxels), PREFIX_truth_contacts.csv (i,j,overlap,
neck_radius in voxels, every pair closer than 1 voxel) and PREFIX_truth_holes.csv (particle,dx,dy,dz).
Compare with scripts/compare_independent.py.

Usage: independent_phantom.py PREFIX [--edge 128] [--seed 1] [--psf 1.0] [--snr 10] [--holes 2]
       [--rmin 8] [--rmax 14] [--neck-min 0.1] [--neck-max 0.5] [--pore 9000] [--solid 21000]
       [--dtype uint16|uint8|float32] [--cupping 0.05]
"""
import argparse
import json
import sys

import numpy as np
from scipy import ndimage


def packing(rng, edge, rmin, rmax, neck_min, neck_max):
    """Random spheres pushed apart until every touching pair overlaps by the lens of its drawn neck
    ratio a / R in [neck_min, neck_max] (overlap 2 R (1 - sqrt(1 - (a/R)^2)), R the pair's mean)."""
    box = np.full(3, float(edge))
    pos, rad = [], []
    r_mean = 0.5 * (rmin + rmax)
    tries = int(1.2 * edge ** 3 / (4.0 / 3.0 * np.pi * r_mean ** 3)) + 10
    for r in rng.uniform(rmin, rmax, size=tries):
        for _ in range(200):
            c = rng.uniform(-0.3 * r, box + 0.3 * r)
            if all(np.linalg.norm(c - p) > 0.8 * (r + q) for p, q in zip(pos, rad)):
                pos.append(c)
                rad.append(r)
                break
    pos, rad = np.array(pos), np.array(rad)
    allow = {}

    def relax(pull, iterations):
        for it in range(iterations):
            d = pos[:, None, :] - pos[None, :, :]
            dist = np.linalg.norm(d, axis=2) + np.eye(len(pos))
            ov = rad[:, None] + rad[None, :] - dist
            np.fill_diagonal(ov, -1.0)
            moved = 0.0
            for a, b in zip(*np.nonzero(np.triu(ov > 0))):
                if (a, b) not in allow:
                    u = rng.uniform(neck_min, neck_max)
                    allow[(a, b)] = 2.0 * 0.5 * (rad[a] + rad[b]) * (1.0 - np.sqrt(1.0 - u * u))
                excess = ov[a, b] - allow[(a, b)]
                if excess > 1e-5:
                    n = d[a, b] / dist[a, b]
                    pos[a] += 0.5 * excess * n
                    pos[b] -= 0.5 * excess * n
                    moved = max(moved, excess)
            if pull:
                towards = box / 2 - pos
                pos[:] += pull * towards / np.maximum(np.linalg.norm(towards, axis=1), 1e-9)[:, None]
            elif moved < 1e-5:
                return

    relax(0.02, 300)  # gentle pull to the centre: a dense packing with many contacts
    relax(0.0, 300)   # then every overlap settles at its lens
    keep = np.all((pos > -0.3 * rad[:, None]) & (pos < box + 0.3 * rad[:, None]), axis=1)
    return pos[keep], rad[keep]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("prefix")
    ap.add_argument("--edge", type=int, default=128)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--psf", type=float, default=1.0)
    ap.add_argument("--snr", type=float, default=10.0)
    ap.add_argument("--holes", type=int, default=2)
    ap.add_argument("--rmin", type=float, default=8.0)
    ap.add_argument("--rmax", type=float, default=14.0)
    ap.add_argument("--neck-min", type=float, default=0.1)
    ap.add_argument("--neck-max", type=float, default=0.5)
    ap.add_argument("--pore", type=float, default=9000.0)
    ap.add_argument("--solid", type=float, default=21000.0)
    ap.add_argument("--dtype", choices=["uint16", "uint8", "float32"], default="uint16")
    ap.add_argument("--cupping", type=float, default=0.0,
                    help="beam-hardening cupping: the contrast falls by this fraction from the rim to the axis (z)")
    a = ap.parse_args()
    if not (a.edge >= 16 and 0 < a.rmin <= a.rmax and 0 <= a.neck_min <= a.neck_max < 1 and a.snr > 0 and a.psf >= 0):
        sys.exit("independent_phantom: need edge >= 16, 0 < rmin <= rmax, 0 <= neck-min <= neck-max < 1, snr > 0, psf >= 0")
    rng = np.random.default_rng(a.seed)
    n = a.edge
    pos, rad = packing(rng, n, a.rmin, a.rmax, a.neck_min, a.neck_max)
    dirs = rng.normal(size=(len(pos), a.holes, 3))
    dirs /= np.linalg.norm(dirs, axis=2, keepdims=True)
    hole_r = rng.uniform(1.2, 1.8, size=(len(pos), a.holes))
    hole_l = rng.uniform(3.0, 5.0, size=(len(pos), a.holes))

    ss = 4  # supersampling: fine cell f has its centre at (f + 0.5) / ss - 0.5 voxels
    fine = np.zeros((n * ss,) * 3, bool)  # z, y, x
    for k, (c, r) in enumerate(zip(pos, rad)):
        lo = np.maximum(np.floor((c - r - 1) * ss).astype(int), 0)
        hi = np.minimum(np.ceil((c + r + 1) * ss).astype(int) + 1, n * ss)
        if np.any(hi <= lo):
            continue
        axes = [(np.arange(lo[i], hi[i]) + 0.5) / ss - 0.5 - c[i] for i in range(3)]
        pz, py, px = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        inside = px * px + py * py + pz * pz <= r * r
        for h, hr, hl in zip(dirs[k], hole_r[k], hole_l[k]):
            t = px * h[0] + py * h[1] + pz * h[2]
            inside &= ~((t > r - hl) & (px * px + py * py + pz * pz - t * t < hr * hr))
        fine[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]] |= inside
    frac = fine.reshape(n, ss, n, ss, n, ss).mean(axis=(1, 3, 5))
    del fine
    img = ndimage.gaussian_filter(frac, a.psf, mode="nearest") if a.psf > 0 else frac
    contrast = a.solid - a.pore
    if a.cupping:
        yy, xx = np.mgrid[0:n, 0:n]
        rho2 = ((xx - (n - 1) / 2) ** 2 + (yy - (n - 1) / 2) ** 2) / (n / 2) ** 2
        contrast = contrast * (1.0 - a.cupping * (1.0 - np.minimum(rho2, 1.0)))[None, :, :]
    vol = a.pore + contrast * img + rng.normal(0.0, abs(a.solid - a.pore) / a.snr, img.shape)
    if a.dtype == "uint16":
        vol = np.clip(np.rint(vol), 0, 65535).astype("<u2")
    elif a.dtype == "uint8":
        vol = np.clip(np.rint(vol), 0, 255).astype("u1")
    else:
        vol = vol.astype("<f4")
    vol.tofile(a.prefix + ".raw")
    with open(a.prefix + ".raw.json", "w") as f:
        json.dump({"shape_xyz": [n, n, n], "dtype": a.dtype, "byte_order": "little", "voxel_size_m": 1e-6,
                   "origin_m": [0.0, 0.0, 0.0]}, f)
    with open(a.prefix + "_truth.json", "w") as f:
        json.dump({"edge": n, "psf_vox": a.psf, "snr": a.snr, "pore": a.pore, "solid": a.solid,
                   "density_volume": float(frac.mean()), "seed": a.seed, "cupping": a.cupping}, f)
    with open(a.prefix + "_truth_particles.csv", "w") as f:
        f.write("id,x,y,z,r\n")
        for k, (c, r) in enumerate(zip(pos, rad)):
            f.write(f"{k},{c[0]:.6f},{c[1]:.6f},{c[2]:.6f},{r:.6f}\n")
    with open(a.prefix + "_truth_contacts.csv", "w") as f:
        f.write("i,j,overlap,neck_radius\n")
        for i in range(len(pos)):
            for j in range(i + 1, len(pos)):
                d = np.linalg.norm(pos[i] - pos[j])
                o = rad[i] + rad[j] - d
                if o > -1.0:
                    x = (d * d + rad[i] ** 2 - rad[j] ** 2) / (2 * d)
                    neck = np.sqrt(max(0.0, rad[i] ** 2 - x * x)) if o > 0 else 0.0
                    f.write(f"{i},{j},{o:.6f},{neck:.6f}\n")
    with open(a.prefix + "_truth_holes.csv", "w") as f:
        f.write("particle,dx,dy,dz\n")
        for k in range(len(pos)):
            for h in dirs[k]:
                f.write(f"{k},{h[0]:.6f},{h[1]:.6f},{h[2]:.6f}\n")
    print(f"{a.prefix}.raw: {n}^3 {a.dtype}, {len(pos)} spheres, solid fraction {frac.mean():.4f}")


if __name__ == "__main__":
    main()
