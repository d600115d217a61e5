"""Cost of hostile input after the bounds (issue 11): wall time and peak memory per case.

Each case runs in its own subprocess (``ru_maxrss`` is that process's peak resident memory,
interpreter and imports included) and must end quickly with the expected outcome. Usage:
``python bench/hostile_input.py [--out bench/results/hostile_input.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cdeform_env.common import strict_json  # noqa: E402

BASE = (
    "initial_positions: [[1.0, 1.0, 1.0], [2.0, 1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 2.0]]\n"
    "final: {principal_strains: [1.1, 0.9, 0.8]}\n"
)


def _bomb() -> str:
    lines = ["&a0 [" + ", ".join(["x"] * 9) + "]"]
    lines += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)]
    return "[" + ", ".join(lines) + "]"


def _files(tmp: Path) -> dict[str, Path]:
    files = {
        "alias bomb (574 B, 9^9 values)": BASE + "extra: " + _bomb() + "\n",
        "[ nested 1000 deep": BASE + "name: " + "[" * 1000 + "]" * 1000 + "\n",
        "1 MiB - 1 kB of comments (largest accepted file)": BASE + "#" * 1023 * 1024 + "\n",
        "199,000 values under an unknown key (near the count limit)": BASE
        + "extra: ["
        + "1, " * 199_000
        + "]\n",
        "5 MB of positions": "initial_positions: ["
        + "[1.000000000001, 2.000000000001, 3.000000000001], " * 100_000
        + "]\n",
        "20,000 coincident drones": "initial_positions: ["
        + ", ".join(["[1.0, 1.0, 1.0]"] * 20_000)
        + "]\nfinal: {principal_strains: [1, 1, 1]}\n",
    }
    out = {}
    for i, (name, text) in enumerate(files.items()):
        path = tmp / f"case{i}.yaml"
        path.write_text(text)
        out[name] = path
    return out


def _measure(code: str) -> dict:
    script = textwrap.dedent(
        """
        import json, resource, time
        t = time.perf_counter()
        outcome = "ok"
        try:
        {body}
        except Exception as exc:
            outcome = f"{{type(exc).__name__}}: {{str(exc)[:90]}}"
        print(json.dumps({{"s": time.perf_counter() - t, "outcome": outcome,
                           "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
        """
    ).format(body=textwrap.indent(textwrap.dedent(code), "    "))
    proc = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    """Run every case, print a table, write the JSON results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=ROOT / "bench" / "results" / "hostile_input.json"
    )
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cases = {
            name: f"from cdeform_env.planner.scenario import load_scenario\n"
            f"load_scenario({str(path)!r})"
            for name, path in _files(Path(tmp)).items()
        }
        cases["grid-1024 (built-in, 1024 drones)"] = (
            "from cdeform_env.planner.scenario import load_scenario\nload_scenario('grid-1024')"
        )
        cases["closest_pairs of 20,000 coincident points"] = (
            "import numpy as np\nfrom cdeform_env.planner.safety import closest_pairs\n"
            "closest_pairs(np.ones((20000, 3)))"
        )
        cases["baseline: import the planner only"] = "import cdeform_env.planner.scenario"
        for name, code in cases.items():
            rows.append({"case": name, **_measure(code)})
    width = max(len(r["case"]) for r in rows)
    print(f"{'case':<{width}}  {'s':>7}  {'peak MB':>8}  outcome")
    for r in rows:
        print(f"{r['case']:<{width}}  {r['s']:7.3f}  {r['peak_mb']:8.1f}  {r['outcome']}")
    load = os.getloadavg()
    result = {"rows": rows, "loadavg": load, "python": sys.version.split()[0]}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(strict_json.dumps(result, indent=2) + "\n")
    print(f"load average {load[0]:.2f}; written {args.out}")


if __name__ == "__main__":
    main()
