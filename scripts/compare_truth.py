#!/usr/bin/env python3
"""Compare a segmented experiment file with the known truth of a phantom series.

Usage: compare_truth.py SERIES.h5 EXPERIMENT.h5

SERIES.h5 is written by `tomosinter phantom` (truth under /truth/scans), EXPERIMENT.h5 by
`tomosinter segment`. For every scan: detection (truth spheres matched within half a radius),
false particles, centre and radius error RMS in voxels, density and coordination errors.
Reads the files with h5py only (schema: docs/hdf5-schema.md).

Necks (issue 4 counts necks of radius >= 1.5 voxel): recall = truth necks of a >= 1.5 voxel between
two matched spheres that are confirmed necks (flag 2, not 1); precision = confirmed necks between
matched spheres that join a truth contact (any neck radius: a neck read at >= 1.5 voxel where the
truth has 1.4 is a real contact). Pairs flagged ambiguous (flag 1) count neither way and are
reported in their own column.
Coordination: Z / Z_truth are the files' all-particle figures (the truth counts every contact of
every particle, also those outside the volume, which a scan cannot see); Z_in / Z_in_truth count,
for the truth spheres fully inside the volume and matched, the segmented contacts (an ambiguous pair
with its contact probability, the `probability` column, as ComputeCoordination counts it) and the
truth contacts of the same spheres (the same particles on both sides).
Marker holes (when the segmentation reports them, refine.markers_per_particle > 0): over the matched
truth spheres fully inside, a truth hole (body direction turned by the truth orientation) is found
when a reported hole of its sphere lies within 10 degrees; `markers` found/truth, `marker_deg` the
angle RMS of those, `marker_extra` reported holes of those spheres farther than 10 degrees from
every truth hole.
"""
import sys

import h5py
import numpy as np


def table(group):
    return {c: group[c][:] for c in group.attrs["columns"]}


def rotate(q, v):
    """Rotates the vectors v (n x 3) by the unit quaternions q (n x 4, w first)."""
    w, u = q[:, :1], q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def marker_scores(tg, sg, tp, inside, truth_to_seg):
    """(found, truth, angle RMS in degrees, extra) of the reported marker holes, or None."""
    if "markers" not in sg or "markers" not in tg:
        return None
    tm, sm = table(tg["markers"]), table(sg["markers"])
    row_of = {int(i): k for k, i in enumerate(tp["id"])}
    q = np.stack([tp["qw"], tp["qx"], tp["qy"], tp["qz"]], axis=1)
    truth_dirs = {}
    for pid, dx, dy, dz in zip(tm["particle"], tm["dx"], tm["dy"], tm["dz"]):
        r = row_of[int(pid)]
        d = rotate(q[r:r + 1], np.array([[dx, dy, dz]]))[0]
        truth_dirs.setdefault(int(pid), []).append(d / np.linalg.norm(d))
    seen_dirs = {}
    for pid, dx, dy, dz in zip(sm["particle"], sm["dx"], sm["dy"], sm["dz"]):
        seen_dirs.setdefault(int(pid), []).append(np.array([dx, dy, dz]))
    found, total, extra, err2 = 0, 0, 0, []
    angle = lambda a, b: float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))
    for i in np.nonzero(inside)[0]:
        t = int(tp["id"][i])
        if t not in truth_to_seg:
            continue
        seen = seen_dirs.get(truth_to_seg[t], [])
        for d in truth_dirs.get(t, []):
            total += 1
            best = min((angle(d, e) for e in seen), default=180.0)
            if best < 10.0:
                found += 1
                err2.append(best * best)
        for e in seen:
            extra += min((angle(d, e) for d in truth_dirs.get(t, [])), default=180.0) >= 10.0
    return found, total, (float(np.sqrt(np.mean(err2))) if err2 else float("nan")), extra


def main(series_path, experiment_path):
    with h5py.File(series_path, "r") as truth_file, h5py.File(experiment_path, "r") as exp:
        truth_scans = sorted(truth_file["truth/scans"].keys())
        scans = sorted(exp["scans"].keys())
        if len(truth_scans) != len(scans):
            sys.exit(f"compare_truth: {len(truth_scans)} truth scans but {len(scans)} segmented scans")
        print(f"{'scan':>5} {'found':>7} {'false':>6} {'centre_rms_vox':>15} {'radius_rms_vox':>15} "
              f"{'density':>8} {'truth':>7} {'Z':>6} {'Z_truth':>7} {'necks':>6} {'recall':>7} "
              f"{'precision':>9} {'neck_rms_vox':>12} {'ambiguous':>9} {'Z_in':>6} {'Z_in_truth':>10} "
              f"{'markers':>9} {'marker_deg':>10} {'marker_extra':>12}")
        for k, (ts, ss) in enumerate(zip(truth_scans, scans)):
            tg, sg = truth_file["truth/scans"][ts], exp["scans"][ss]
            vox = float(sg.attrs["voxel_size_m"])
            tp, sp = table(tg["particles"]), table(sg["particles"])
            t_xyz = np.stack([tp["x"], tp["y"], tp["z"]], axis=1)
            s_xyz = np.stack([sp["x"], sp["y"], sp["z"]], axis=1) if len(sp["x"]) else np.zeros((0, 3))
            # Only truth spheres fully inside the volume count for detection.
            shape = np.asarray(sg.attrs["shape_xyz"], dtype=float)
            origin = np.asarray(sg.attrs["origin_m"], dtype=float)
            t_vox = (t_xyz - origin) / vox
            inside = np.all((t_vox - tp["r"][:, None] / vox > 0) & (t_vox + tp["r"][:, None] / vox < shape - 1), axis=1)
            found, centre_err, radius_err, matched = 0, [], [], set()
            truth_to_seg = {}
            for i in np.nonzero(inside)[0]:
                if len(s_xyz) == 0:
                    break
                d = np.linalg.norm(s_xyz - t_xyz[i], axis=1)
                j = int(np.argmin(d))
                if d[j] < 0.5 * tp["r"][i]:
                    found += 1
                    matched.add(j)
                    truth_to_seg[int(tp["id"][i])] = int(sp["id"][j])
                    centre_err.append(d[j] / vox)
                    radius_err.append((sp["r"][j] - tp["r"][i]) / vox)
            false = 0
            for j in range(len(s_xyz)):
                if j in matched:
                    continue
                d = np.linalg.norm(t_xyz - s_xyz[j], axis=1)
                if d.min() >= 0.5 * sp["r"][j]:
                    false += 1
            # Necks: truth contacts with a neck between two matched spheres vs confirmed segmented necks.
            tc, sc = table(tg["contacts"]), table(sg["contacts"])
            # Issue 4 counts necks of radius >= 1.5 voxel; pairs flagged ambiguous (flag 1) count
            # neither way and are reported in their own column.
            seg_necks, ambiguous = {}, 0
            seg_count = {}  # contacts per segmented id, weighted as ComputeCoordination weighs them
            prob = sc["probability"] if "probability" in sc else np.zeros(len(sc["i"]))
            for i, j, a, f, p in zip(sc["i"], sc["j"], sc["neck_radius"], sc["flags"], prob):
                if f & 2 and not f & 1:
                    seg_necks[(min(i, j), max(i, j))] = a
                elif f & 1:
                    ambiguous += 1
                w = 1.0 if not f & 1 else (float(p) if np.isfinite(p) else 0.0)
                seg_count[int(i)] = seg_count.get(int(i), 0) + w
                seg_count[int(j)] = seg_count.get(int(j), 0) + w
            truth_necks = 0
            hit, neck_err = 0, []
            for i, j, a in zip(tc["i"], tc["j"], tc["neck_radius"]):
                if a < 1.5 * vox or int(i) not in truth_to_seg or int(j) not in truth_to_seg:
                    continue
                truth_necks += 1
                key = tuple(sorted((truth_to_seg[int(i)], truth_to_seg[int(j)])))
                if key in seg_necks:
                    hit += 1
                    neck_err.append((seg_necks[key] - a) / vox)
            seg_ids = set(truth_to_seg.values())
            seg_to_truth = {s: t for t, s in truth_to_seg.items()}
            truth_pairs = {tuple(sorted((int(i), int(j)))) for i, j, a in zip(tc["i"], tc["j"], tc["neck_radius"])
                           if a > 0}
            seg_matched_necks = [(i, j) for (i, j) in seg_necks if i in seg_ids and j in seg_ids]
            true_necks = sum(1 for (i, j) in seg_matched_necks
                             if tuple(sorted((seg_to_truth[i], seg_to_truth[j]))) in truth_pairs)
            recall = hit / truth_necks if truth_necks else float("nan")
            precision = true_necks / len(seg_matched_necks) if seg_matched_necks else float("nan")
            # Interior coordination over the same particles: matched truth spheres fully inside.
            truth_count = {}
            for i, j, a in zip(tc["i"], tc["j"], tc["neck_radius"]):
                if a > 0:
                    truth_count[int(i)] = truth_count.get(int(i), 0) + 1
                    truth_count[int(j)] = truth_count.get(int(j), 0) + 1
            inside_ids = [int(tp["id"][i]) for i in np.nonzero(inside)[0] if int(tp["id"][i]) in truth_to_seg]
            z_in = np.mean([seg_count.get(truth_to_seg[t], 0) for t in inside_ids]) if inside_ids else float("nan")
            z_in_truth = np.mean([truth_count.get(t, 0) for t in inside_ids]) if inside_ids else float("nan")
            n_truth = len(tp["id"])
            z_truth = 2.0 * sum(1 for a in tc["neck_radius"] if a > 0) / n_truth if n_truth else float("nan")
            rms = lambda e: float(np.sqrt(np.mean(np.square(e)))) if e else float("nan")
            ms = marker_scores(tg, sg, tp, inside, truth_to_seg)
            n_inside = int(inside.sum())
            print(f"{k:>5} {found:>3}/{n_inside:<3} {false:>6} {rms(centre_err):>15.4f} {rms(radius_err):>15.4f} "
                  f"{sg.attrs['density_voxels']:>8.4f} {tg.attrs['density_voxels']:>7.4f} "
                  f"{sg.attrs['coordination_all']:>6.2f} {z_truth:>7.2f} {truth_necks:>6} {recall:>7.3f} "
                  f"{precision:>9.3f} {rms(neck_err):>12.3f} {ambiguous:>9} {z_in:>6.2f} {z_in_truth:>10.2f} "
                  + (f"{ms[0]:>5}/{ms[1]:<3} {ms[2]:>10.1f} {ms[3]:>12}" if ms else f"{'-':>9} {'-':>10} {'-':>12}"))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
