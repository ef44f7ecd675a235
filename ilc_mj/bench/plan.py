"""The jobs of a benchmark: every (task, controller) pair of the catalogue, or a selection.

:func:`plan` lists them from the task files; each controller's ``table``, ``thesis``,
``baseline`` and ``expect`` travel with its job, so a report needs no task file.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from ilc_mj.config import controller_overrides, load_task, task_names, task_path
from ilc_mj.errors import ConfigError
from ilc_mj.plants import plant_names
from ilc_mj.run.results import run_stem

#: --quick: 3 iterations of one thesis controller per law on the shortest task of every
#: plant (the plant registry's) whose trial is at most QUICK_MAX_STEPS control steps
QUICK_ITERATIONS = 3
QUICK_MAX_STEPS = 5000  # the rigid arm's 8 s (4000 steps) is in, the flexible arm's 40 s is not
#: the report table of the catalogue's references beyond the thesis' (faster, larger,
#: multi-sine, minimum-jerk, measured …); --quick leaves them out: it shows the thesis
BEYOND_THESIS = "Beyond the thesis"
#: the report table of the literature's ILC variants (tasks/srv02_*/defaults.toml): not the
#: thesis' controllers either, so --quick leaves them out too
VARIANTS = "Variants"


@dataclass(frozen=True)
class Job:
    """One (task, controller) run to do, with what the report needs to know about it."""

    task: str
    controller: str
    law: str
    iterations: int
    horizon_steps: int
    control_timestep: float
    table: str = ""
    baseline: bool = False
    thesis: dict[str, Any] = field(default_factory=dict)
    expect: dict[str, Any] | None = None
    tolerance: float | None = None
    angular: tuple[bool, ...] = ()
    overrides: dict[str, Any] = field(default_factory=dict)
    #: the named condition set its overrides hold (``tasks/<plant>/conditions.toml``); ""
    #: for the task as it is
    condition: str = ""
    #: stop the run at the first trial after which its learning is diverging
    #: (:func:`ilc_mj.run.metrics.diverging`; ``--stop-diverging``)
    stop_diverging: bool = False

    @property
    def stem(self) -> str:
        """Returns the file stem of the job's run (``srv02_rigid_sine__pd``; under a
        condition set ``srv02_rigid_sine__pd@noise``)."""
        stem = run_stem(self.task, self.controller)
        return f"{stem}@{self.condition}" if self.condition else stem

    @property
    def cost(self) -> int:
        """Returns the number of control steps the job simulates (to schedule long first)."""
        return self.iterations * self.horizon_steps

    def to_dict(self) -> dict[str, Any]:
        """Returns the job as JSON-ready data."""
        out = asdict(self)
        out["angular"] = list(self.angular)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Job:
        """Inverse of :meth:`to_dict` (unknown keys, e.g. a job's status, are ignored)."""
        known = {f for f in cls.__dataclass_fields__}
        kwargs = {k: v for k, v in data.items() if k in known}
        kwargs["angular"] = tuple(kwargs.get("angular", ()))
        return cls(**kwargs)


def _select(names: Sequence[str], patterns: Sequence[str] | None, what: str) -> list[str]:
    if not patterns:
        return list(names)
    out: list[str] = []
    for pattern in patterns:
        hits = [n for n in names if fnmatch.fnmatchcase(n, pattern)]
        if not hits:
            raise ConfigError(
                f"--{what}", pattern, f"matches no {what[:-1]} (known: {', '.join(names) or 'none'})"
            )
        out += [h for h in hits if h not in out]
    return out


def select_tasks(patterns: Sequence[str], names: Sequence[str] | None = None, scope: str = "") -> list[str]:
    """Returns the tasks among ``names`` (default: the catalogue) that names or shell
    patterns (``srv02_rigid/*``) pick, in catalogue order; an unknown name (the closest
    names said) or a pattern that matches nothing is an error (``scope`` says among what)."""
    names = task_names() if names is None else list(names)
    out: list[str] = []
    for pattern in patterns:
        if not any(ch in pattern for ch in "*?["):
            task_path(pattern)  # an unknown name: UnknownTaskError with the closest names
        hits = [n for n in names if fnmatch.fnmatchcase(n, pattern)]
        if not hits:
            raise ConfigError("--tasks", pattern, f"matches no task{scope}")
        out += [h for h in hits if h not in out]
    return out


def plan(
    tasks: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    iterations: int | None = None,
    sets: dict[str, Any] | None = None,
    require_all: bool = False,
) -> list[Job]:
    """Returns the jobs: every controller of every catalogue task, in catalogue order.

    ``tasks`` and ``controllers`` filter by name (shell patterns: ``qdrone/*``).
    ``iterations`` replaces every controller's own; ``sets`` are ``--set`` overrides
    (task keys, or gains of each controller). With ``require_all``, every name in
    ``controllers`` must exist in every task (``compare``).
    """
    for name in tasks or ():
        if not any(ch in name for ch in "*?["):
            task_path(name)  # an unknown name: UnknownTaskError with the closest names
    jobs: list[Job] = []
    names = _select(task_names(), tasks, "tasks") if tasks else task_names()
    for task in names:
        spec = load_task(task)
        wanted = list(spec.controllers)
        if controllers:
            if require_all:
                missing = [c for c in controllers if c not in spec.controllers]
                if missing:
                    raise ConfigError(
                        spec.source,
                        "controllers",
                        f"no controller {missing[0]!r} (configured: {', '.join(spec.controllers) or 'none'})",
                    )
                wanted = list(controllers)
            else:
                wanted = [c for c in wanted if any(fnmatch.fnmatchcase(c, p) for p in controllers)]
        for name in wanted:
            overrides = controller_overrides(name, dict(sets or {}))
            jobs.append(make_job(task, name, iterations, overrides, spec if not overrides else None))
    if controllers and not jobs:
        raise ConfigError("--controllers", ",".join(controllers), "matches no controller")
    return jobs


def make_job(
    task: str,
    controller: str,
    iterations: int | None = None,
    overrides: dict[str, Any] | None = None,
    spec=None,
) -> Job:
    """Returns the job of one controller of a task loaded with ``overrides`` (task keys, as
    ``load_task`` takes them: they may add the controller, ``controllers.<name>.law``);
    ``iterations`` replaces the controller's own. ``spec``: the task already loaded with
    those overrides."""
    overrides = dict(overrides or {})
    job_spec = spec if spec is not None else load_task(task, **overrides)
    ctrl = job_spec.controllers[controller]
    return Job(
        task=task,
        controller=controller,
        law=ctrl.law,
        iterations=iterations or ctrl.iterations,
        horizon_steps=job_spec.horizon_steps,
        control_timestep=job_spec.control_timestep,
        table=ctrl.table,
        baseline=ctrl.baseline,
        thesis=dict(ctrl.thesis),
        expect=None if ctrl.expect is None else asdict(ctrl.expect),
        tolerance=ctrl.tolerance,
        angular=tuple(job_spec.angular),
        overrides=overrides,
    )


def quick_plan() -> list[Job]:
    """Returns the ``--quick`` jobs, a first look in well under 30 s: for every plant of the
    registry, its shortest task of at most ``QUICK_MAX_STEPS`` steps that has thesis
    controllers (a ``table`` other than ``BEYOND_THESIS`` and ``VARIANTS``, not a
    baseline), the first of them for each law, 3 iterations each; longest first, as the
    pool runs them."""
    specs = [load_task(n) for n in task_names()]
    jobs: list[Job] = []
    for plant in plant_names():
        candidates = sorted(
            (s for s in specs if s.plant == plant and s.horizon_steps <= QUICK_MAX_STEPS),
            key=lambda s: (s.horizon_steps * s.control_timestep, s.name),
        )
        for spec in candidates:
            first: dict[str, str] = {}  # law -> its first thesis controller
            for name, ctrl in spec.controllers.items():
                if ctrl.table and ctrl.table not in (BEYOND_THESIS, VARIANTS) and not ctrl.baseline:
                    first.setdefault(ctrl.law, name)
            if first:
                jobs += plan([spec.name], list(first.values()), QUICK_ITERATIONS)
                break
    return sorted(jobs, key=lambda j: -j.cost)
