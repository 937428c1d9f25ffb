#!/usr/bin/env python3
"""Plot measured against simulated densification, each relative to its first value.

Usage: plot_densification.py CSV_DIR DENSITY.csv OUT.png

CSV_DIR is `tomosinter segment --csv`'s folder (scans.csv and scan_NNNN/particles.csv), DENSITY.csv
`tomosinter simulate --csv`'s density.csv (time, value: the DEM's relative density from the
volumetric strain of the affine fit of the particle centres, docs/dem.md).

Two measured curves are shown:
  * grey-level density of each scan in its region of interest (segmentation), as D/D0;
  * the same definition as the simulation: the affine map that best carries scan 0's particle centres
    onto scan k's (particles matched by nearest centre after removing the mean drift; pairs further
    apart than half a radius are left out), D/D0 = 1/det(F).
Only the second is the same quantity as the simulated curve: a fixed region of interest that holds
the whole cross-section of the sample sees only the axial part of the shrinkage.
"""
import csv
import os
import sys

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def read_rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def centres(path):
    rows = read_rows(path)
    xyz = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
    rad = np.array([float(r["r"]) for r in rows])
    return xyz, rad


def affine_densification(p0, r0, pk):
    """D/D0 = 1/det(F) of the least-squares affine map p0 -> pk over matched particles."""
    drift = pk.mean(axis=0) - p0.mean(axis=0)
    a, b = [], []
    for i, x in enumerate(p0):
        d = np.linalg.norm(pk - (x + drift), axis=1)
        j = int(np.argmin(d))
        if d[j] < 0.5 * r0[i]:
            a.append(x)
            b.append(pk[j])
    if len(a) < 4:
        return float("nan")
    a, b = np.array(a), np.array(b)
    a_c, b_c = a - a.mean(axis=0), b - b.mean(axis=0)
    F, *_ = np.linalg.lstsq(a_c, b_c, rcond=None)  # b_c ~ a_c @ F
    return 1.0 / np.linalg.det(F)


def main(csv_dir, density, out):
    scans = read_rows(os.path.join(csv_dir, "scans.csv"))
    tm = [float(r["time"]) for r in scans]
    dm = [float(r["density"]) for r in scans]
    p0, r0 = centres(os.path.join(csv_dir, "scan_0000", "particles.csv"))
    da = []
    for k in range(len(scans)):
        pk, _ = centres(os.path.join(csv_dir, f"scan_{k:04d}", "particles.csv"))
        da.append(affine_densification(p0, r0, pk))
    sim = read_rows(density)
    ts = [float(r["time"]) for r in sim]
    ds = [float(r["value"]) for r in sim]
    if not dm or not ds:
        sys.exit("plot_densification: empty table")
    print(f"{'time_s':>10} {'grey D/D0':>10} {'affine D/D0':>12}")
    for t, d, a in zip(tm, dm, da):
        print(f"{t:>10.0f} {d / dm[0]:>10.5f} {a:>12.5f}")
    print(f"{'time_s':>10} {'simulated D/D0':>14}")
    for t, d in zip(ts, ds):
        print(f"{t:>10.0f} {d / ds[0]:>14.5f}")
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.plot([t / 60 for t in tm], da, "o", label="measured: affine fit of centres")
    ax.plot([t / 60 for t in tm], [d / dm[0] for d in dm], "s", mfc="none",
            label="measured: grey levels in ROI")
    ax.plot([t / 60 for t in ts], [d / ds[0] for d in ds], "-", label="simulated from scan 0 (affine)")
    ax.set_xlabel("time (min)")
    ax.set_ylabel("relative density D / D0")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"plot: {out}")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
