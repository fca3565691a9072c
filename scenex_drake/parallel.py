"""Where independent jobs run: in this process, a local process pool, or Ray.

``scenex sweep`` and ``scenex benchmark`` hand their jobs (a module-level
function and picklable payloads) to :func:`run_unordered` and get the results
back as they finish, whatever the backend:

* ``local``: ``workers`` spawned processes (``multiprocessing``, one BLAS
  thread each by default); with ``fresh_process`` every job gets a new
  process (a Drake diagram and its memory go with it).
* ``ray``: each job is a Ray task of one CPU, on the cluster at
  ``ray_address`` or on a Ray started here for these jobs (driver on
  127.0.0.1, no dashboard, a random auth token, ``workers`` CPUs) and shut
  down afterwards, also on error or Ctrl-C. The cluster's nodes need scenex_drake importable (installed, or on
  their PYTHONPATH).

Ctrl-C (or SIGTERM) stops the parent's loop and the jobs still running (workers
ignore Ctrl-C itself); finished results already handed out are the caller's to keep.
A local worker that dies (a crash in native code) ends the loop with a
one-line ScenexError instead of a hang.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import secrets
import signal
import sys
from collections.abc import Callable, Iterable, Iterator

from scenex_drake.errors import ScenexError

BACKENDS = ("local", "ray")
_BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_TOKEN = None


def _ignore_sigint():
    """Workers leave Ctrl-C to the parent, which keeps the finished results and says so."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def add_backend_arguments(parser, workers_help: str) -> None:
    """``--workers``, ``--backend`` and ``--ray-address``, as every parallel command takes them."""
    parser.add_argument("--workers", type=int, default=1, help=workers_help)
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="local process pool, or Ray tasks (pip install 'scenex_drake[ray]')")
    parser.add_argument("--ray-address", default=None,
                        help="Ray cluster to run on (e.g. auto or ray://HOST:10001); default: a local Ray "
                             "on localhost, started for the run and stopped afterwards")


def check_backend(backend: str, workers: int, ray_address: str | None = None) -> None:
    """Raises a one-line ScenexError for a bad --backend / --workers / --ray-address."""
    if backend not in BACKENDS:
        raise ScenexError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers < 1:
        raise ScenexError(f"--workers must be >= 1, got {workers}")
    if ray_address is not None and backend != "ray":
        raise ScenexError("--ray-address needs --backend ray")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ScenexError("--backend ray needs Ray: pip install 'scenex_drake[ray]'") from None


def run_unordered(fn: Callable, payloads: Iterable, workers: int = 1, backend: str = "local",
                  ray_address: str | None = None, fresh_process: bool = False,
                  blas_threads: int = 1) -> Iterator:
    """Yields ``fn(payload)`` for every payload, in the order they finish.

    Args:
        fn: a module-level function (it is pickled by name).
        payloads: picklable arguments, one job each.
        workers: parallel jobs (local processes or Ray CPUs of a local Ray).
        backend: 'local' or 'ray'.
        ray_address: an existing Ray cluster ('auto', 'ray://host:10001', ...);
            None starts a local one.
        fresh_process: local backend: a new process for every job (also with
            one worker); otherwise one job at a time runs in this process.
        blas_threads: BLAS threads of each local worker process.

    Raises:
        ScenexError: bad backend settings, or Ray could not start / connect.
        Exception: whatever ``fn`` raised (jobs should catch their own errors
            to be recorded rather than end the loop).
    """
    check_backend(backend, workers, ray_address)
    payloads = list(payloads)
    if not payloads:
        return
    if backend == "ray":
        yield from _run_ray(fn, payloads, workers, ray_address)
    elif workers == 1 and not fresh_process:
        for p in payloads:
            yield fn(p)
    else:
        yield from _run_pool(fn, payloads, workers, fresh_process, blas_threads)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _terminate_as_interrupt():
    """SIGTERM (``kill``, a batch system) stops the loop like Ctrl-C, so that the
    workers are stopped too instead of running on as orphans. Returns the
    previous handler (None off the main thread, where no handler can be set)."""
    try:
        return signal.signal(signal.SIGTERM, _interrupt)
    except ValueError:
        return None


def _run_pool(fn, payloads, workers, fresh_process, blas_threads):
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # set before the workers start, so their BLAS comes up with that many threads
    saved = {v: os.environ.get(v) for v in _BLAS_VARS}
    for var in _BLAS_VARS:
        os.environ.setdefault(var, str(blas_threads))
    options = {"max_tasks_per_child": 1} if fresh_process and sys.version_info >= (3, 11) else {}
    # spawn: fork would copy pydrake's threads and locks. Unlike multiprocessing.Pool, an executor
    # notices a worker that died (a crash in native code) instead of waiting for it forever.
    pool = ProcessPoolExecutor(min(workers, len(payloads)), mp_context=mp.get_context("spawn"),
                               initializer=_ignore_sigint, **options)
    finished = False
    previous = _terminate_as_interrupt()
    try:
        pending = {pool.submit(fn, p) for p in payloads}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
        finished = True
    except BrokenProcessPool:
        raise ScenexError("a worker process died (a crash in native code, or killed); the results "
                          "finished so far are kept, --resume runs the rest") from None
    finally:
        _restore(saved)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if not finished:
            # Ctrl-C, an error or an abandoned loop: do not wait for the jobs still running
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
        pool.shutdown(wait=finished, cancel_futures=True)


def _run_ray(fn, payloads, workers, ray_address):
    import ray

    started = False
    saved_env = {}
    if not ray.is_initialized():
        try:
            if ray_address:
                ray.init(address=ray_address)  # Ray Client (ray://) takes few other options
            else:
                # Ray 2.x servers listen on every interface whatever node IP is given, so the
                # private Ray also takes a random token: nobody else on the network can use it
                if "RAY_AUTH_MODE" not in os.environ:
                    saved_env = {"RAY_AUTH_MODE": None, "RAY_AUTH_TOKEN": os.environ.get("RAY_AUTH_TOKEN")}
                    os.environ.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=_private_token())
                env = {v: os.environ.get(v, "1") for v in _BLAS_VARS}
                if os.environ.get("PYTHONPATH"):
                    env["PYTHONPATH"] = os.environ["PYTHONPATH"]
                # a private single-node Ray: no dashboard, one CPU per worker
                ray.init(num_cpus=workers, include_dashboard=False, _node_ip_address="127.0.0.1",
                         log_to_driver=False, configure_logging=False,
                         runtime_env={"env_vars": env})
        except Exception as exc:  # noqa: BLE001 (Ray raises ConnectionError, RuntimeError, ValueError, ...)
            _restore(saved_env)
            where = f"the Ray cluster at --ray-address {ray_address}" if ray_address else "a local Ray"
            raise ScenexError(f"could not start or reach {where}: {' '.join(str(exc).split())[:200]}") from None
        started = True
    pending = []
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(fn)
        pending = [task.remote(p) for p in payloads]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                result = ray.get(done[0])
            except ray.exceptions.RayError as exc:  # the job raised, or its worker or node died
                raise ScenexError(f"a Ray task failed ({' '.join(str(exc).split())[:200]}); the results "
                                  "finished so far are kept, --resume runs the rest") from None
            yield result
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
        _restore(saved_env)


def _private_token() -> str:
    """One random token per process: Ray reads its token once and keeps it for later inits."""
    global _TOKEN
    if _TOKEN is None:
        _TOKEN = secrets.token_hex(16)
    return _TOKEN


def _restore(saved: dict) -> None:
    for var, value in saved.items():
        if value is None:
            os.environ.pop(var, None)
        else:
            os.environ[var] = value
