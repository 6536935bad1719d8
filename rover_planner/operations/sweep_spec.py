"""Sweep specs: a YAML file naming the cases of a sweep as the product of its axes (docs/sweep.md).

Loading is strict, as mission files are: an unknown field, a wrong type or a missing mission raises
SweepSpecError (exit 2) naming the file, the field and the value. Every mission named is loaded here, and
every generated world drawn, so a spec that loads runs; what a case itself refuses (a heuristic that
over-estimates on its connectivity, say) is that case's error row, not the sweep's.

Each case carries the whole text of its mission file (base mission, hidden obstacles, planner settings),
so that it runs anywhere rover-planner is installed: a worker needs no file of the spec's but the map
images a base mission names.

Example:
    >>> spec = parse_spec('''
    ... missions: [../paper_setup1.yaml]
    ... algorithms: [astar, amended]
    ... link: {loss: [0.0, 0.1]}
    ... ''', "missions/sweeps/s.yaml")
    >>> [(c.algorithm, c.loss) for c in spec.cases]
    [('astar', 0.0), ('astar', 0.1), ('amended', 0.0), ('amended', 0.1)]
    >>> len({c.case_id for c in spec.cases}), spec.cases[0].pair_id == spec.cases[2].pair_id
    (4, True)
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from rover_planner.common.errors import InputError, RoverPlannerError
from rover_planner.mission.schema import FieldReader, load_mission
from rover_planner.mission.world_gen import SHAPES, WorldRecipe, hidden_obstacles, mission_document
from rover_planner.planning.settings import ALGORITHMS

KNOWN = ("map", "none", "world")
HEURISTICS = ("auto", "euclidean", "manhattan", "octile")
_TOP = {"name", "description", "missions", "algorithms", "known", "planner", "link", "seeds", "plan_only",
        "repeats", "timeout_s"}
_GENERATE = {"base", "worlds", "obstacles", "shapes", "seed", "keep_out"}


class SweepSpecError(InputError):
    """A sweep spec is malformed or names impossible values (exit 2)."""


@dataclass(frozen=True)
class Case:
    """One drive (or plan) of a sweep: its axes, and the mission file it runs."""

    sweep: str
    index: int  # place in the spec's product: the order reports list values in
    mission: str  # the mission's name
    mission_file: str  # as the spec names it
    world: int | None  # generated world's number; None for a mission file as it is
    world_seed: int | None
    hidden: int  # hidden obstacles added
    algorithm: str
    known: str  # map | none | world
    turn_cost: str  # "" (the mission's), "auto", or metres per 90 degrees
    connectivity: int | None  # None: the mission's
    heuristic: str  # "": the mission's
    loss: float
    latency_ms: float
    seed: int  # the link impairments' seed
    plan_only: bool
    repeats: int
    timeout_s: float
    document: str  # the mission file's text
    generator: str = ""  # the world recipe, as JSON: part of the case's identity

    def axes(self) -> dict[str, Any]:
        """What makes the case what it is (its id is a hash of these)."""
        return {"mission_file": self.mission_file, "generator": self.generator, "world": self.world,
                "algorithm": self.algorithm, "known": self.known, "turn_cost": self.turn_cost,
                "connectivity": self.connectivity, "heuristic": self.heuristic, "loss": self.loss,
                "latency_ms": self.latency_ms, "seed": self.seed, "plan_only": self.plan_only}

    @property
    def case_id(self) -> str:
        """Stable across runs and machines: rerunning a sweep finds its cases by it."""
        return _digest(self.axes())

    @property
    def pair_id(self) -> str:
        """The same for the cases that differ only in their algorithm (the baseline ratio joins on it)."""
        return _digest({k: v for k, v in self.axes().items() if k != "algorithm"})


def _digest(value: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SweepSpec:
    """A loaded spec: its name, its source text and its cases in product order."""

    source: str
    name: str
    text: str
    cases: list[Case]


def _show(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _Fields(FieldReader):
    """A mapping of the spec, each error naming the file and the dotted field."""

    error = SweepSpecError

    def bad(self, key: str, value: Any, reason: str) -> SweepSpecError:
        return SweepSpecError(self.source, self.at(key), _show(value), reason)

    def axis(self, key: str, default: list[Any], check: Any) -> list[Any]:
        """A list of values (a single value is a list of one), each passed through `check(value) -> value`
        (which raises ValueError with the reason)."""
        raw = self.data.get(key, default)
        values = raw if isinstance(raw, list) else [raw]
        if not values:
            raise self.bad(key, raw, "must name at least one value")
        out = []
        for v in values:
            try:
                out.append(check(v))
            except ValueError as e:
                raise self.bad(key, v, str(e)) from None
        if len(set(map(repr, out))) != len(out):
            raise self.bad(key, raw, "names a value twice")
        return out

    def scalar(self, key: str, default: Any, check: Any) -> Any:
        if key not in self.data:
            return default
        try:
            return check(self.data[key])
        except ValueError as e:
            raise self.bad(key, self.data[key], str(e)) from None


def _choice(choices: tuple[str, ...]) -> Any:
    def check(v: Any) -> str:
        if v not in choices:
            raise ValueError(f"must be one of {', '.join(choices)}")
        return str(v)
    return check


def _number(lo: float, hi: float = math.inf, *, whole: bool = False) -> Any:
    def check(v: Any) -> float | int:
        if isinstance(v, bool) or not isinstance(v, int if whole else int | float) or not math.isfinite(v):
            raise ValueError("must be a whole number" if whole else "must be a number")
        if not lo <= v <= hi:
            raise ValueError(f"must be from {lo:g} to {hi:g}" if math.isfinite(hi) else f"must be >= {lo:g}")
        return int(v) if whole else float(v)
    return check


def _turn_cost(v: Any) -> str:
    if v == "auto":
        return "auto"
    return f"{_number(0.0)(v):g}"


def _flag(v: Any) -> bool:
    if not isinstance(v, bool):
        raise ValueError("must be true or false")
    return v


def _shapes(f: _Fields, raw: Any) -> tuple[tuple[str, Any], ...]:
    items = raw if isinstance(raw, list) else [raw]
    out: list[tuple[str, Any]] = []
    for i, item in enumerate(items):
        at = f"shapes[{i}]"
        if not (isinstance(item, dict) and len(item) == 1 and next(iter(item)) in SHAPES):
            raise f.bad(at, item, "must be one of {rect: [w, h]}, {circle: r}, {segment: length} (cells)")
        (kind, size), = item.items()
        if kind == "rect":
            if not (isinstance(size, list) and len(size) == 2 and all(
                    isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in size)):
                raise f.bad(f"{at}.rect", size, "must be [width, height], whole cells >= 1")
            out.append(("rect", (size[0], size[1])))
        else:
            try:
                out.append((kind, _number(0.0 if kind == "circle" else 1.0)(size)))
            except ValueError as e:
                raise f.bad(f"{at}.{kind}", size, str(e) + " of cells") from None
    if not out:
        raise f.bad("shapes", raw, "must name at least one shape")
    return tuple(out)


@dataclass(frozen=True)
class _MissionEntry:
    """A mission the spec names: a file as it is, or the worlds generated from it."""

    written: str  # as the spec names it
    path: Path
    recipe: WorldRecipe | None = None
    worlds: int = 0


def _missions(top: _Fields, base: Path) -> list[_MissionEntry]:
    raw = top.data.get("missions")
    if not isinstance(raw, list) or not raw:
        raise top.bad("missions", raw, "is required: a list of mission files or {generate: ...}")
    out = []
    for i, item in enumerate(raw):
        at = f"missions[{i}]"
        if isinstance(item, str):
            out.append(_MissionEntry(item, (base / item).resolve()))
            continue
        if not (isinstance(item, dict) and set(item) <= {"file", "generate"} and len(item) == 1):
            raise top.bad(at, item, "must be a mission file, {file: PATH} or {generate: {base: PATH, ...}}")
        if "file" in item:
            if not isinstance(item["file"], str):
                raise top.bad(f"{at}.file", item["file"], "must be a path")
            out.append(_MissionEntry(item["file"], (base / item["file"]).resolve()))
            continue
        g = _Fields(top.source, item["generate"], f"{at}.generate", _GENERATE)
        if not isinstance(g.data.get("base"), str):
            raise g.bad("base", g.data.get("base"), "is required: the mission file the worlds start from")
        recipe = WorldRecipe(count=g.scalar("obstacles", 1, _number(0, whole=True)),
                             shapes=_shapes(g, g.data.get("shapes", [{"rect": [1, 1]}])),
                             seed=g.scalar("seed", 0, _number(0, whole=True)),
                             keep_out=g.scalar("keep_out", 1, _number(0, whole=True)))
        worlds = g.scalar("worlds", 1, _number(1, 1_000_000, whole=True))
        out.append(_MissionEntry(g.data["base"], (base / g.data["base"]).resolve(), recipe, worlds))
    return out


def _planner_fields(turn_cost: str, connectivity: int | None, heuristic: str) -> dict[str, Any]:
    """The mission file's `planner:` fields a case sets (a turn cost in metres is the paper's cost model)."""
    fields: dict[str, Any] = {}
    if turn_cost == "auto":
        fields["turn_cost_m"] = "auto"
    elif turn_cost:
        fields |= {"turn_cost_m": float(turn_cost), "cost": "paper"}
    if connectivity is not None:
        fields["connectivity"] = connectivity
    if heuristic:
        fields["heuristic"] = heuristic
    return fields


def parse_spec(text: str, source: str) -> SweepSpec:
    """Parse and validate spec YAML `text` (relative paths are from the folder of `source`)."""
    base = Path(source).resolve().parent
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise SweepSpecError(source, f"line {mark.line + 1}" if mark else None, "",
                             f"not valid YAML: {getattr(e, 'problem', None) or e}") from None
    if data is None:
        raise SweepSpecError(source, None, "", "the file is empty; a sweep needs at least missions")
    top = _Fields(source, data, "", _TOP)
    name = top.scalar("name", Path(source).stem, lambda v: v if isinstance(v, str) and v else _bad("a name"))
    entries = _missions(top, base)
    algorithms = top.axis("algorithms", ["amended"], _choice(ALGORITHMS))
    known = top.axis("known", ["map"], _choice(KNOWN))
    p = _Fields(source, top.data.get("planner", {}), "planner", {"turn_cost", "connectivity", "heuristic"})
    turn_costs = p.axis("turn_cost", [""], lambda v: "" if v == "" else _turn_cost(v))
    connectivities = p.axis("connectivity", [None], lambda v: v if v is None else _conn(v))
    heuristics = p.axis("heuristic", [""], lambda v: "" if v == "" else _choice(HEURISTICS)(v))
    link = _Fields(source, top.data.get("link", {}), "link", {"loss", "latency_ms"})
    losses = link.axis("loss", [0.0], _number(0.0, 1.0))
    latencies = link.axis("latency_ms", [0.0], _number(0.0, 10_000.0))
    seeds = top.axis("seeds", [0], _number(0, 2**31 - 1, whole=True))
    plan_only = top.scalar("plan_only", False, _flag)
    repeats = top.scalar("repeats", 1, _number(1, 1000, whole=True))
    timeout_s = top.scalar("timeout_s", 600.0, _number(1.0))
    if "description" in top.data and not isinstance(top.data["description"], str):
        raise top.bad("description", top.data["description"], "must be a string")

    cases: list[Case] = []
    for entry in entries:
        mission = load_mission(entry.path)  # a MissionError names the mission file: exit 2 as well
        try:
            base_doc = yaml.safe_load(entry.path.read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as e:  # load_mission read it a moment ago
            raise SweepSpecError(source, "missions", entry.written, str(e)) from None
        base_doc["name"] = mission.name
        worlds: list[tuple[int | None, list[dict[str, Any]]]] = [(None, [])]
        generator = ""
        if entry.recipe is not None:
            recipe = entry.recipe
            generator = json.dumps({"obstacles": recipe.count, "shapes": recipe.shapes, "seed": recipe.seed,
                                    "keep_out": recipe.keep_out})
            worlds = [(i, hidden_obstacles(mission, recipe, i)) for i in range(entry.worlds)]
        for (world, hidden), algorithm, kn, tc, conn, heur, loss, lat, seed in itertools.product(
                worlds, algorithms, known, turn_costs, connectivities, heuristics, losses, latencies, seeds):
            doc = mission_document(base_doc, entry.path.parent, hidden, _planner_fields(tc, conn, heur))
            cases.append(Case(
                sweep=name, index=len(cases), mission=mission.name, mission_file=entry.written, world=world,
                world_seed=None if entry.recipe is None else entry.recipe.seed, hidden=len(hidden),
                algorithm=algorithm, known=kn, turn_cost=tc, connectivity=conn, heuristic=heur, loss=loss,
                latency_ms=lat, seed=seed, plan_only=plan_only, repeats=repeats, timeout_s=timeout_s,
                document=yaml.safe_dump(doc, sort_keys=False), generator=generator))
    ids = [c.case_id for c in cases]
    if len(set(ids)) != len(ids):
        raise SweepSpecError(source, "missions", "", "names the same mission twice")
    return SweepSpec(source, name, text, cases)


def _bad(what: str) -> Any:
    raise ValueError(f"must be {what}")


def _conn(v: Any) -> int:
    if v not in (4, 8) or isinstance(v, bool):
        raise ValueError("must be 4 or 8")
    return int(v)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate the sweep spec at `path`."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SweepSpecError(str(path), None, "", "sweep spec not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SweepSpecError(str(path), None, "", f"cannot read the sweep spec: {e}") from None
    try:
        return parse_spec(text, str(path))
    except SweepSpecError:
        raise
    except RoverPlannerError as e:  # a mission the spec names: its own one-line error, said to be the spec's
        raise SweepSpecError(str(path), "missions", "", str(e)) from None
