"""Compares the resolved task specs of two checkouts, bitwise: every task of the catalogue,
every TaskSpec field, and per controller its law, every gain, iterations, tolerance,
expect, table, thesis and baseline (floats compared with ==, and their bits).

    .venv/bin/python benchmarks/compare_specs.py /path/to/other/checkout

loads every task with this checkout's ``ilc_mj`` and, in a subprocess with
``PYTHONPATH=<other checkout>``, with the other's, then prints each difference with its
path. Fields only one side has (provenance such as ``ControllerSpec.sources``) are listed,
not compared. Exit status 1 if any value differs or the catalogues differ.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

_ONLY = "<absent>"


def plain(value: Any) -> Any:
    """Returns a picklable, comparable tree: dataclasses as (class name, {field: value})."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return ("@" + type(value).__name__, fields)
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


def dump() -> tuple[str, dict[str, Any]]:
    """Returns the ``ilc_mj`` on sys.path (its folder) and {task: plain(TaskSpec)} by it."""
    import ilc_mj
    from ilc_mj.config import load_task, task_names

    specs = {name: plain(load_task(name)) for name in task_names()}
    root = Path(ilc_mj.__file__).parent
    # an editable install's finder can serve a module the other checkout lacks: refuse a mix
    stray = [
        n
        for n, m in sys.modules.items()
        if n.startswith("ilc_mj")
        and getattr(m, "__file__", None)
        and not Path(m.__file__).is_relative_to(root)
    ]
    if stray:
        raise SystemExit(f"modules from outside {root}: {', '.join(sorted(stray))}")
    return str(root), specs


def same(a: Any, b: Any) -> bool:
    """Returns whether two leaves are equal, floats bit for bit."""
    if isinstance(a, float) and isinstance(b, float):
        return a.hex() == b.hex()
    return type(a) is type(b) and a == b


def diff(old: Any, new: Any, path: str, out: list[str], extra: list[str]) -> int:
    """Appends the differences of two trees to ``out`` (fields one side lacks to
    ``extra``); returns the number of leaves compared."""
    if isinstance(old, tuple) and isinstance(new, tuple) and old[0].startswith("@"):
        if old[0] != new[0]:
            out.append(f"{path}: type {old[0][1:]} -> {new[0][1:]}")
            return 1
        return diff(old[1], new[1], path, out, extra)
    if isinstance(old, dict) and isinstance(new, dict):
        count = 0
        for key in old.keys() | new.keys():
            here = f"{path}.{key}" if path else key
            if key not in old or key not in new:
                extra.append(f"{here}: only in the {'new' if key not in old else 'old'} code")
                continue
            count += diff(old[key], new[key], here, out, extra)
        if list(k for k in old if k in new) != list(k for k in new if k in old):
            out.append(f"{path}: key order {list(old)} -> {list(new)}")
        return count
    if isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            out.append(f"{path}: length {len(old)} -> {len(new)}")
            return 1
        return sum(
            diff(a, b, f"{path}[{i}]", out, extra) for i, (a, b) in enumerate(zip(old, new, strict=True))
        )
    if not same(old, new):
        out.append(f"{path}: {old!r} -> {new!r}")
    return 1


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    other = Path(argv[0]).resolve()
    env = {**os.environ, "PYTHONPATH": str(other), "MUJOCO_GL": "disable"}
    code = (
        "import pickle, sys; sys.path.insert(0, sys.argv[1]); import compare_specs as c; "
        "sys.stdout.buffer.write(pickle.dumps(c.dump()))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(Path(__file__).resolve().parent)],
        env=env,
        capture_output=True,
        cwd=other,
    )
    if proc.returncode:
        print(proc.stderr.decode()[-2000:], file=sys.stderr)
        return 2
    old_package, old = pickle.loads(proc.stdout)
    new_package, new = dump()
    out: list[str] = []
    extra: list[str] = []
    if list(old) != list(new):
        out.append(f"catalogue: {sorted(set(old) ^ set(new))} on one side only")
    leaves = 0
    for name in old.keys() & new.keys():
        leaves += diff(old[name], new[name], name, out, extra)
        ctrl_old = list(old[name][1]["controllers"])
        ctrl_new = list(new[name][1]["controllers"])
        if ctrl_old != ctrl_new:
            out.append(f"{name}: controllers {ctrl_old} -> {ctrl_new}")
    controllers = sum(len(spec[1]["controllers"]) for spec in new.values())
    print(f"old: {old_package}\nnew: {new_package}")
    print(f"{len(new)} tasks, {controllers} controllers, {leaves} values compared")
    kinds = sorted({e.split(": ")[0].split(".")[-1] + ": " + e.split(": ")[1] for e in extra})
    for line in kinds:
        print(f"  not compared (one side only): {line}")
    for line in sorted(out):
        print(f"  DIFFERENT {line}")
    print("identical" if not out else f"{len(out)} differences")
    return 1 if out else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
