"""Leaderboard flights as Ray tasks: a local Ray instance or an existing cluster (`--ray`).

The runner hands over the flights its cache does not hold; each becomes one Ray task that flies
into a temporary folder on its worker and returns the metrics, the folder's files (bytes) and
the worker's code version. The driver writes each report folder and the cache record as results
arrive (``ray.wait``), so a run that dies half-way keeps every finished flight, and the output
is the same whether or not the nodes share a file system. A worker or node that dies is retried
by Ray (``max_retries``), as is any exception that is not one of the project's own errors (those
are deterministic: reported at once). A flight that still fails, or that ran on code whose
version differs from the driver's (same cache key, other code), is reported, never dropped.

Workers import ``cdeform_env``/``agents`` (and ``module:Class`` controllers) from their own
Python environment; to ship the driver's code to a cluster, pass a ``runtime_env`` such as
``{"py_modules": ["cdeform_env", "agents", "my_ctrl"]}`` or ``{"working_dir": "."}``
(docs/ray.md). This module does not import the runner: the runner passes its flight function.
"""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cdeform_env.common.atomic import atomic_write_bytes, staging_dir
from cdeform_env.common.errors import CdeformError, ValidationError

__all__ = ["LOCAL", "RayFlight", "check_options", "connect", "fly_on_ray"]

#: The `--ray` value (and the CLI's default when no address is given) that starts a new local
#: Ray instance; anything else ("auto", "host:port", "ray://...") joins an existing cluster.
LOCAL = "local"
#: Object store of a local instance: results are a few MB each and freed once written.
LOCAL_OBJECT_STORE_BYTES = 128 * 1024**2
#: Files larger than this are not sent back (none of a flight report is near it).
MAX_FILE_BYTES = 256 * 1024**2


@dataclass(frozen=True)
class RayFlight:
    """One flight to run: `fly(*args, out_dir)` on a worker, its report under `out_dir/rel_dir`."""

    label: str  # "controller / entry / seed N", for progress and failures
    args: tuple[Any, ...]
    rel_dir: Path
    controller: str
    code_version: str  # what the worker's code must hash to (the driver's cache-key version)


def _worker_version(controller: str) -> str:
    """The code version as the worker's own files give it (same function as the driver's)."""
    from cdeform_env.leaderboard.cache import code_version

    return code_version(controller)


def _collect(folder: Path) -> dict[str, bytes]:
    """Every file under folder, by POSIX relative path (a report folder is flat, plots included)."""
    files = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            size = path.stat().st_size
            if size > MAX_FILE_BYTES:
                raise OSError(f"{path.name}: {size} bytes, more than {MAX_FILE_BYTES} to return")
            files[path.relative_to(folder).as_posix()] = path.read_bytes()
    return files


def _node_id() -> str:
    """The Ray node this task runs on (hostname when called outside Ray)."""
    try:
        import ray

        return ray.get_runtime_context().get_node_id()
    except Exception:  # not in a Ray worker
        return socket.gethostname()


def run_flight(
    fly: Callable[..., Mapping[str, Any]], args: tuple[Any, ...], controller: str
) -> dict[str, Any]:
    """The body of a Ray task: fly into a temp folder, return metrics, files and code version.

    A project error (bad controller, scenario...) is returned as {"error": ...}: flying it again
    cannot help, so Ray must not retry it. Any other exception propagates and Ray retries it.
    """
    tmp = Path(tempfile.mkdtemp(prefix="cdeform-flight-"))
    try:
        try:
            metrics = fly(*args, tmp / "report")
        except CdeformError as exc:
            return {"error": f"{exc!r}"}
        return {
            "metrics": dict(metrics),
            "files": _collect(tmp / "report") if (tmp / "report").is_dir() else {},
            "code_version": _worker_version(controller),
            "node": _node_id(),
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_report(out_dir: Path, files: Mapping[str, bytes]) -> None:
    """Write a flight's returned files as out_dir (built beside it, report.html last)."""
    if not files:
        return
    with staging_dir(out_dir) as tmp:
        for rel, data in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_bytes(data)
        if not out_dir.exists():
            try:
                os.replace(tmp, out_dir)
                return
            except OSError:
                pass
        out_dir.mkdir(parents=True, exist_ok=True)
        for rel in sorted(files, key=lambda r: (r == "report.html", r)):
            (out_dir / rel).parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(out_dir / rel, files[rel])


def connect(address: str, *, num_cpus: int | None = None, runtime_env: dict | None = None) -> bool:
    """Join (or start, for LOCAL) a Ray instance; True when this call did so (shut it down after).

    A Ray already initialised in this process is used as it is (False).
    """
    import ray

    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {
        "runtime_env": runtime_env,
        "log_to_driver": False,
        "logging_level": "WARNING",
    }
    if address == LOCAL:
        ray.init(
            address="local",
            num_cpus=num_cpus,
            object_store_memory=LOCAL_OBJECT_STORE_BYTES,
            include_dashboard=False,
            **kwargs,
        )
    else:
        _check_reachable(address)
        try:
            ray.init(address=address, **kwargs)
        except ConnectionError as exc:
            raise ValidationError(
                "ray", address, f"the address of a running Ray cluster ({exc})"
            ) from None
    return True


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """A clear error for a host:port nobody listens on (Ray itself retries for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return  # "auto", ray://..., or something Ray resolves itself
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ValidationError(
            "ray", address, f"the host:port of a running Ray cluster's head (connecting: {exc})"
        ) from None


def check_options(address: Any, retries: Any) -> None:
    """ValidationError for a `ray` address that is not a non-empty string or bad retries."""
    if not (isinstance(address, str) and address):
        raise ValidationError("ray", address, f"{LOCAL!r}, 'auto' or a cluster's host:port")
    if not (isinstance(retries, int) and not isinstance(retries, bool) and retries >= 0):
        raise ValidationError("ray_retries", retries, "an integer >= 0")


def _reason(exc: BaseException) -> str:
    """The flight's own exception inside a RayTaskError, else Ray's (worker died, ...)."""
    cause = getattr(exc, "cause", None)
    return repr(cause) if isinstance(cause, BaseException) else f"{type(exc).__name__}: {exc}"


def fly_on_ray(
    flights: Sequence[RayFlight],
    fly: Callable[..., Mapping[str, Any]],
    out_dir: Path,
    on_result: Callable[[int, dict[str, Any]], None],
    bar: Any,
    *,
    address: str = LOCAL,
    max_retries: int = 3,
    num_cpus: int | None = None,
    runtime_env: dict | None = None,
) -> tuple[list[str], dict[str, int]]:
    """Run every flight as a Ray task; on_result(index, metrics) as each one lands.

    Report folders are written to out_dir/flight.rel_dir before on_result (which writes the
    cache record). Returns one line per flight that failed (after Ray's retries), with why, and
    how many flights each Ray node (by node id) flew.
    """
    check_options(address, max_retries)
    if not flights:
        return [], {}
    import ray

    started = connect(address, num_cpus=num_cpus, runtime_env=runtime_env)
    task = ray.remote(run_flight).options(
        max_retries=max_retries, retry_exceptions=True, name="cdeform-flight"
    )
    failures: list[str] = []
    nodes: dict[str, int] = {}
    pending: dict[Any, int] = {}
    try:
        for i, flight in enumerate(flights):
            pending[task.remote(fly, flight.args, flight.controller)] = i
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                i = pending.pop(ref)
                flight = flights[i]
                bar.set_postfix_str(flight.label, refresh=False)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # retries used up: the worker's error or Ray's
                    failures.append(f"{flight.label}: {_reason(exc)} (after {max_retries} retries)")
                else:
                    problem = result.get("error")
                    if problem is None and result["code_version"] != flight.code_version:
                        problem = (
                            f"the worker on {result['node']} runs code version "
                            f"{result['code_version']}, the driver {flight.code_version}: "
                            "ship the driver's code with a runtime_env (docs/ray.md)"
                        )
                    if problem is None:
                        write_report(out_dir / flight.rel_dir, result["files"])
                        on_result(i, result["metrics"])
                        nodes[result["node"]] = nodes.get(result["node"], 0) + 1
                    else:
                        failures.append(f"{flight.label}: {problem}")
                bar.update(1)
    except BaseException:  # Ctrl-C or a driver error: stop what has not finished
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
    return failures, nodes
