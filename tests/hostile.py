"""Helpers of the hostile-input tests: small attack files and a memory-limited subprocess."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASE_YAML = (
    "initial_positions: [[1.0, 1.0, 1.0], [2.0, 1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 2.0]]\n"
    "final: {principal_strains: [1.1, 0.9, 0.8]}\n"
)


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """YAML lines anchoring `levels` nested lists of `width` aliases (width**levels values)."""
    lines = [f"&a0 [{', '.join(['x'] * width)}]"]
    for i in range(1, levels + 1):
        lines.append(f"&a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    # a sequence holding every level: the last one expands to width**levels scalars
    return "[" + ", ".join(lines) + "]"


def run_limited(code: str, *, mem_mb: int = 1024, timeout: float = 60.0) -> dict:
    """Run Python `code` in a subprocess under an address-space limit; its last stdout line
    is JSON. Returns that JSON plus "rc" and "stderr"."""
    prelude = textwrap.dedent(
        f"""
        import json, resource, sys
        resource.setrlimit(resource.RLIMIT_AS, ({mem_mb} << 20, {mem_mb} << 20))
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=ROOT,
    )
    lines = proc.stdout.strip().splitlines()
    out = json.loads(lines[-1]) if lines else {}
    return {**out, "rc": proc.returncode, "stderr": proc.stderr}
