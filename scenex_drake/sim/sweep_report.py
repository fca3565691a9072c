"""The files of a sweep: results.json, runs.csv, summary.md and two plots.

* ``results.json``: ``{"runs": [...], "summary": {STRATEGY: {n_ok, n_failed,
  KEY: {mean, std}}}, "config": {...}}``, one run per (seed, strategy) with
  the keys of :data:`RUN_KEYS` (null when absent) and :data:`DERIVED_KEYS`
  (``error_left``: the share of vision's remaining error left at the end;
  ``gain``: the final grid AUC minus vision's); each summary number also has
  its ``min`` and ``max`` over the ok runs;
* ``runs.csv``: the same runs, one row each;
* ``summary.md``: mean +- std per strategy, and per strategy the runs that
  end below vision, the smallest gain and the largest push, with their seeds;
* ``per_seed.md``: the strategies side by side per seed, and the seeds each wins;
* ``final_auc.png``: final planning-grid and GP AUC of every run, per strategy;
* ``auc_vs_measurements.png``: AUC against measurements, mean +- std over the
  successful runs of each strategy (like the paper's Fig. 5, from Drake); a run
  that stopped early keeps its last value (its map does not change any more).
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np

from scenex_drake import jsonio

#: numbers of one run in results.json / runs.csv (None when the run or its metrics.json lacks them)
RUN_KEYS = ("vision_og_auc", "vision_known_fraction", "final_og_auc", "final_gp_auc", "final_og_auc_now",
            "vision_og_auc_cover", "final_og_auc_cover", "measurements", "contacts", "blocked",
            "max_displacement_m", "sim_time_s", "wall_time_s", "real_time_factor")
#: derived from a record's numbers when the report is written (so resumed runs get them too):
#: the share of vision's remaining error (1 - AUC) that is left at the end, by centre and cover truth;
#: the final grid AUC minus vision's
DERIVED_KEYS = ("error_left", "error_left_cover", "gain")
RECORD_KEYS = ("seed", "strategy", "status", "error") + RUN_KEYS + DERIVED_KEYS
#: columns of summary.md: key, header, format
TABLE = (("vision_og_auc", "vision AUC", "{:.3f}"), ("final_og_auc", "final grid AUC", "{:.3f}"),
         ("final_gp_auc", "final GP AUC", "{:.3f}"), ("final_og_auc_now", "final grid AUC (now)", "{:.3f}"),
         ("vision_og_auc_cover", "vision AUC (cover)", "{:.3f}"), ("final_og_auc_cover", "final AUC (cover)", "{:.3f}"),
         ("error_left", "error left", "{:.2f}"), ("error_left_cover", "error left (cover)", "{:.2f}"),
         ("measurements", "measurements", "{:.1f}"), ("contacts", "contacts", "{:.1f}"),
         ("blocked", "blocked", "{:.1f}"), ("max_displacement_m", "max shift (mm)", "{:.1f}"),
         ("sim_time_s", "sim s", "{:.0f}"), ("wall_time_s", "wall s", "{:.0f}"),
         ("real_time_factor", "RTF", "{:.2f}"))


def _number(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) else None


def error_left(vision_auc, final_auc):
    """``(1 - final) / (1 - vision)``: the share of the vision map's error (1 - AUC) touch leaves; None if undefined."""
    v, f = _number(vision_auc), _number(final_auc)
    return None if v is None or f is None or v >= 1.0 else (1.0 - f) / (1.0 - v)


def with_derived(record: dict) -> dict:
    """``record`` with the DERIVED_KEYS computed from its AUCs."""
    return {**record, "error_left": error_left(record.get("vision_og_auc"), record.get("final_og_auc")),
            "error_left_cover": error_left(record.get("vision_og_auc_cover"), record.get("final_og_auc_cover")),
            "gain": gain(record.get("vision_og_auc"), record.get("final_og_auc"))}


def gain(vision_auc, final_auc):
    """``final - vision``: what touch added to the grid AUC; None if either is missing."""
    v, f = _number(vision_auc), _number(final_auc)
    return None if v is None or f is None else f - v


def summarize(records: list[dict], strategies) -> dict:
    """Per strategy: n_ok, n_failed and {mean, std, min, max} (None without values) of each RUN_KEYS and
    DERIVED_KEYS number over ok runs."""
    out = {}
    for strategy in strategies:
        mine = [r for r in records if r["strategy"] == strategy]
        ok = [r for r in mine if r["status"] == "ok"]
        s = {"n_ok": len(ok), "n_failed": len(mine) - len(ok)}
        for key in RUN_KEYS + DERIVED_KEYS:
            vals = [x for x in (_number(r.get(key)) for r in ok) if x is not None]
            s[key] = {"mean": float(np.mean(vals)), "std": float(np.std(vals)), "min": float(np.min(vals)),
                      "max": float(np.max(vals))} if vals else {"mean": None, "std": None, "min": None, "max": None}
        out[strategy] = s
    return out


def auc_curves(runs: list[dict], strategies, key: str = "og_auc") -> dict:
    """{strategy: (measurements, mean, std, n_runs)} of ``key`` over the ok runs' curves."""
    curves = {}
    for strategy in strategies:
        series = []
        for data in runs:
            rec, curve = data["record"], data.get("curve")
            if rec["strategy"] != strategy or rec["status"] != "ok" or not curve:
                continue
            x = np.asarray(curve["measurement"], int)
            y = np.array([np.nan if v is None else v for v in curve[key]], float)
            series.append((x, y))
        if not series:
            continue
        n = max(int(x.max()) for x, _ in series)
        grid = np.arange(n + 1)
        stack = []
        for x, y in series:
            full = np.full(n + 1, np.nan)
            full[x] = y
            seen = y[np.isfinite(y)]
            if seen.size:
                full[x.max() + 1:] = seen[-1]  # finished early: the map stays as it was
            stack.append(full)
        a = np.vstack(stack)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (GP at 0) stay NaN
            curves[strategy] = (grid, np.nanmean(a, axis=0), np.nanstd(a, axis=0), len(series))
    return curves


def write_report(out, runs: list[dict], config: dict) -> dict:
    """Writes every sweep file into ``out`` from the finished ``runs`` (run.json dicts); returns results.json."""
    out = Path(out)
    strategies = config["strategies"]
    records = []
    for d in runs:
        r = with_derived(d["record"])
        records.append({k: r.get(k) for k in RECORD_KEYS})
    results = {"runs": records, "summary": summarize(records, strategies), "config": config}
    tmp = out / "results.json.tmp"
    tmp.write_text(jsonio.dumps(results, indent=1))
    tmp.replace(out / "results.json")
    with (out / "runs.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=RECORD_KEYS)
        w.writeheader()
        for r in records:
            w.writerow({k: "" if r[k] is None else r[k] for k in RECORD_KEYS})
    (out / "summary.md").write_text(markdown_table(results))
    (out / "per_seed.md").write_text(per_seed_table(records, strategies))
    _plot_final(out / "final_auc.png", records, strategies, config)
    _plot_curves(out / "auc_vs_measurements.png", runs, strategies, config)
    return results


def markdown_table(results: dict) -> str:
    """Mean +- std per strategy over its successful runs."""
    cfg = results["config"]
    lines = [f"Sweep of `{cfg.get('scenario_name')}`: seeds {_seed_text(cfg['seeds'])}, budget "
             f"{cfg.get('budget') if cfg.get('budget') is not None else 'from the scenario'}"
             + (f", --set {' '.join(cfg['overrides'])}" if cfg.get("overrides") else "") + ".", "",
             "| strategy | ok | failed | " + " | ".join(h for _, h, _ in TABLE) + " |",
             "|---|---:|---:|" + "---:|" * len(TABLE)]
    for strategy, s in results["summary"].items():
        cells = []
        for key, _, fmt in TABLE:
            m, sd = s[key]["mean"], s[key]["std"]
            scale = 1e3 if key == "max_displacement_m" else 1.0
            cells.append("n/a" if m is None else f"{fmt.format(m * scale)} ± {fmt.format(sd * scale)}")
        lines.append(f"| {strategy} | {s['n_ok']} | {s['n_failed']} | " + " | ".join(cells) + " |")
    lines += ["", "Per run:", ""] + [extremes_line(results["runs"], strategy) for strategy in results["summary"]]
    failed = [r for r in results["runs"] if r["status"] != "ok"]
    if failed:
        lines += ["", "Failed runs:", ""] + [f"- seed {r['seed']} {r['strategy']}: {r['error']}" for r in failed]
    return "\n".join(lines) + "\n"


def extremes_line(records: list[dict], strategy: str) -> str:
    """One line on ``strategy``'s ok runs: those ending below vision, the smallest gain and the largest
    push, with their seeds (the per-run bars of a touch acceptance, which means hide)."""
    ok = [r for r in records if r["strategy"] == strategy and r["status"] == "ok"]
    gains = [(g, r["seed"]) for r in ok if (g := _number(r.get("gain"))) is not None]
    pushes = [(p, r["seed"]) for r in ok if (p := _number(r.get("max_displacement_m"))) is not None]
    parts = [f"- {strategy}:"]
    if gains:
        below = sorted(s for g, s in gains if g < -1e-9)   # not a map equal to vision's but for rounding
        g, s = min(gains)
        parts.append(f"below vision on {len(below)} of {len(gains)} runs"
                     + (f" ({'seeds' if len(below) > 1 else 'seed'} {', '.join(str(x) for x in below)})"
                        if below else "")
                     + f"; smallest gain {g:+.4f} (seed {s});")
    if pushes:
        p, s = max(pushes)
        parts.append(f"largest push {p * 1e3:.1f} mm (seed {s}).")
    return " ".join(parts) if len(parts) > 1 else f"- {strategy}: no finished run."


#: columns of per_seed.md, one group per strategy: key, header, format, scale
PER_SEED = (("final_og_auc", "grid AUC", "{:.3f}", 1.0), ("final_gp_auc", "GP AUC", "{:.3f}", 1.0),
            ("final_og_auc_cover", "grid AUC (cover)", "{:.3f}", 1.0), ("measurements", "meas.", "{:.0f}", 1.0),
            ("max_displacement_m", "push (mm)", "{:.1f}", 1e3))


def per_seed_table(records: list[dict], strategies) -> str:
    """The strategies side by side, one row per seed (vision's AUC is the seed's, shared by its runs),
    and for each pair of strategies the seeds on which one ends with the higher final grid AUC."""
    ok = {(r["seed"], r["strategy"]): r for r in records if r["status"] == "ok"}
    seeds = sorted({r["seed"] for r in records})

    def cell(r, key, fmt, scale):
        v = None if r is None else _number(r.get(key))
        return "–" if v is None else fmt.format(v * scale)
    head = ["seed", "vision AUC", "vision (cover)"] + [f"{st} {h}" for st in strategies for _, h, _, _ in PER_SEED]
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for seed in seeds:
        first = next((ok[(seed, st)] for st in strategies if (seed, st) in ok), None)
        row = [str(seed), cell(first, "vision_og_auc", "{:.3f}", 1.0),
               cell(first, "vision_og_auc_cover", "{:.3f}", 1.0)]
        for st in strategies:
            row += [cell(ok.get((seed, st)), k, f, sc) for k, _, f, sc in PER_SEED]
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    for st in strategies:
        for other in strategies:
            if other == st:
                continue
            both = [s for s in seeds if (s, st) in ok and (s, other) in ok
                    and _number(ok[(s, st)]["final_og_auc"]) is not None
                    and _number(ok[(s, other)]["final_og_auc"]) is not None]
            won = sum(ok[(s, st)]["final_og_auc"] > ok[(s, other)]["final_og_auc"] for s in both)
            lines.append(f"- {st} ends above {other} on {won} of {len(both)} seeds run by both (final grid AUC).")
    return "\n".join(lines) + "\n"


def _seed_text(seeds) -> str:
    seeds = sorted(seeds)
    if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(str(s) for s in seeds)


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _plot_final(path: Path, records, strategies, config) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.6), sharey=True)
    for ax, key, title in ((axes[0], "final_og_auc", "planning grid (OG)"), (axes[1], "final_gp_auc", "GP map")):
        for i, strategy in enumerate(strategies):
            ys = [_number(r[key]) for r in records if r["strategy"] == strategy and r["status"] == "ok"]
            ys = [y for y in ys if y is not None]
            if ys:
                # spread the dots sideways (seeded, the plot is reproducible)
                xs = i + np.random.default_rng(i).uniform(-0.12, 0.12, len(ys))
                ax.scatter(xs, ys, s=18, alpha=0.7)
                ax.errorbar(i + 0.3, np.mean(ys), yerr=np.std(ys), fmt="o", color="black", capsize=4)
        ax.set_xticks(range(len(strategies)), [s.upper() for s in strategies])
        ax.set_xlim(-0.6, len(strategies) - 0.2)
        ax.set_title(f"final AUC, {title}", fontsize=9)
        ax.grid(alpha=0.3)
    _save(plt, fig, axes, "AUC", f"{config.get('scenario_name')}: dots = runs, black = mean ± std", path)


def _plot_curves(path: Path, runs, strategies, config) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for ax, key, title in ((axes[0], "og_auc", "planning grid (OG)"), (axes[1], "gp_auc", "GP map")):
        for strategy, (x, m, s, n) in auc_curves(runs, strategies, key).items():
            ok = np.isfinite(m)
            line, = ax.plot(x[ok], m[ok], label=f"{strategy.upper()} ({n} runs)")
            ax.fill_between(x[ok], (m - s)[ok], (m + s)[ok], color=line.get_color(), alpha=0.2)
        ax.set_xlabel("haptic measurements")
        ax.set_title(f"AUC against measurements, {title}", fontsize=9)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    _save(plt, fig, axes, "AUC (mean ± std)", f"{config.get('scenario_name')}: Drake closed loop", path)


def _save(plt, fig, axes, ylabel: str, title: str, path: Path) -> None:
    """The two sweep figures' common ending: y label, title, layout, PNG, close."""
    axes[0].set_ylabel(ylabel)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
