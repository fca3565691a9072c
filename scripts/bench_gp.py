#!/usr/bin/env python
"""Benchmark of scenex_drake.core.gp.GridGP against scikit-learn's GaussianProcessRegressor.

Three cases on a 70x70 map from the synthetic scene generator
(``scenex_drake.core.scenes.make_scene``), both predictors with the SAME fixed
hyperparameters (SE kernel; scikit-learn: ``ConstantKernel(s2) * RBF(l)``,
noise + jitter passed as ``alpha``, ``optimizer=None``, ``normalize_y=False``),
in the same process, comparing latent mean and latent variance of every cell:

* ``full``: every cell observed (targets +-1 from the ground truth), 4900 training cells.
* ``partial``: the grid after the scene's three camera views; all known cells
  are training cells (targets by the sign of P(occ) - 0.5); all cells predicted.
* ``incremental``: from ``partial``, ``--n-new`` new cells (seeded draw from the
  unknown set, targets from the ground truth) arrive one at a time; ours:
  ``add_measurement`` + ``predict`` per measurement; scikit-learn refits on
  the grown training set. scikit-learn's per-measurement time is the median of
  ``--sk-refits`` refits spread over the sequence (always including the last;
  refitting after every one of them would take many minutes); the
  differences are taken after the last measurement.

BLAS threads are limited to ``--threads`` (default 1) for both predictors
alike (threadpoolctl, installed with scikit-learn): on this shared 2-core
machine multi-threaded OpenBLAS under contention from other processes is
erratic (we saw single calls slow down 5-20x), which would measure the load,
not the algorithms. ``--threads 0`` keeps the libraries' default.

Times are medians over ``--repeats`` runs; ``--json`` prints one JSON object
per case per line (keys case, n_train, ours_s, sklearn_s, max_abs_diff_mean,
max_abs_diff_var, plus speedup and target_speedup). Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from scenex_drake.core.gp import GpConfig, GridGP
from scenex_drake.core.scenes import make_scene

CASES = ("full", "partial", "incremental")
TARGET_SPEEDUP = {"full": 20.0, "partial": 1.5, "incremental": 50.0}
TOLERANCE = 1e-6


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def sklearn_predict(config: GpConfig, shape, train_idx, y):
    """Fit + predict (mean, latent variance) of every cell with scikit-learn; returns (mean, var, seconds)."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    rows, cols = shape
    x_train = np.column_stack(np.divmod(np.asarray(train_idx), cols)).astype(float)
    x_all = np.column_stack(np.divmod(np.arange(rows * cols), cols)).astype(float)
    kernel = ConstantKernel(config.signal_var, constant_value_bounds="fixed") * \
        RBF(config.length_scale, length_scale_bounds="fixed")
    t0 = time.perf_counter()
    gpr = GaussianProcessRegressor(kernel, alpha=config.diag_var, optimizer=None, normalize_y=False)
    gpr.fit(x_train, y)
    mean, std = gpr.predict(x_all, return_std=True)
    dt = time.perf_counter() - t0
    return mean, std ** 2, dt


def ours_fit(config, shape, train_idx, y):
    t0 = time.perf_counter()
    gp = GridGP(shape, config)
    gp.fit(train_idx, y)
    mean, var = gp.predict()
    return gp, mean.ravel(), var.ravel(), time.perf_counter() - t0


def diffs(m1, v1, m2, v2):
    return float(np.max(np.abs(m1 - m2))), float(np.max(np.abs(v1 - v2)))


def case_batch(name, config, shape, train_idx, y, repeats):
    ours_t, sk_t = [], []
    for rep in range(repeats):
        log(f"[{name}] repeat {rep + 1}/{repeats}: ours")
        _, m1, v1, dt = ours_fit(config, shape, train_idx, y)
        ours_t.append(dt)
        log(f"[{name}] repeat {rep + 1}/{repeats}: scikit-learn")
        m2, v2, dt = sklearn_predict(config, shape, train_idx, y)
        sk_t.append(dt)
    dm, dv = diffs(m1, v1, m2, v2)
    return dict(case=name, n_train=int(np.size(train_idx)), ours_s=float(np.median(ours_t)),
                sklearn_s=float(np.median(sk_t)), max_abs_diff_mean=dm, max_abs_diff_var=dv)


def case_incremental(config, shape, train_idx, y, new_idx, new_y, repeats, sk_refits):
    ours_t = []
    for rep in range(repeats):
        log(f"[incremental] repeat {rep + 1}/{repeats}: ours, fit + {len(new_idx)} measurements")
        gp, *_ = ours_fit(config, shape, train_idx, y)
        for i, yi in zip(new_idx, new_y):
            t0 = time.perf_counter()
            gp.add_measurement(int(i), float(yi))
            mean, var = gp.predict()
            ours_t.append(time.perf_counter() - t0)
    m1, v1 = mean.ravel(), var.ravel()
    n_new = len(new_idx)
    steps = sorted(set(np.linspace(1, n_new, max(1, sk_refits)).round().astype(int).tolist()) | {n_new})
    sk_t = []
    for j, k in enumerate(steps):
        log(f"[incremental] scikit-learn refit {j + 1}/{len(steps)} (after measurement {k})")
        x = np.concatenate([train_idx, new_idx[:k]])
        yy = np.concatenate([y, new_y[:k]])
        m2, v2, dt = sklearn_predict(config, shape, x, yy)
        sk_t.append(dt)
    dm, dv = diffs(m1, v1, m2, v2)
    return dict(case="incremental", n_train=int(gp.n_train), ours_s=float(np.median(ours_t)),
                sklearn_s=float(np.median(sk_t)), max_abs_diff_mean=dm, max_abs_diff_var=dv,
                n_measurements=n_new, sklearn_refits_timed=len(steps))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default=",".join(CASES),
                        help=f"comma-separated subset of {','.join(CASES)} (default: all)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per case; medians are reported (default 3)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object per case per line instead of a table")
    parser.add_argument("--scene-seed", type=int, default=4,
                        help="seed of the synthetic scene (default 4: 2523 known cells after the camera)")
    parser.add_argument("--n-new", type=int, default=100, help="measurements in the incremental case (default 100)")
    parser.add_argument("--sk-refits", type=int, default=3,
                        help="scikit-learn refits timed in the incremental case, spread over the sequence (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the incremental case's new cells (default 0)")
    parser.add_argument("--threads", type=int, default=1,
                        help="BLAS threads for both predictors (default 1; 0 = library default)")
    parser.add_argument("--length-scale", type=float, default=GpConfig.length_scale, help="SE length scale in cells")
    parser.add_argument("--signal-var", type=float, default=GpConfig.signal_var, help="SE signal variance")
    parser.add_argument("--noise-var", type=float, default=GpConfig.noise_var, help="target noise variance")
    args = parser.parse_args(argv)

    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad or not cases:
        parser.error(f"--cases: unknown case(s) {bad}; expected a subset of {','.join(CASES)}")
    if args.repeats < 1 or args.n_new < 1 or args.sk_refits < 1:
        parser.error("--repeats, --n-new and --sk-refits must be >= 1")
    if args.threads < 0:
        parser.error("--threads must be >= 0")
    if args.threads > 0:
        from threadpoolctl import threadpool_limits
        with threadpool_limits(limits=args.threads, user_api="blas"):
            return run(args, cases)
    return run(args, cases)


def run(args, cases) -> int:

    # blas_threads=None: GridGP leaves the thread setting to --threads, the same for both predictors
    config = GpConfig(kernel="se", length_scale=args.length_scale, signal_var=args.signal_var,
                      noise_var=args.noise_var, blas_threads=None)
    scene = make_scene(args.scene_seed)
    truth = scene.truth
    shape = truth.shape
    truth_y = np.where(truth.ravel(), 1.0, -1.0)
    known = scene.camera_grid.known_mask().ravel()
    part_idx = np.flatnonzero(known)
    part_y = np.sign(scene.camera_grid.prob().ravel()[part_idx] - 0.5)
    log(f"scene seed {args.scene_seed}: {shape[0]}x{shape[1]} cells, {part_idx.size} known after the camera; "
        f"l={config.length_scale} s2={config.signal_var} noise={config.noise_var} jitter={config.jitter}; "
        f"BLAS threads: {args.threads or 'library default'}")

    results = []
    for case in cases:
        if case == "full":
            res = case_batch("full", config, shape, np.arange(truth.size), truth_y, args.repeats)
        elif case == "partial":
            res = case_batch("partial", config, shape, part_idx, part_y, args.repeats)
        else:
            unknown = np.flatnonzero(~known)
            n_new = min(args.n_new, unknown.size)
            new_idx = np.random.default_rng(args.seed).choice(unknown, n_new, replace=False)
            res = case_incremental(config, shape, part_idx, part_y, new_idx, truth_y[new_idx],
                                   args.repeats, args.sk_refits)
        res["speedup"] = res["sklearn_s"] / res["ours_s"]
        res["target_speedup"] = TARGET_SPEEDUP[case]
        results.append(res)
        if args.json:
            print(json.dumps(res), flush=True)

    if not args.json:
        print(f"{'case':<12} {'n_train':>7} {'ours [s]':>10} {'sklearn [s]':>12} {'speedup':>8} {'target':>7} "
              f"{'max|dmean|':>11} {'max|dvar|':>10}  ok")
        for r in results:
            ok = r["speedup"] >= r["target_speedup"] and max(r["max_abs_diff_mean"], r["max_abs_diff_var"]) <= TOLERANCE
            print(f"{r['case']:<12} {r['n_train']:>7} {r['ours_s']:>10.4g} {r['sklearn_s']:>12.4g} "
                  f"{r['speedup']:>7.1f}x {r['target_speedup']:>6.1f}x {r['max_abs_diff_mean']:>11.2e} "
                  f"{r['max_abs_diff_var']:>10.2e}  {'yes' if ok else 'NO'}")
        print("(incremental: seconds per measurement; ours = add_measurement + predict, "
              "scikit-learn = refit + predict)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
