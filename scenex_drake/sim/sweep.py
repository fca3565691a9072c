"""Many closed-loop runs: every (seed, strategy) of a scenario, in parallel, resumable.

Each run is one :class:`SweepTask`, carried out by :func:`run_task` in a worker
process (a local process or a Ray task, see :mod:`scenex_drake.parallel`): it
loads the scenario from its text, applies the ``--set`` overrides, sets
``random_objects.seed`` to the run's seed, builds its own diagram (Drake
objects do not pickle) and runs it headless, writing its own folder
``OUT/runs/seed_SSSS_STRATEGY/`` (``metrics.json``, ``measurements.jsonl``,
grid pictures, ``recording.html`` with ``--record``). The parent stores each
finished run in that folder's ``run.json`` and rewrites the sweep's tables and
plots (:mod:`scenex_drake.sim.sweep_report`) as runs come in.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path

from scenex_drake import jsonio
from scenex_drake.errors import ScenexError
from scenex_drake.outdir import make_out_dir
from scenex_drake.sim.sweep_report import RUN_KEYS, write_report

RUN_FILE = "run.json"


@dataclass(frozen=True)
class SweepTask:
    """One closed-loop run of a sweep (picklable: plain values only).

    Attributes:
        scenario_text: the scenario YAML (the text, so a cluster node needs no copy of the file).
        scenario_name: where it came from, for error messages.
        seed: sets ``random_objects.seed``.
        strategy: exploration strategy.
        budget: haptic measurements, or None for the scenario's.
        overrides: ``KEY=VALUE`` strings applied before the seed.
        run_dir: the run's output folder.
        record: write ``recording.html`` (starts a headless Meshcat on localhost).
        max_sim_time: simulated seconds allowed (s), or None (from the budget).
    """

    scenario_text: str
    scenario_name: str
    seed: int
    strategy: str
    budget: int | None
    overrides: tuple = ()
    run_dir: str = ""
    record: bool = False
    max_sim_time: float | None = None


@dataclass
class SweepSpec:
    """What a sweep runs and where (see ``scenex sweep --help``)."""

    scenario: str
    seeds: list
    strategies: tuple = ("stc", "u3")
    budget: int | None = None
    overrides: tuple = ()
    out: str = "out/sweep"
    workers: int = 1
    backend: str = "local"
    ray_address: str | None = None
    record: bool = False
    resume: bool = False
    max_sim_time: float | None = None
    report_only: bool = False


# ------------------------------------------------------------------ arguments
def parse_seeds(text: str) -> list[int]:
    """``"0-19"``, ``"3"`` or ``"0-4,10,12-13"`` -> sorted unique seeds."""
    seeds: set[int] = set()
    for part in str(text).split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if m is None or (m[2] is not None and int(m[2]) < int(m[1])):
            raise ScenexError(f"--seeds: bad entry {part.strip()!r}; expected A-B (A <= B) or a comma list of "
                              "non-negative integers and ranges, e.g. 0-19 or 0,3,5-7")
        seeds.update(range(int(m[1]), int(m[2] or m[1]) + 1))
    return sorted(seeds)


def load_task_scenario(text: str, seed: int, overrides=(), where: str = "<scenario>"):
    """The validated Scenario of one run: the YAML ``text`` with the ``--set``
    ``overrides`` and ``random_objects.seed`` (the scenario's layered loading)."""
    from scenex_drake.sim.scenario import load_scenario

    try:
        base = load_scenario(data=text, overrides=tuple(overrides))
    except ScenexError as exc:
        raise ScenexError(f"{where}: {exc}") from None
    if base.random_objects is None:
        raise ScenexError(f"{where}: a sweep needs a random_objects section (its seeds set "
                          "random_objects.seed); add one, e.g. --set random_objects.count=3")
    try:
        return load_scenario(data=text, overrides=(*overrides, f"random_objects.seed={int(seed)}"))
    except ScenexError as exc:
        raise ScenexError(f"{where}: {exc}") from None


# ------------------------------------------------------------------ one run
def run_name(seed: int, strategy: str) -> str:
    return f"seed_{int(seed):04d}_{strategy}"


def _one_line(exc: BaseException) -> str:
    msg = " ".join(str(exc).split())[:300]
    return msg if isinstance(exc, ScenexError) else f"{type(exc).__name__}: {msg}"


def record_from_metrics(metrics: dict) -> dict:
    """The RUN_KEYS numbers of one run from its metrics.json dict (None where absent)."""
    final = metrics.get("final", {}) or {}
    moved = metrics.get("object_displacement_m") or {}

    def pick(key, final_key=None):
        if key in metrics and not isinstance(metrics[key], (list, dict)):
            return metrics[key]
        return final.get(final_key or key)

    return _finite_or_none({
        "vision_og_auc": metrics.get("vision_og_auc"),
        "vision_known_fraction": metrics.get("vision_known_fraction"),
        "final_og_auc": final.get("og_auc"),
        "final_gp_auc": final.get("gp_auc"),
        "final_og_auc_now": pick("final_og_auc_now", "og_auc_now"),
        "vision_og_auc_cover": metrics.get("vision_og_auc_cover"),
        "final_og_auc_cover": final.get("og_auc_cover"),
        "measurements": final.get("measurements"),
        "contacts": final.get("contacts"),
        "blocked": final.get("blocked"),
        "max_displacement_m": max(moved.values()) if moved else None,
        "sim_time_s": metrics.get("sim_time_s"),
        "wall_time_s": metrics.get("wall_time_s"),
        "real_time_factor": metrics.get("real_time_factor"),
    })


def _finite_or_none(record: dict) -> dict:
    """NaN (an AUC with no occupied or no free cell) as None, the same whether the
    record comes from a worker's memory or from its metrics.json (strict JSON: null)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in record.items()}


def curve_from_metrics(metrics: dict) -> dict:
    """AUC against measurements of one run: index 0 is after vision (grid AUC only)."""
    rows = metrics.get("measurements") or []
    return {"measurement": [0] + [int(r["index"]) for r in rows],
            "og_auc": [metrics.get("vision_og_auc")] + [r.get("og_auc") for r in rows],
            "gp_auc": [None] + [r.get("gp_auc") for r in rows]}


def run_task(task: SweepTask) -> dict:
    """Runs one (seed, strategy) headless; never raises for a failed run.

    Returns:
        ``{"record": {seed, strategy, status, error, RUN_KEYS...}, "curve": ...,
        "metrics": the metrics dict or None}``.
    """
    wall0 = time.perf_counter()
    record = {"seed": int(task.seed), "strategy": task.strategy, "status": "failed", "error": None,
              **{k: None for k in RUN_KEYS}}
    metrics = None
    try:
        from threadpoolctl import threadpool_limits

        scenario = load_task_scenario(task.scenario_text, task.seed, task.overrides, task.scenario_name)
        from scenex_drake.sim.exploration_run import run_exploration

        meshcat = None
        if task.record:
            from scenex_drake.sim.meshcat_server import start_meshcat
            meshcat = start_meshcat(0)
        with threadpool_limits(limits=1, user_api="blas"):
            metrics = run_exploration(scenario, task.run_dir, strategy=task.strategy, budget=task.budget,
                                      meshcat=meshcat, record=task.record, progress=False,
                                      max_sim_time=task.max_sim_time)
        record.update(record_from_metrics(metrics), status="ok")
    except Exception as exc:  # noqa: BLE001 (a failed run is recorded and the sweep goes on)
        record["error"] = _one_line(exc)
        record["wall_time_s"] = time.perf_counter() - wall0
    return {"record": record, "curve": curve_from_metrics(metrics) if metrics else None,
            "metrics": jsonio.finite_or_none(metrics) if metrics else None}


# ------------------------------------------------------------------ the sweep
def sweep_digest(spec: SweepSpec, scenario_text: str, scenario=None) -> str:
    """Hash of what determines a run's numbers (not the seeds, strategies or backend).

    With ``scenario`` (the validated Scenario of one run), every resolved field
    but the random seed is hashed too: a default that changed between two
    versions of the package (a sensor model's parameter, say) changes the digest
    although the YAML text did not, so ``--resume`` never mixes the two."""
    key = {"scenario_sha1": hashlib.sha1(scenario_text.encode()).hexdigest(), "budget": spec.budget,
           "overrides": list(spec.overrides), "max_sim_time": spec.max_sim_time}
    if scenario is not None:
        resolved = dataclasses.asdict(scenario)
        if isinstance(resolved.get("random_objects"), dict):
            resolved["random_objects"].pop("seed", None)
        key["resolved"] = json.dumps(resolved, sort_keys=True, default=str)
    return hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def _write_json(path: Path, value) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(jsonio.dumps(value, indent=1))
    tmp.replace(path)  # a half-written file never looks finished


def _load_done(run_dir: Path, digest: str) -> dict | None:
    path = run_dir / RUN_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        raise ScenexError(f"run file {str(path)!r} is unreadable; delete it to rerun that run") from None
    if data.get("config_digest") != digest:
        raise ScenexError(f"run file {str(path)!r} was made with other settings (scenario, --budget, --set or "
                          "--max-sim-time); use a new --out folder or run without --resume")
    return data if data.get("record", {}).get("status") == "ok" else None


def run_sweep(spec: SweepSpec, task_fn=run_task, progress: bool = True) -> dict:
    """Runs every (seed, strategy) of ``spec`` and writes OUT/results.json and the report.

    Args:
        spec: the sweep.
        task_fn: the module-level function that runs one SweepTask (tests may
            pass a light one).
        progress: show a tqdm bar over runs.

    Returns:
        The results.json dict: ``runs``, ``summary``, ``config``.

    Raises:
        ScenexError: bad scenario, overrides, output folder or backend.
        KeyboardInterrupt: after writing what is done.
    """
    from tqdm import tqdm

    from scenex_drake.parallel import check_backend, run_unordered

    check_backend(spec.backend, spec.workers, spec.ray_address)
    path = Path(spec.scenario)
    if not path.is_file():
        raise ScenexError(f"scenario file {path} does not exist" if not path.exists()
                          else f"scenario {path} is not a file, expected a YAML file")
    text = path.read_text()
    if spec.budget is not None and spec.budget < 0:
        raise ScenexError(f"--budget must be >= 0 measurements, got {spec.budget}")
    scenario = load_task_scenario(text, spec.seeds[0], spec.overrides, str(path))  # bad input fails here, once
    out = make_out_dir(spec.out)
    digest = sweep_digest(spec, text, scenario)
    config = {"scenario": str(path.resolve()), "scenario_name": scenario.name, "config_digest": digest,
              "seeds": list(spec.seeds), "strategies": list(spec.strategies), "budget": spec.budget,
              "overrides": list(spec.overrides), "max_sim_time": spec.max_sim_time, "record": spec.record,
              "workers": spec.workers, "backend": spec.backend, "ray_address": spec.ray_address,
              "resume": spec.resume}
    keys = [(s, st) for s in spec.seeds for st in spec.strategies]
    runs: dict = {}
    for seed, strategy in keys:
        run_dir = out / "runs" / run_name(seed, strategy)
        if spec.resume or spec.report_only:
            done = _load_done(run_dir, digest)
            if done is not None:
                runs[(seed, strategy)] = done
                continue
        if not spec.report_only:
            (run_dir / RUN_FILE).unlink(missing_ok=True)
    if spec.report_only:
        # the sweep's own wall time stays what the runs took, not this rewrite's
        old = out / "results.json"
        try:
            config["wall_time_s"] = json.loads(old.read_text())["config"].get("wall_time_s") if old.is_file() else None
        except (OSError, ValueError, KeyError, TypeError):
            config["wall_time_s"] = None
        config.update(runs_resumed=len(runs), report_only=True)
        return write_report(out, [runs[k] for k in keys if k in runs], config)
    todo = [SweepTask(text, str(path), seed, strategy, spec.budget, tuple(spec.overrides),
                      str(out / "runs" / run_name(seed, strategy)), spec.record, spec.max_sim_time)
            for seed, strategy in keys if (seed, strategy) not in runs]
    config["runs_resumed"] = len(runs)
    wall0 = time.perf_counter()

    def report():
        config["wall_time_s"] = time.perf_counter() - wall0
        return write_report(out, [runs[k] for k in keys if k in runs], config)

    bar = tqdm(total=len(keys), initial=len(runs), unit="run", desc="[sweep] runs", disable=not progress)
    n_failed = 0
    try:
        for res in run_unordered(task_fn, todo, spec.workers, spec.backend, spec.ray_address, fresh_process=True):
            rec = res["record"]
            run_dir = out / "runs" / run_name(rec["seed"], rec["strategy"])
            if res.get("metrics") is not None and not (run_dir / "metrics.json").is_file():
                _write_json(run_dir / "metrics.json", res["metrics"])  # the worker ran on another machine
            data = {"config_digest": digest, "record": rec, "curve": res.get("curve")}
            _write_json(run_dir / RUN_FILE, data)
            runs[(rec["seed"], rec["strategy"])] = data
            n_failed += rec["status"] != "ok"
            if rec["status"] != "ok":
                tqdm.write(f"[sweep] seed {rec['seed']} {rec['strategy']} failed: {rec['error']}")
            bar.update(1)
            bar.set_postfix(failed=n_failed, last=f"{rec['seed']}/{rec['strategy']}")
            report()
    except KeyboardInterrupt:
        report()
        raise
    finally:
        bar.close()
    return report()
