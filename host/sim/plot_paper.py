#!/usr/bin/env python3
# Draws the paper's Figures 8-11 and the optimal-vs-paper comparison as PNGs from the CSVs and the
# figures.json that `ldm-sim paper` writes. Usage: plot_paper.py DIR (reads and writes DIR).
import csv
import json
import os
import sys


def read_run(path):
    """Columns of one ldm-sim CSV (t_s,x_m,v_mps,duty,current_a), in ms, mm and percent."""
    t_ms, x_mm, duty_pct = [], [], []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            t_ms.append(float(row["t_s"]) * 1e3)
            x_mm.append(float(row["x_m"]) * 1e3)
            duty_pct.append(float(row["duty"]) * 100.0)
    return t_ms, x_mm, duty_pct


def duty_steps(t_ms, duty_pct):
    """Sample k is the state after tick k, so the duty in row k applied from t[k-1] to t[k]."""
    return t_ms[:-1], duty_pct[1:]


def draw(plt, out_dir, spec):
    runs = [(s["label"], read_run(os.path.join(out_dir, s["csv"]))) for s in spec["series"]]
    target = spec["target_mm"]
    band = spec["band"] * target
    t_max = spec["t_max_ms"]
    if spec["duty_subplot"]:
        fig, (ax, ax_duty) = plt.subplots(
            2, 1, figsize=(9, 7), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    else:
        fig, ax = plt.subplots(figsize=(9, 5))
        ax_duty = None
    ax.axhspan(target - band, target + band, color="0.9", label="target +-2 %")
    ax.axhline(target, color="0.5", linestyle="--", linewidth=0.8)
    for label, (t_ms, x_mm, duty_pct) in runs:
        style = "--" if "full model" in label else "-"
        line, = ax.plot(t_ms, x_mm, style, linewidth=1.4, label=label)
        if ax_duty is not None:
            t_steps, d_steps = duty_steps(t_ms, duty_pct)
            ax_duty.step(t_steps, d_steps, where="post", linestyle=style, linewidth=1.1,
                         color=line.get_color(), label=label)
    ax.set_title(spec["title"])
    ax.set_ylabel("position (mm)")
    ax.set_xlim(0, t_max)
    ax.grid(True, linewidth=0.4)
    ax.legend(loc="lower right", fontsize="small")
    if ax_duty is not None:
        ax_duty.set_ylabel("duty (%)")
        ax_duty.set_xlabel("time (ms)")
        ax_duty.set_title("duty profiles")
        ax_duty.grid(True, linewidth=0.4)
        ax_duty.legend(loc="best", fontsize="x-small")
    else:
        ax.set_xlabel("time (ms)")
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, spec["file"]), dpi=110)
    plt.close(fig)


def main(argv):
    if len(argv) != 2:
        print("usage: plot_paper.py DIR", file=sys.stderr)
        return 2
    out_dir = argv[1]
    try:
        import matplotlib
        matplotlib.use("Agg")  # files only, no display
        import matplotlib.pyplot as plt
    except ImportError:
        print("plot_paper.py: matplotlib is missing: install python3-matplotlib "
              "(scripts/setup-debian.sh does)", file=sys.stderr)
        return 1
    with open(os.path.join(out_dir, "figures.json")) as f:
        figures = json.load(f)["figures"]
    for spec in figures:
        print("writing " + spec["file"], flush=True)
        draw(plt, out_dir, spec)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
