"""Files written from an aggregated benchmark: CSV curves, Fig. 5 / Fig. 6 plots, the AUC table."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from scenex_drake import jsonio
from scenex_drake.bench.runner import PAPER_GP_AUC, PAPER_OG_AUC
from scenex_drake.core.planners import REGISTRY, strategy_label


def _colour(name: str) -> str:
    return REGISTRY[name].colour if name in REGISTRY else "k"


def _crossing_cells(c: dict) -> str:
    """'mean-curve crossing (mean over the n scenes that got there, n/N)' for one threshold."""
    mc = "never" if c["mean_curve"] is None else str(c["mean_curve"])
    mean = "—" if c["mean"] is None else f"{c['mean']:.0f}"
    return f"{mc} ({mean}, {c['count']}/{len(c['per_scene'])})"


def write_csv(out: Path, res: dict) -> list[Path]:
    """curves.csv (every strategy's mean/var AUC), roc.csv (Fig. 6), camera.csv (per scene)."""
    paths = [out / "curves.csv", out / "roc.csv"]
    with open(paths[0], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["strategy", "measurements", "og_auc_mean", "og_auc_var", "gp_auc_mean", "gp_auc_var"])
        for name, s in res["strategies"].items():
            for row in zip(s["measurements"], s["og_auc_mean"], s["og_auc_var"], s["gp_auc_mean"], s["gp_auc_var"]):
                w.writerow([name, *row])
    with open(paths[1], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["map", "fpr", "tpr"])
        for fpr, tpr in zip(res["camera_only"]["og_roc"]["fpr"], res["camera_only"]["og_roc"]["tpr"]):
            w.writerow(["og", fpr, tpr])
        for kernel, k in res["kernels"].items():
            for fpr, tpr in zip(k["roc"]["fpr"], k["roc"]["tpr"]):
                w.writerow([f"gp_{kernel}", fpr, tpr])
    return paths


def write_camera_csv(out: Path, scenes: list[dict], kernels) -> Path:
    path = out / "camera.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "name", "og_auc", *[f"gp_auc_{k}" for k in kernels]])
        for s in sorted(scenes, key=lambda s: s["index"]):
            w.writerow([s["index"], s["name"], s["camera"]["og_auc"], *[s["camera"]["gp_auc"][k] for k in kernels]])
    return path


def write_table(out: Path, res: dict) -> Path:
    """results.md: OG vs GP AUC after the camera beside the paper's numbers."""
    cam = res["camera_only"]
    lines = [
        f"# AUC after the camera ({res['n_scenes']} scenes)",
        "",
        "| map | AUC (ours, mean ± std) | AUC (paper) |",
        "|---|---|---|",
        f"| occupancy grid (OG) | {cam['og_auc']['mean']:.4f} ± {cam['og_auc']['std']:.4f} | {PAPER_OG_AUC:.4f} |",
    ]
    if cam["gp_auc"]:
        lines.append(f"| GP-predicted map ({cam['gp_auc']['kernel'].upper()} kernel) | "
                     f"{cam['gp_auc']['mean']:.4f} ± {cam['gp_auc']['std']:.4f} | {PAPER_GP_AUC:.4f} |")
    lines += ["", "| kernel | GP map AUC (all cells) | AUC on the camera's unknown cells only |", "|---|---|---|"]
    for kernel, k in res["kernels"].items():
        lines.append(f"| {kernel.upper()} | {k['auc']:.4f} ± {k['auc_std']:.4f} | {k['auc_unknown_cells']:.4f} |")
    lines += ["", "| strategy | measurements made (mean) | stopped: unknown set empty / no reachable unknown cell "
              "left / budget | OG AUC at end | GP AUC at end |", "|---|---|---|---|---|"]
    for name, s in res["strategies"].items():
        r = s["stop_reasons"]
        lines.append(f"| {name} | {s['n_measurements_mean']:.0f} | {r['explored']} / {r['unreachable']} / "
                     f"{r['budget']} | {s['og_auc_mean'][-1]:.4f} | {s['gp_auc_mean'][-1]:.4f} |")
    for key, what in (("gp", "GP-predicted map"), ("og", "occupancy grid")):
        name0 = next(iter(res["strategies"].values()), {}).get(f"measurements_to_{key}_auc")
        if not name0:
            continue
        thr = list(name0)
        lines += ["", f"Touches to {what} AUC: first checkpoint where the mean curve reaches the level "
                  "(in brackets: mean first crossing over the scenes that reached it, and how many did)", "",
                  "| strategy | " + " | ".join(f"AUC {t}" for t in thr) + " |", "|---" * (len(thr) + 1) + "|"]
        for name, s in res["strategies"].items():
            c = s[f"measurements_to_{key}_auc"]
            lines.append(f"| {name} | " + " | ".join(_crossing_cells(c[t]) for t in thr) + " |")
    path = out / "results.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _band(ax, s, key, label, color, style="-"):
    x = np.asarray(s["measurements"], float)
    m = np.asarray(s[f"{key}_auc_mean"], float)
    sd = np.sqrt(np.asarray(s[f"{key}_auc_var"], float))
    ax.plot(x, m, style, color=color, label=label)
    ax.fill_between(x, m - sd, m + sd, color=color, alpha=0.12, linewidth=0)


def _touches_plot(plt, out: Path, strat: dict) -> Path:
    """touches_to_gp_auc.png: per strategy and threshold, each scene's first
    crossing (dots) and the mean-curve one (bar)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    names = [n for n in strat if strat[n].get("measurements_to_gp_auc")]
    width = 0.8 / max(len(names), 1)
    for i, name in enumerate(names):
        for j, c in enumerate(strat[name]["measurements_to_gp_auc"].values()):
            x = j + (i - (len(names) - 1) / 2) * width
            if c["mean_curve"] is not None:
                ax.bar(x, c["mean_curve"], width * 0.9, color=_colour(name), alpha=0.5,
                       label=strategy_label(name) if j == 0 else None)
            got = [v for v in c["per_scene"] if v is not None]
            ax.plot(np.full(len(got), x), got, ".", color=_colour(name), ms=3)
    thresholds = list(strat[names[0]]["measurements_to_gp_auc"]) if names else []
    ax.set_xticks(range(len(thresholds)), [f"GP AUC {t}" for t in thresholds])
    ax.set(ylabel="haptic measurements to reach it", title="Touches to GP-map AUC (bar: mean curve; dots: scenes)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "touches_to_gp_auc.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_plots(out: Path, res: dict) -> list[Path]:
    """fig5a_utility_og.png, fig5b_utility_gp.png, fig5c_stc_vs_u3.png, touches_to_gp_auc.png, fig6_kernels_roc.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    strat = res["strategies"]
    paths = []
    for fname, key, title in (("fig5a_utility_og.png", "og", "Fig. 5(a): utility-based exploration, OG"),
                              ("fig5b_utility_gp.png", "gp", "Fig. 5(b): utility-based exploration, GP map")):
        fig, ax = plt.subplots(figsize=(6, 4))
        for name in strat:
            if name != "stc":
                _band(ax, strat[name], key, strategy_label(name), _colour(name))
        ax.set(xlabel="haptic measurements", ylabel="AUC (mean ± std)", title=title)
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / fname, dpi=100)
        plt.close(fig)
        paths.append(out / fname)
    fig, ax = plt.subplots(figsize=(6, 4))
    for name in ("stc", "u3"):
        if name in strat:
            _band(ax, strat[name], "og", f"{name.upper()} OG", _colour(name))
            _band(ax, strat[name], "gp", f"{name.upper()} GP", _colour(name), "--")
    ax.set(xlabel="haptic measurements", ylabel="AUC (mean ± std)", title="Fig. 5(c): STC vs U3")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig5c_stc_vs_u3.png", dpi=100)
    plt.close(fig)
    paths.append(out / "fig5c_stc_vs_u3.png")
    paths.append(_touches_plot(plt, out, strat))
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    cam = res["camera_only"]
    ax.plot(cam["og_roc"]["fpr"], cam["og_roc"]["tpr"], color="k", lw=1, label=f"OG (AUC {cam['og_auc']['mean']:.3f})")
    for kernel, k in res["kernels"].items():
        ax.plot(k["roc"]["fpr"], k["roc"]["tpr"], label=f"GP {kernel.upper()} (AUC {k['auc']:.3f})")
    ax.plot([0, 1], [0, 1], ":", color="0.6")
    ax.set(xlabel="false positive rate", ylabel="true positive rate",
           title="Fig. 6: ROC after the camera")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig6_kernels_roc.png", dpi=100)
    plt.close(fig)
    paths.append(out / "fig6_kernels_roc.png")
    return paths


def write_all(out: Path, res: dict, scenes: list[dict]) -> list[Path]:
    out = Path(out)
    (out / "results.json").write_text(jsonio.dumps(res, indent=1))
    paths = [out / "results.json", *write_csv(out, res), write_camera_csv(out, scenes, list(res["kernels"])),
             write_table(out, res), *write_plots(out, res)]
    return paths
