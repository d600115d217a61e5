"""Hostile policy files: only known members read, sizes checked first, layout checked at load.

Each case is a small .npz built in tmp_path from the shipped policy; the 4 GB member is a
zip entry whose *declared* size is 4 GB (a few kB on disk), loaded under a memory limit.
"""

from __future__ import annotations

import json
import struct
import zipfile

import numpy as np
import pytest
from hostile import run_limited

from agents.ppo import CHECKPOINT, NumpyPolicy
from cdeform_env.cli import main
from cdeform_env.common.errors import PolicyFileError


def _shipped() -> tuple[dict[str, np.ndarray], dict]:
    with np.load(CHECKPOINT) as data:
        arrays = {k: data[k] for k in data.files if k != "meta_json"}
        meta = json.loads(str(data["meta_json"]))
    return arrays, meta


def _write(path, arrays, meta) -> str:
    np.savez(path, meta_json=np.array(json.dumps(meta)), **arrays)
    return str(path)


def _case(tmp_path, name, change=None, meta_change=None, drop=()):
    arrays, meta = _shipped()
    arrays.update(change or {})
    meta.update(meta_change or {})
    for key in drop:
        arrays.pop(key)
    return _write(tmp_path / f"{name}.npz", arrays, meta)


CASES = {
    "nan weights": ({"w1": np.full((64, 64), np.nan, np.float32)}, None, "w1", "non-finite"),
    "hidden mismatch": ({"w1": np.zeros((64, 32), np.float32)}, None, "w1", "(64, 64)"),
    "obs_mean size": ({"obs_mean": np.zeros(17, np.float32)}, None, "obs_mean", "18 features"),
    "w0 input": ({"w0": np.zeros((64, 17), np.float32)}, None, "w0", "(64, 18)"),
    "output size": ({"w_out": np.zeros((4, 64), np.float32)}, None, "w_out", "3 action"),
    "int dtype": ({"b0": np.zeros(64, np.int64)}, None, "b0", "dtype"),
    "negative var": ({"obs_var": -np.ones(18, np.float32)}, None, "obs_var", "negative"),
    "3-d array": ({"b_out": np.zeros((3, 1, 1), np.float32)}, None, "b_out", "vector or"),
    "stray layer": ({"b5": np.zeros(3, np.float32)}, None, "b5", "after the last"),
    "sigmoid": (None, {"activation": "sigmoid"}, "activation", "sigmoid"),
    "clip nan": (None, {"obs_clip": float("nan")}, "obs_clip", "finite positive"),
    "format": (None, {"format": "other"}, "format", "other"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_members_and_meta_fail_at_load_naming_the_field(tmp_path, case):
    change, meta_change, field, fragment = CASES[case]
    path = _case(tmp_path, case.replace(" ", "_"), change, meta_change)
    with pytest.raises(
        PolicyFileError, match=fragment.replace("(", r"\(").replace(")", r"\)")
    ) as info:
        NumpyPolicy.load(path)
    assert info.value.field == field and path in str(info.value)


def test_missing_member_meta_list_and_npy_renamed(tmp_path):
    with pytest.raises(PolicyFileError, match="b_out: missing") as info:
        NumpyPolicy.load(_case(tmp_path, "nob", drop=("b_out",)))
    assert info.value.field == "b_out"
    arrays, _ = _shipped()
    listed = tmp_path / "list.npz"
    np.savez(listed, meta_json=np.array(json.dumps([1, 2])), **arrays)
    with pytest.raises(PolicyFileError, match="JSON list") as info:
        NumpyPolicy.load(listed)
    assert info.value.field == "meta_json"
    npy = tmp_path / "renamed.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(PolicyFileError, match="not a cdeform policy") as info:
        NumpyPolicy.load(npy)
    assert info.value.field == "file"
    pickled = tmp_path / "pickled.npz"
    np.savez(
        pickled,
        meta_json=np.array(json.dumps(_shipped()[1])),
        **{**arrays, "w0": np.array([object()] * 3)},
    )
    with pytest.raises(PolicyFileError, match="w0"):
        NumpyPolicy.load(pickled)


def _huge_member_file(path) -> None:
    """The shipped members plus `extra.npy` whose zip entry declares 4 GB (stored, few kB)."""
    arrays, meta = _shipped()
    _write(path, arrays, meta)
    header = (
        b"\x93NUMPY\x01\x00"
        + struct.pack("<H", 118)
        + (b"{'descr': '<f8', 'fortran_order': False, 'shape': (536870912,), }".ljust(117) + b"\n")
    )
    with zipfile.ZipFile(path, "a") as zf:
        info = zipfile.ZipInfo("extra.npy")
        zf.writestr(info, header + b"\0" * 4096)
    # declare 4 GB in both headers (the data is never read, so CRC and size are never checked)
    raw = bytearray(path.read_bytes())
    for sig in (b"PK\x03\x04", b"PK\x01\x02"):
        at = raw.rfind(sig)
        off = 22 if sig == b"PK\x03\x04" else 24
        raw[at + off : at + off + 4] = struct.pack("<I", 0xFFFFFFF0)
    path.write_bytes(bytes(raw))


def test_an_extra_4gb_member_is_never_read(tmp_path):
    path = tmp_path / "extra.npz"
    _huge_member_file(path)
    assert path.stat().st_size < 100_000
    out = run_limited(
        f"""
        from agents.ppo import NumpyPolicy
        p = NumpyPolicy.load({str(path)!r})
        print(json.dumps({{"layers": len(p.layers)}}))
        """,
        mem_mb=1024,
    )
    assert out["rc"] == 0, out["stderr"]
    assert out["layers"] == 2


def test_a_declared_4gb_known_member_is_refused_before_reading(tmp_path):
    arrays, meta = _shipped()
    path = tmp_path / "bigw.npz"
    _write(path, {k: v for k, v in arrays.items() if k != "w1"}, meta)
    header = (
        b"\x93NUMPY\x01\x00"
        + struct.pack("<H", 118)
        + (b"{'descr': '<f8', 'fortran_order': False, 'shape': (65536, 8192), }".ljust(117) + b"\n")
    )
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr("w1.npy", header + b"\0" * 64)
    with pytest.raises(PolicyFileError, match="w1") as info:
        NumpyPolicy.load(path)
    assert info.value.field == "w1" and "at most" in str(info.value)


def test_cli_fly_policy_flag(tmp_path, capsys):
    bad = _case(tmp_path, "nan", {"w0": np.full((64, 18), np.nan, np.float32)})
    out = tmp_path / "o"
    assert main(["fly", "paper-2d", "--controller", "ppo", "--policy", bad, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "w0" in err and "non-finite" in err
    assert not out.exists()
    assert main(["fly", "paper-2d", "--policy", bad, "--out", str(out)]) == 2
    assert "--policy" in capsys.readouterr().err
