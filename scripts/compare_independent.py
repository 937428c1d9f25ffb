#!/usr/bin/env python3
"""Compare a segmentation (`tomosinter segment ... --csv DIR`, one scan) with the truth of
scripts/independent_phantom.py.

Usage: compare_independent.py PREFIX DIR

Counted as issue 4 counts them (voxel units):
- spheres fully inside the volume: found (a segmented centre within half the radius), centre and
  radius error RMS (all of them, flagged ones included), the worst centre;
- spheres whose centre lies inside but which the faces cut: found;
- spheres whose centre lies outside the volume (at most 0.3 R beyond a face here): found;
- false particles: segmented spheres farther than half their radius from every truth centre;
- necks of radius >= 1.5 between two matched spheres, centred more than 2 voxels inside the volume
  (those nearer a face, whose link leaves the volume, are counted apart): recall (confirmed, flag 2 without 1),
  ambiguous, neck radius error RMS and mean; precision over the confirmed necks between matched
  spheres (a truth pair with any overlap counts);
- Z_in: over the matched spheres fully inside, the segmented contacts against the truth contacts
  (overlap > 0) of the same spheres, partners outside the volume included; an ambiguous pair counts
  with its contact probability (contacts.csv `probability`, as the scan's own coordination counts
  it), and Z_in confirmed leaves the ambiguous pairs out;
- density: the scan's grey-level density against the phantom's whole-volume solid fraction.
Needs only numpy.
"""
import csv
import json
import sys

import numpy as np


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def compare(prefix, csv_dir):
    truth = json.load(open(prefix + "_truth.json"))
    n = truth["edge"]
    T = read_csv(prefix + "_truth_particles.csv")
    tc = read_csv(prefix + "_truth_contacts.csv")
    S = read_csv(csv_dir + "/scan_0000/particles.csv")
    sc = read_csv(csv_dir + "/scan_0000/contacts.csv")
    scans = read_csv(csv_dir + "/scans.csv")
    tx = np.stack([T["x"], T["y"], T["z"]], axis=1)
    sx = np.stack([S["x_vox"], S["y_vox"], S["z_vox"]], axis=1) if S else np.zeros((0, 3))
    inside = np.all((tx - T["r"][:, None] > 0) & (tx + T["r"][:, None] < n - 1), axis=1)
    centre_in = np.all((tx >= -0.5) & (tx <= n - 0.5), axis=1)
    centre_out = ~centre_in
    t2s, ce, re = {}, [], []
    for i in range(len(tx)):
        if len(sx) == 0:
            break
        d = np.linalg.norm(sx - tx[i], axis=1)
        j = int(np.argmin(d))
        if d[j] < 0.5 * T["r"][i]:
            t2s[i] = int(S["id"][j])
            if inside[i]:
                ce.append(d[j])
                re.append(S["r_vox"][j] - T["r"][i])
    false = sum(1 for j in range(len(sx)) if np.min(np.linalg.norm(tx - sx[j], axis=1)) >= 0.5 * S["r_vox"][j])
    seg, weight = {}, {}
    if sc:
        prob = sc["probability"] if "probability" in sc else np.zeros(len(sc["i"]))
        for i, j, a, f, p in zip(sc["i"], sc["j"], sc["neck_radius"], sc["flags"], prob):
            key = (min(int(i), int(j)), max(int(i), int(j)))
            seg[key] = (a / 1e-6, int(f))
            weight[key] = (float(p) if np.isfinite(p) else 0.0) if int(f) & 1 else 1.0
    matched_ids = set(t2s.values())
    hit = total = ambiguous = at_faces = 0
    neck_err = []
    for i, j, a in zip(tc["i"], tc["j"], tc["neck_radius"]):
        i, j = int(i), int(j)
        if a < 1.5 or i not in t2s or j not in t2s:
            continue
        # The neck's centre (on the link, where the lens is): within 2 voxels of a face (or outside)
        # its link leaves the volume and is not measured; counted apart.
        m = (tx[i] * T["r"][j] + tx[j] * T["r"][i]) / (T["r"][i] + T["r"][j])
        if np.any(m < 2.0) or np.any(m > n - 3.0):
            at_faces += 1
            continue
        total += 1
        s = seg.get(tuple(sorted((t2s[i], t2s[j]))))
        if s and s[1] & 2 and not s[1] & 1:
            hit += 1
            neck_err.append(s[0] - a)
        elif s and s[1] & 1:
            ambiguous += 1
    truth_pairs = {tuple(sorted((t2s[int(i)], t2s[int(j)]))) for i, j, o in zip(tc["i"], tc["j"], tc["overlap"])
                   if o > 0 and int(i) in t2s and int(j) in t2s}
    confirmed = [k for k, (a, f) in seg.items() if f & 2 and not f & 1 and k[0] in matched_ids and k[1] in matched_ids]
    true_necks = sum(1 for k in confirmed if k in truth_pairs)
    t_count, s_count, w_count = {}, {}, {}
    for i, j, o in zip(tc["i"], tc["j"], tc["overlap"]):
        if o > 0:
            t_count[int(i)] = t_count.get(int(i), 0) + 1
            t_count[int(j)] = t_count.get(int(j), 0) + 1
    for (i, j), (a, f) in seg.items():
        for e in (i, j):
            if not f & 1:
                s_count[e] = s_count.get(e, 0) + 1
            w_count[e] = w_count.get(e, 0) + weight[(i, j)]
    ids = [t for t in t2s if inside[t]]
    rms = lambda e: float(np.sqrt(np.mean(np.square(e)))) if len(e) else float("nan")
    return {
        "inside": int(inside.sum()), "found": len(ce),
        "cut": int((centre_in & ~inside).sum()), "cut_found": sum(1 for t in t2s if centre_in[t] and not inside[t]),
        "outside": int(centre_out.sum()), "outside_found": sum(1 for t in t2s if centre_out[t]),
        "false": false, "centre_rms": rms(ce), "centre_max": float(max(ce)) if ce else float("nan"),
        "radius_rms": rms(re), "radius_mean": float(np.mean(re)) if re else float("nan"),
        "necks": total, "necks_found": hit, "necks_ambiguous": ambiguous, "necks_at_faces": at_faces,
        "neck_rms": rms(neck_err), "neck_mean": float(np.mean(neck_err)) if neck_err else float("nan"),
        "confirmed": len(confirmed), "confirmed_true": true_necks,
        "z_in": float(np.mean([w_count.get(t2s[t], 0) for t in ids])) if ids else float("nan"),
        "z_in_confirmed": float(np.mean([s_count.get(t2s[t], 0) for t in ids])) if ids else float("nan"),
        "z_in_truth": float(np.mean([t_count.get(t, 0) for t in ids])) if ids else float("nan"),
        "density": float(scans["density"][0]) if scans else float("nan"),
        "density_truth": truth["density_volume"],
    }


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    r = compare(sys.argv[1], sys.argv[2])
    print(f"spheres inside: {r['found']}/{r['inside']} found, centre RMS {r['centre_rms']:.4f} (max {r['centre_max']:.3f}), "
          f"radius RMS {r['radius_rms']:.4f} (mean {r['radius_mean']:+.4f}) voxel")
    print(f"spheres cut by the faces (centre inside): {r['cut_found']}/{r['cut']} found; "
          f"centre outside: {r['outside_found']}/{r['outside']} found; false particles: {r['false']}")
    print(f"necks a >= 1.5: {r['necks_found']}/{r['necks']} confirmed, {r['necks_ambiguous']} ambiguous "
          f"({r['necks_at_faces']} more at the faces, not counted); "
          f"precision {r['confirmed_true']}/{r['confirmed']}; neck radius RMS {r['neck_rms']:.3f} (mean {r['neck_mean']:+.3f}) voxel")
    print(f"Z_in {r['z_in']:.3f} (truth {r['z_in_truth']:.3f}; confirmed only {r['z_in_confirmed']:.3f}); density {r['density']:.4f} (truth {r['density_truth']:.4f})")


if __name__ == "__main__":
    main()
