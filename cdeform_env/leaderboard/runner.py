"""Leaderboard engine: fly every (controller, suite entry, seed), cache the scorecards, rank.

Suites are in suites.py, the cache (code version, keys, records) in cache.py, the ranking rule in
ranking.py and the Markdown/HTML files in render.py; this module runs the flights (serially, in
a process pool, or as Ray tasks through ray_backend.py) and writes
``leaderboard.{json,md,html,png}`` (png: the chart of chart.py, also embedded in the html). Each
flight also writes its report into ``out_dir/entries/<controller>/<entry>-s<seed>/``.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import pickle
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from cdeform_env.common import strict_json
from cdeform_env.common.atomic import atomic_write_bytes, atomic_write_text, remove_stale_temps
from cdeform_env.common.errors import LeaderboardError, ValidationError
from cdeform_env.flight.recording import to_jsonable
from cdeform_env.leaderboard.cache import cache_key, code_version, read_cache, write_cache
from cdeform_env.leaderboard.chart import chart_png
from cdeform_env.leaderboard.ranking import RULE, rank_controllers
from cdeform_env.leaderboard.render import CHART_FILE, render_html, render_markdown
from cdeform_env.leaderboard.suites import SuiteEntry, suite_entries
from cdeform_env.leaderboard.workers import die_with_parent

__all__ = ["DEFAULT_OUT_DIR", "FlyFn", "run_leaderboard"]

#: fly_fn(controller, scenario_spec, overrides, env_options, seed, out_dir) -> metrics dict.
FlyFn = Callable[[str, str, dict, dict, int, Path], Mapping[str, Any]]
DEFAULT_OUT_DIR = Path("leaderboard")


def _slug(text: str) -> str:
    """A folder name for a controller spec (':' and '/' become '_')."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "controller"


def _entry_dir(controller: str, entry: SuiteEntry, seed: int) -> Path:
    return Path("entries") / _slug(controller) / f"{entry.name}-s{seed}"


def _default_fly(*args: Any) -> Mapping[str, Any]:
    from cdeform_env.runs import fly_entry

    return fly_entry(*args)


def _fly_task(
    fly_fn: FlyFn | None,
    controller: str,
    entry: SuiteEntry,
    seed: int,
    out_dir: Path,
) -> dict[str, Any]:
    """Fly one entry (runs in a worker process when jobs > 1); returns JSON-safe metrics."""
    fn = fly_fn or _default_fly
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = fn(
        controller, entry.scenario, dict(entry.overrides), dict(entry.env_options), seed, out_dir
    )
    if not isinstance(metrics, Mapping):
        raise TypeError(f"fly_fn returned {type(metrics).__name__}, expected a metrics dict")
    return to_jsonable(dict(metrics))


def _progress(total: int, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="flying", unit="flight", disable=not enabled or total == 0)


def run_leaderboard(
    controllers: Sequence[str],
    suite: str | Sequence[SuiteEntry] = "quick",
    seeds: Sequence[int] | None = None,
    jobs: int = 1,
    out_dir: str | os.PathLike = DEFAULT_OUT_DIR,
    fly_fn: FlyFn | None = None,
    progress: bool = True,
    ray: str | None = None,
    ray_retries: int = 3,
    ray_runtime_env: dict | None = None,
) -> dict[str, Any]:
    """Fly what is not cached, rank, and write leaderboard.{json,md,html,png} into out_dir.

    seeds overrides every entry's seeds. fly_fn defaults to cdeform_env.runs.fly_entry; with
    jobs > 1 or ray it must pickle (a module-level function). ray: fly as Ray tasks on a new
    local instance ("local", with `jobs` CPUs when jobs > 1) or an existing cluster ("auto",
    "host:port"), each retried up to ray_retries times, with ray_runtime_env (ray_backend.py).
    Returns the leaderboard.json content plus "stats": {"flown", "cached"} (with Ray also
    "ray_nodes": flights flown per node id).
    """
    controllers = list(dict.fromkeys(controllers))
    if not controllers:
        raise ValidationError("controllers", controllers, "at least one controller")
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ValidationError("jobs", jobs, "an integer >= 1")
    if ray is not None:
        from cdeform_env.leaderboard.ray_backend import check_options

        check_options(ray, ray_retries)
    entries = suite_entries(suite)
    seed_override = None if seeds is None else tuple(sorted({int(s) for s in seeds}))
    out_dir = Path(out_dir)
    cache_dir = out_dir / "cache"
    cache_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(out_dir)  # what killed runs left (entries/*/.tmp-*, cache temp files)
    base_version = code_version()
    versions = {c: code_version(c, base=base_version) for c in controllers}

    tasks: list[tuple[str, SuiteEntry, int, str]] = []
    for controller in controllers:
        for entry in entries:
            for seed in seed_override or entry.seeds:
                key = cache_key(controller, entry, seed, versions[controller])
                tasks.append((controller, entry, int(seed), key))

    results: dict[str, dict[str, Any]] = {}
    pending = []
    for task in tasks:
        cached = read_cache(cache_dir / f"{task[3]}.json", task[3], versions[task[0]])
        if cached is None:
            pending.append(task)
        else:
            results[task[3]] = cached
    n_cached = len(results)

    def store(task: tuple[str, SuiteEntry, int, str], metrics: dict[str, Any]) -> None:
        controller, entry, seed, key = task
        path = cache_dir / f"{key}.json"
        write_cache(path, key, controller, entry, seed, versions[controller], metrics)
        results[key] = metrics

    failures: list[str] = []
    ray_nodes: dict[str, int] | None = None
    with _progress(len(pending), progress) as bar:
        if ray is not None:
            from cdeform_env.leaderboard import ray_backend

            flights = [
                ray_backend.RayFlight(
                    label=f"{t[0]} / {t[1].name} / seed {t[2]}",
                    args=(fly_fn, t[0], t[1], t[2]),
                    rel_dir=_entry_dir(t[0], t[1], t[2]),
                    controller=t[0],
                    code_version=versions[t[0]],
                )
                for t in pending
            ]
            failures, ray_nodes = ray_backend.fly_on_ray(
                flights,
                _fly_task,
                out_dir,
                lambda i, metrics: store(pending[i], metrics),
                bar,
                address=ray,
                max_retries=ray_retries,
                num_cpus=jobs if jobs > 1 else None,
                runtime_env=ray_runtime_env,
            )
        elif jobs == 1 or len(pending) <= 1:
            for task in pending:
                controller, entry, seed, _ = task
                bar.set_postfix_str(f"{controller} {entry.name} s{seed}", refresh=False)
                try:
                    metrics = _fly_task(
                        fly_fn,
                        controller,
                        entry,
                        seed,
                        out_dir / _entry_dir(controller, entry, seed),
                    )
                except Exception as exc:
                    failures.append(f"{controller} / {entry.name} / seed {seed}: {exc!r}")
                else:
                    store(task, metrics)
                bar.update(1)
        else:
            if fly_fn is not None:
                try:
                    pickle.dumps(fly_fn)
                except Exception as exc:
                    raise TypeError(
                        f"fly_fn {fly_fn!r} cannot be sent to worker processes (jobs={jobs}): "
                        "use a module-level function"
                    ) from exc
            ctx = multiprocessing.get_context("spawn")
            workers = min(jobs, len(pending))
            with cf.ProcessPoolExecutor(
                max_workers=workers,
                mp_context=ctx,
                initializer=die_with_parent,  # no orphans when this process is killed
                initargs=(os.getpid(),),
            ) as pool:
                futures = {
                    pool.submit(
                        _fly_task,
                        fly_fn,
                        task[0],
                        task[1],
                        task[2],
                        out_dir / _entry_dir(task[0], task[1], task[2]),
                    ): task
                    for task in pending
                }
                try:
                    for fut in cf.as_completed(futures):
                        task = futures[fut]
                        try:
                            store(task, fut.result())
                        except Exception as exc:
                            failures.append(f"{task[0]} / {task[1].name} / seed {task[2]}: {exc!r}")
                        bar.update(1)
                except BaseException:  # Ctrl-C: drop what has not started, keep the cache
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
    if failures:
        raise LeaderboardError(
            f"{len(failures)} of {len(tasks)} flights failed (the rest are cached):\n  "
            + "\n  ".join(failures)
        )

    rows = []
    for controller, entry, seed, key in tasks:
        report = out_dir / _entry_dir(controller, entry, seed) / "report.html"
        rows.append(
            {
                "controller": controller,
                "scenario": entry.name,
                "seed": seed,
                "metrics": results[key],
                "report": report.relative_to(out_dir).as_posix() if report.is_file() else None,
            }
        )
    board = {
        "suite": suite if isinstance(suite, str) else "custom",
        "seeds": sorted({t[2] for t in tasks}),
        "code_version": base_version,
        "rule": RULE,
        "entries": rows,
        "ranking": rank_controllers(rows),
    }
    chart = chart_png(board)
    atomic_write_text(out_dir / "leaderboard.json", strict_json.dumps(board, indent=2) + "\n")
    atomic_write_bytes(out_dir / CHART_FILE, chart)
    atomic_write_text(out_dir / "leaderboard.md", render_markdown(board))
    atomic_write_text(out_dir / "leaderboard.html", render_html(board, chart))
    stats: dict[str, Any] = {"flown": len(pending), "cached": n_cached}
    if ray_nodes is not None:
        stats["ray_nodes"] = ray_nodes  # flights per Ray node id
    return {**board, "stats": stats}
