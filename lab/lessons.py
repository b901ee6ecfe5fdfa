"""Lessons: the TOML preset schema, loading and validation, --set overrides, variants.

A lesson is data. `load_lesson` reads and validates a preset (pydantic), `Lesson.apply`
returns a copy with dotted-key overrides (`controller.kp = 20`), `Lesson.variant(name)`
returns the base with one variant's overrides on top. Nothing in a preset is executed.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any, Literal

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from lab.exceptions import LessonError
from lab.names import CHECKABLE
from lab.paths import lessons_dir as default_lessons_dir

MAX_PRESET_BYTES = 64 * 1024  # a preset is a page of text; anything larger is not one

Gain = float | list[float]
ControllerName = Literal["pd", "pid", "feedforward", "computed_torque", "task_space"]
PlotName = Literal["error", "torque", "effort", "lyapunov", "position", "pose_error"]
SE3_REFERENCES = ("se3_fixed", "se3_screw", "se3_circle")
PanelName = Literal["theory", "routh", "root_locus"]
METRIC_NAMES = CHECKABLE


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


def _finite(v):
    values = v if isinstance(v, list) else [v]
    if any(not math.isfinite(x) for x in values if x is not None):
        raise ValueError("must be a finite number")
    return v


MAX_GAIN = 1e6  # the same bound the controllers enforce


def _gain(v):
    values = v if isinstance(v, list) else [v]
    if any(x is not None and not (math.isfinite(x) and 0.0 <= x <= MAX_GAIN) for x in values):
        raise ValueError(f"a gain must be in [0, {MAX_GAIN:g}]")
    return v


class Text(_Strict):
    objective: str
    try_this: str
    watch_for: str
    key_equation: str = ""


class ControllerSpec(_Strict):
    type: ControllerName
    kp: Gain = 0.0
    ki: Gain = 0.0
    kd: Gain = 0.0
    anti_windup: Literal["none", "clamp", "conditional"] = "none"
    e_int_max: Gain | None = None
    damping: float | None = Field(None, gt=0.0, lt=1.0)  # task_space: relative damping of Lambda~
    null_damping: float | None = Field(None, ge=0.0)  # task_space: damping of self-motion [1/s]

    _check = field_validator("kp", "ki", "kd", "e_int_max")(_gain)


class ModelErrorSpec(_Strict):
    mass: float = Field(0.0, gt=-1.0, le=10.0)
    com: float = Field(0.0, gt=-1.0, le=10.0)
    friction: float = Field(0.0, ge=-1.0, le=10.0)
    gravity: bool = True


class ReferenceSpec(_Strict):
    type: Literal["setpoint", "quintic", "sinusoid", "se3_fixed", "se3_screw", "se3_circle"]
    q: Gain | None = None  # set-point, or the end of a quintic move [rad]
    q0: Gain | None = None  # start of a quintic move (default: the initial q) [rad]
    T: float = Field(2.0, gt=0.0, le=600.0)  # quintic move time [s]
    t0: float = Field(0.0, ge=0.0)  # quintic start time [s]
    center: Gain = 0.0  # sinusoid centre [rad]
    amplitude: Gain = 0.0  # sinusoid amplitude [rad]
    frequency: Gain = 0.5  # sinusoid frequency [Hz]
    phase: Gain = 0.0  # sinusoid phase [rad]
    # task space (SE(3)) references, in the space frame {s}
    position: list[float] | None = None  # se3_fixed / se3_screw: target position [m]
    rpy: list[float] | None = None  # target orientation, roll-pitch-yaw [rad] (default: the start's)
    radius: float = Field(0.1, gt=0.0, le=2.0)  # se3_circle radius [m]
    normal: list[float] = Field(default_factory=lambda: [0.0, 0.0, 1.0])  # se3_circle plane normal
    ramp: float = Field(0.5, ge=0.0)  # se3_circle: time to come up to speed [s]
    circle_center: list[float] | None = None  # se3_circle centre [m] (default: through the start)

    _check = field_validator(
        "q", "q0", "center", "amplitude", "frequency", "phase", "position", "rpy", "normal", "circle_center"
    )(_finite)

    @model_validator(mode="after")
    def _needs_target(self):
        if self.type in ("setpoint", "quintic") and self.q is None:
            raise ValueError(f"reference.q: a {self.type} reference needs a target q [rad]")
        if self.type in ("se3_fixed", "se3_screw") and self.position is None:
            raise ValueError(f"reference.position: a {self.type} reference needs a target position [m]")
        for name in ("position", "rpy", "normal", "circle_center"):
            value = getattr(self, name)
            if value is not None and len(value) != 3:
                raise ValueError(f"reference.{name}: give 3 values, got {len(value)}")
        return self

    @property
    def task_space(self) -> bool:
        return self.type in SE3_REFERENCES


class InitialSpec(_Strict):
    q: Gain | None = None  # default: the robot's home configuration [rad]
    qdot: Gain = 0.0

    _check = field_validator("q", "qdot")(_finite)


class ExpectSpec(_Strict):
    """One check `lab check` runs: a metric of a run against a bound, a theory value or a variant."""

    metric: str
    variant: str | None = None  # default: the base run
    joint: int | None = Field(None, ge=0)  # per-joint metrics: default the largest |value|
    below: float | None = None
    above: float | None = None
    equals: bool | float | None = None
    near: float | str | None = None  # a number, or another metric of the same run
    tol: float = Field(0.0, ge=0.0)
    rel_tol: float = Field(0.0, ge=0.0)
    below_variant: str | None = None  # the same metric of another variant ("base" for the base)
    above_variant: str | None = None
    factor: float = Field(1.0, gt=0.0)
    why: str = ""

    @field_validator("metric")
    @classmethod
    def _known_metric(cls, v):
        if v not in METRIC_NAMES:
            raise ValueError(f"unknown metric {v!r}; allowed: {', '.join(METRIC_NAMES)}")
        return v

    @model_validator(mode="after")
    def _one_test(self):
        tests = [self.below, self.above, self.equals, self.near, self.below_variant, self.above_variant]
        if sum(x is not None for x in tests) == 0:
            raise ValueError("an expectation needs one of below, above, equals, near, below_variant, above_variant")
        return self


class Lesson(_Strict):
    id: str = Field(pattern=r"^[a-z0-9][a-z0-9-]*$")
    title: str
    text: Text
    robot: str = "single_joint"
    gravity: float = Field(9.81, ge=0.0, le=100.0)  # [m/s^2]
    duration: float = Field(5.0, gt=0.0, le=600.0)  # [s]
    dt: float = Field(1e-3, ge=1e-5, le=0.1)  # servo period [s]
    substeps: int = Field(1, ge=1, le=100)  # RK4 steps per servo period
    velocity: Literal["finite_difference", "true"] = "finite_difference"
    torque_limit: Gain | None = None  # [N m]
    controller: ControllerSpec
    controllers: list[ControllerName] = Field(default_factory=list)  # offered in the browser
    model_error: ModelErrorSpec = Field(default_factory=ModelErrorSpec)
    reference: ReferenceSpec
    initial: InitialSpec = Field(default_factory=InitialSpec)
    plots: list[PlotName] = Field(default_factory=lambda: ["error", "torque"])
    analysis: list[PanelName] = Field(default_factory=list)
    variants: dict[str, dict[str, Any]] = Field(default_factory=dict)
    expect: list[ExpectSpec] = Field(default_factory=list)

    _check = field_validator("torque_limit")(_finite)

    @model_validator(mode="after")
    def _controller_fits_reference(self):
        if self.controller.type == "task_space" and not self.reference.task_space:
            raise ValueError(
                f"reference.type: the task_space controller needs an SE(3) reference ({', '.join(SE3_REFERENCES)}); "
                f"got {self.reference.type!r}"
            )
        return self

    @model_validator(mode="after")
    def _variants_valid(self):
        for name, over in self.variants.items():
            if name == "base":
                raise ValueError("variants: 'base' is the name of the run without a variant")
            bad = {"id", "variants", "expect"} & set(over)
            if bad:
                raise ValueError(f"variants.{name}: may not set {', '.join(sorted(bad))}")
        if self.variants:
            for name in self.variants:  # each variant must itself be a valid lesson
                try:
                    self.variant(name)
                except LessonError as exc:
                    raise ValueError(
                        str(exc).replace(f"lesson {self.id}, variant {name}: ", f"variants.{name}: ")
                    ) from None
        names = set(self.variants) | {"base"}
        for ex in self.expect:
            for ref in (ex.variant, ex.below_variant, ex.above_variant):
                if ref is not None and ref not in names:
                    raise ValueError(f"expect: variant {ref!r} is not declared; declared: {', '.join(sorted(names))}")
        return self

    # --- derived lessons -----------------------------------------------------------

    def data(self) -> dict[str, Any]:
        """The preset as plain data (what the TOML file holds)."""
        return self.model_dump(exclude_none=True)

    def apply(self, settings: dict[str, Any] | None = None, **nested) -> Lesson:
        """A copy with overrides: dotted keys (`{"controller.kp": 20}`) and/or nested dicts."""
        data = self.data()
        for key, value in (settings or {}).items():
            _set_dotted(data, key, value)
        _merge(data, nested)
        return validate(data, f"lesson {self.id}")

    def variant(self, name: str) -> Lesson:
        """The base lesson with the overrides of variant `name` (its own variants dropped)."""
        if name == "base":
            return self
        if name not in self.variants:
            allowed = ", ".join(self.variants) or "none (this lesson has no variants)"
            raise LessonError(f"--variant: unknown variant {name!r} of lesson {self.id}; allowed: {allowed}")
        over = copy.deepcopy(self.variants[name])
        over.pop("label", None)
        data = self.data()
        data["variants"], data["expect"] = {}, []
        _merge(data, over)
        return validate(data, f"lesson {self.id}, variant {name}")

    def variant_label(self, name: str) -> str:
        return str(self.variants.get(name, {}).get("label", name))

    def to_toml(self) -> str:
        """The lesson as a TOML preset that load_lesson (and `lab run`) accept unchanged."""
        return tomli_w.dumps(self.data())


# --- dict helpers ------------------------------------------------------------------


def _merge(dst: dict, src: dict) -> dict:
    """Deep-merge src into dst; dotted keys inside src are expanded."""
    for key, value in src.items():
        if "." in key:
            _set_dotted(dst, key, value)
        elif isinstance(value, dict) and isinstance(dst.get(key), dict) and key != "variants":
            _merge(dst[key], value)
        else:
            dst[key] = copy.deepcopy(value)
    return dst


def _set_dotted(data: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise LessonError(f"{key}: {part!r} is a value, not a table of fields")
        node = nxt
    if isinstance(value, dict) and isinstance(node.get(parts[-1]), dict):
        _merge(node[parts[-1]], value)
    else:
        node[parts[-1]] = value


def parse_value(text: str) -> Any:
    """A --set value: a TOML value if it parses as one (1e-3, true, [1, 2]), else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_settings(pairs: list[str]) -> dict[str, Any]:
    """['controller.kp=20', 'gravity=0'] -> {'controller.kp': 20, 'gravity': 0}."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise LessonError(f"--set: expected KEY=VALUE (e.g. controller.kp=20), got {pair!r}")
        out[key.strip()] = parse_value(value.strip())
    return out


# --- validation with one clear line --------------------------------------------------


def _fields_at(loc: tuple) -> list[str] | None:
    """The field names of the schema table at `loc` (e.g. ("controller",)), for error hints."""
    model: type[BaseModel] | None = Lesson
    for part in loc:
        if isinstance(part, int):  # an index into [[expect]]
            continue
        field = model.model_fields.get(part) if model is not None else None
        if field is None:
            return None
        ann = field.annotation
        candidates = (ann, *getattr(ann, "__args__", ()))
        model = next((a for a in candidates if isinstance(a, type) and issubclass(a, BaseModel)), None)
        if model is None and part == "expect":
            model = ExpectSpec
    return list(model.model_fields) if model is not None else None


def _one_line(exc: ValidationError, source: str) -> str:
    errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")  # typos first
    err = errors[0]
    loc = tuple(
        p for p in err["loc"] if not (isinstance(p, str) and ("[" in p or p in ("float", "list[float]", "bool")))
    )
    where = ".".join(str(p) for p in loc)
    prefix = f"{source}: {where}: " if where else f"{source}: "
    if err["type"] == "extra_forbidden":
        allowed = _fields_at(loc[:-1])
        hint = f"; allowed: {', '.join(allowed)}" if allowed else ""
        return f"{source}: unknown field {where!r}{hint}"
    if err["type"] == "missing":
        return f"{prefix}required field is missing"
    msg = err["msg"].removeprefix("Value error, ")
    got = err.get("input")
    if isinstance(got, (dict, list)) or len(repr(got)) > 60 or "got" in msg:
        return f"{prefix}{msg}"
    return f"{prefix}{msg} (got {got!r})"


def validate(data: dict[str, Any], source: str = "preset") -> Lesson:
    """A Lesson from plain data, or LessonError with one line naming the field."""
    try:
        return Lesson.model_validate(data)
    except ValidationError as exc:
        raise LessonError(_one_line(exc, source)) from None


# --- files -------------------------------------------------------------------------


def lesson_from_text(text: str | bytes, source: str = "preset") -> Lesson:
    """Parse and validate a preset's text (e.g. a file uploaded in the browser)."""
    raw = text.encode() if isinstance(text, str) else text
    if len(raw) > MAX_PRESET_BYTES:
        raise LessonError(
            f"{source}: a preset is at most {MAX_PRESET_BYTES // 1024} KiB, this one is {len(raw) // 1024} KiB"
        )
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise LessonError(f"{source}: not a text file (a preset is UTF-8 TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise LessonError(f"{source}: not valid TOML ({exc})") from None
    return validate(data, source)


def load_file(path: Path) -> Lesson:
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise LessonError(f"lesson file {path}: cannot be read ({exc.strerror})") from None
    return lesson_from_text(raw, str(path))


def lesson_files(lessons_dir: Path | None = None) -> list[Path]:
    folder = Path(lessons_dir) if lessons_dir is not None else default_lessons_dir()
    if not folder.is_dir():
        raise LessonError(f"--lessons-dir: {folder} is not a folder")
    return sorted(folder.glob("*.toml"))


def list_lessons(lessons_dir: Path | None = None) -> list[Lesson]:
    """Every lesson in the folder, in file-name order (the chapter's order)."""
    lessons = [load_file(p) for p in lesson_files(lessons_dir)]
    seen: dict[str, int] = {}
    for lesson in lessons:
        seen[lesson.id] = seen.get(lesson.id, 0) + 1
    dup = [k for k, n in seen.items() if n > 1]
    if dup:
        raise LessonError(f"--lessons-dir: lesson id {dup[0]!r} is used by more than one file")
    return lessons


def load_lesson(lesson: str | Path, lessons_dir: Path | None = None) -> Lesson:
    """A lesson by id (searched in the lessons folder) or by the path of a TOML file."""
    text = str(lesson)
    path = Path(text).expanduser()
    if text.endswith(".toml") or path.is_file():
        if not path.is_file():
            raise LessonError(f"lesson file {path} does not exist")
        return load_file(path)
    files = lesson_files(lessons_dir)
    ids = []
    for p in files:
        found = load_file(p)
        if found.id == text:
            return found
        ids.append(found.id)
    raise LessonError(f"unknown lesson {text!r}; allowed: {', '.join(ids)} or a path to a .toml file")
