"""Schedule: systems are plain functions ``f(world)``; stages run in a fixed order and, inside a
stage, systems run in the order their ``after=`` declarations imply (DESIGN §2).

What a system declares is used: two systems of one stage that touch the same table, column,
resource or object kind, one of them writing it, must be ordered by ``after=`` (directly or
through others); otherwise the schedule refuses to build (:class:`AmbiguousOrder`), as bevy
reports ambiguities, instead of ordering them by name. A table and one of its columns
(``joints`` and ``joints.animation``) overlap; two different columns do not."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from animesh.engine.telemetry import Telemetry

STAGES = ("startup", "ingest", "fixed", "interpolate", "skin", "render")


class AmbiguousOrder(ValueError):
    """Two systems of a stage touch the same data (one writing) with no order between them."""


def _overlap(a: str, b: str) -> bool:
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def conflicts(a: "SystemSpec", b: "SystemSpec") -> list[str]:
    """What ``a`` and ``b`` both touch with at least one of them writing it (sorted)."""
    out = set()
    for w, other in ((a.writes, b.reads + b.writes), (b.writes, a.reads + a.writes)):
        for x in w:
            for y in other:
                if _overlap(x, y):
                    out.add(x if len(x) >= len(y) else y)
    return sorted(out)


@dataclass
class SystemSpec:
    name: str
    fn: Callable
    stage: str
    after: tuple[str, ...] = ()
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()


@dataclass
class Schedule:
    systems: dict[str, SystemSpec] = field(default_factory=dict)
    telemetry: Telemetry = field(default_factory=Telemetry)
    _order: dict[str, list[SystemSpec]] | None = None

    def add(self, fn: Callable, stage: str, *, name: str | None = None, after=(), reads=(), writes=()) -> None:
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}; stages are {', '.join(STAGES)}")
        name = name or fn.__name__
        if name in self.systems:
            raise ValueError(f"system {name!r} added twice")
        self.systems[name] = SystemSpec(name, fn, stage, tuple(after), tuple(reads), tuple(writes))
        self._order = None

    def order(self, stage: str) -> list[SystemSpec]:
        if self._order is None:
            self._order = {s: self._sort(s) for s in STAGES}
        return self._order[stage]

    def _sort(self, stage: str) -> list[SystemSpec]:
        specs = {n: s for n, s in self.systems.items() if s.stage == stage}
        for s in specs.values():
            for a in s.after:
                if a not in self.systems:
                    raise ValueError(f"system {s.name!r} runs after unknown system {a!r}")
                if self.systems[a].stage != stage and STAGES.index(self.systems[a].stage) > STAGES.index(stage):
                    raise ValueError(f"system {s.name!r} in {stage} cannot run after {a!r} in a later stage")
        # Kahn's algorithm; ties broken by name so the order never depends on registration.
        deps = {n: {a for a in s.after if a in specs} for n, s in specs.items()}
        out: list[SystemSpec] = []
        ready = sorted(n for n, d in deps.items() if not d)
        while ready:
            n = ready.pop(0)
            out.append(specs[n])
            for m, d in deps.items():
                if n in d:
                    d.discard(n)
                    if not d and m not in [o.name for o in out] and m not in ready:
                        ready.append(m)
                        ready.sort()
        if len(out) != len(specs):
            cyc = sorted(n for n in specs if n not in [o.name for o in out])
            raise ValueError(f"cycle in after= among {', '.join(cyc)}")
        self._check_ambiguity(stage, out)
        return out

    def _check_ambiguity(self, stage: str, ordered: list[SystemSpec]) -> None:
        """Refuse two systems that touch the same data (one writing) with no order between them."""
        before: dict[str, set[str]] = {}
        for spec in ordered:  # topological: every system's predecessors are known by now
            preds = {a for a in spec.after if a in before}
            for a in list(preds):
                preds |= before[a]
            before[spec.name] = preds
        names = [s.name for s in ordered]
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                if a in before[b] or b in before[a]:
                    continue
                touched = conflicts(self.systems[a], self.systems[b])
                if touched:
                    raise AmbiguousOrder(
                        f"systems {a!r} and {b!r} in stage {stage} both touch {', '.join(touched)} "
                        f"(one writes it) with no order between them: give one of them after=(the other,)")

    def run_stage(self, world, stage: str) -> None:
        for spec in self.order(stage):
            t0 = time.perf_counter()
            spec.fn(world)
            self.telemetry.record(spec.name, time.perf_counter() - t0)
        world.apply_commands()
