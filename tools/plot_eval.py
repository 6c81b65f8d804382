#!/usr/bin/env python3
"""Draws the figure of a panoloc-eval JSON result with matplotlib (Debian python3-matplotlib)."""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def by_method(samples):
    out = {}
    for s in samples:
        out.setdefault(s["method"], []).append(s)
    return out


def main(src, dst):
    with open(src) as f:
        r = json.load(f)
    exp = r["experiment"]
    groups = by_method(r["samples"])
    title = f"{exp} on {r['world']} (seed {r['seed']})"
    if exp == "return":
        fig, ax = plt.subplots(figsize=(6, 5))
        tx, ty = r["config"]["target"]
        for m, ss in groups.items():
            ax.scatter([s["final"][0] for s in ss], [s["final"][1] for s in ss], s=12, label=m)
        d = r["config"]["spot_distance_m"]
        ax.scatter([tx + d, tx, tx - d, tx], [ty, ty + d, ty, ty - d], marker="^", c="gold",
                   edgecolors="k", s=80, label="learned spots")
        ax.scatter([tx], [ty], marker="x", c="r", s=80, label="target")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    elif exp == "grid":
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
        for m, ss in groups.items():
            ok = [s for s in ss if s["valid"]]
            ax.scatter([s["distance_m"] for s in ok], [abs(s["error_deg"]) for s in ok], s=10, label=m)
            ax2.scatter([s["distance_m"] for s in ok], [s["snr"] for s in ok], s=10, label=m)
            fit = r["summary"][m].get("fit_abs_error_deg")
            if fit:
                xs = [i * 0.05 for i in range(0, 60)]
                xs = [x for x in xs if x <= max(s["distance_m"] for s in ok)]
                ax.plot(xs, [fit[0] + fit[1] * x + fit[2] * x * x for x in xs], lw=1)
        ax.set_xlabel("distance to the spot (m)")
        ax.set_ylabel("|orientation error| (deg)")
        ax2.set_xlabel("distance to the spot (m)")
        ax2.set_ylabel("SNR")
        ax2.legend()
    else:
        fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        key = {"rotation": "rotation_deg", "translation": "position_m"}.get(exp, "distance_m")
        for m, ss in groups.items():
            ok = [s for s in ss if s["valid"]]
            ax.plot([s[key] for s in ok], [s["error_deg"] for s in ok], "o-" if exp != "panoset" else "o",
                    ms=3, label=m)
            ax2.plot([s[key] for s in ok], [s["snr"] for s in ok], "o-" if exp != "panoset" else "o",
                     ms=3, label=m)
        if exp == "rotation":
            for y in (-4.5, 4.5):
                ax.axhline(y, ls="--", c="grey", lw=0.8)
        ax.set_ylabel("orientation error (deg)")
        ax2.set_ylabel("SNR")
        ax2.set_xlabel({"rotation_deg": "rotation (deg)", "position_m": "position along the line (m)",
                        "distance_m": "distance to the learned capture point (m)"}[key])
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(dst, dpi=110)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: plot_eval.py RESULT.json FIGURE.png")
    main(sys.argv[1], sys.argv[2])
