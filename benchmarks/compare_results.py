"""Compares two results directories of `ilc-mj bench` run by run.

    python benchmarks/compare_results.py OLD_DIR NEW_DIR

For every (task, controller) in either directory it prints whether converged-at and max |e|
per trial are bitwise equal, the largest relative difference of max |e| otherwise, and the
pairs present in only one of them. It reads the per-sample arrays too (``runs/*.npz``:
y, u, e) and says whether they are bitwise equal. Exit code 0 when every pair is identical.
Used to show that a change which must not alter results (a refactoring, moving defaults
out of task files) did not.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def _runs(directory: Path) -> dict[tuple[str, str], Path]:
    out = {}
    for path in sorted((directory / "runs").glob("*.json")):
        data = json.loads(path.read_text())
        out[(data["task"], data["controller"])] = path
    return out


def _compare(old: Path, new: Path) -> tuple[bool, str]:
    a, b = json.loads(old.read_text()), json.loads(new.read_text())
    ea = np.asarray(a["metrics"]["max_abs_error"], dtype=float)
    eb = np.asarray(b["metrics"]["max_abs_error"], dtype=float)
    same_conv = a["converged_at"] == b["converged_at"]
    same_max = ea.shape == eb.shape and bool(np.array_equal(ea, eb))
    with np.load(old.with_suffix(".npz")) as za, np.load(new.with_suffix(".npz")) as zb:
        keys = [k for k in ("y", "u", "e") if k in za and k in zb]
        same_arrays = all(np.array_equal(za[k], zb[k]) for k in keys)
    text = f"converged at {a['converged_at']} / {b['converged_at']}"
    if same_max:
        text += ", max|e| bitwise equal"
    elif ea.shape == eb.shape:
        rel = np.max(np.abs(ea - eb) / np.maximum(np.abs(ea), 1e-300))
        text += f", max|e| differs (largest relative {rel:.2e})"
    else:
        text += f", max|e| shapes {ea.shape} / {eb.shape}"
    text += ", arrays y/u/e " + ("bitwise equal" if same_arrays else "differ")
    return same_conv and same_max and same_arrays, text


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    old, new = (Path(p) for p in argv)
    for d in (old, new):
        if not (d / "runs").is_dir():
            print(f"compare_results: {d}: no runs/ folder (not a bench results directory)", file=sys.stderr)
            return 2
    ra, rb = _runs(old), _runs(new)
    identical = 0
    for key in sorted(set(ra) | set(rb)):
        name = f"{key[0]} · {key[1]}"
        if key not in rb or key not in ra:
            print(f"{name}: only in {'old' if key in ra else 'new'}")
            continue
        same, text = _compare(ra[key], rb[key])
        identical += same
        print(f"{'same' if same else 'DIFF'}  {name}: {text}")
    total = len(set(ra) | set(rb))
    print(f"{identical} of {total} runs identical")
    return 0 if identical == total else 1


if __name__ == "__main__":
    sys.exit(main())
