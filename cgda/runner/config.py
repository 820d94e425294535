"""Experiment configurations: TOML files read and checked against one schema, and saved back.

The schema below is the one source of every section, key, default, type, range and choice of an experiment;
a file is checked whole when it is read, before any work, and an error names the file, the section and key,
and what is valid: ``FILE: [section] key: problem (valid: ...)``.

To add a key, add a field to its section's class (:func:`integer`, :func:`number`, :func:`choice`, ...);
to add a section, add a class and a field of :class:`Experiment`; cross-field rules are ``model_validator``
methods that raise :func:`problem`. Names that a registry lists (tasks, stages, methods, strategies) are
looked up in :data:`CHOICES` when checked, so a plug-in's names are valid too.

``[perturb]`` and ``[world]`` are partly the task's: the runner's keys are fields of :class:`PerturbSection` and
:class:`WorldSection`, the task's are checked against its :attr:`cgda.tasks.Task.perturbation_schema` and
:attr:`~cgda.tasks.Task.world_schema` once ``[teach] task`` is known (:meth:`Experiment._task_sections`), with
the same one-line errors; ``[world.randomize]``'s ranges must name numbers of the task's world.

A run saves the configuration it used (after command-line overrides) beside its results, so that it can
be repeated exactly with ``cgda run OUT/config.toml``.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any

import tomllib
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic.fields import FieldInfo
from pydantic_core import PydanticCustomError

from cgda.datasets import resolve
from cgda.errors import InputError, SettingsError

# Camera images the renderers can allocate: PyBullet's tiny renderer and EGL both handle 4096 x 4096.
MAX_PIXELS = 4096
# The smallest camera image the perception finds the tasks' objects in: both shipped tasks were taught at
# 64 x 48; at 32 x 24 (and 16 x 16) the blocks cover too few pixels and teaching or the replay stops part way.
MIN_WIDTH, MIN_HEIGHT = 64, 48
# Seeds feed numpy's SeedSequence and cma; both take any integer below 2**32 the same way everywhere.
MAX_SEED = 2**32 - 1


def _tasks() -> Iterable[str]:
    from cgda.tasks import TASKS

    return TASKS


def _stages(kind: str) -> Callable[[], Iterable[str]]:
    def names() -> Iterable[str]:
        from cgda.stages import STAGES

        return STAGES[kind]

    return names


def _robots() -> Iterable[str]:
    # The robots some registered task can be performed by: cgda knows no robot itself, the tasks do.
    from cgda.tasks import TASKS

    return sorted({robot for name in TASKS for robot in TASKS.choose(name).robots})


def _generalizers() -> Iterable[str]:
    from cgda.generalization import GENERALIZERS

    return GENERALIZERS


def _strategies() -> Iterable[str]:
    from cgda.execution.strategies import STRATEGIES

    return STRATEGIES


# Every kind of name a config can hold, and the registry (cgda.registry) of its valid names, imported only
# when a name is checked.
CHOICES: dict[str, Callable[[], Iterable[str]]] = {
    "task": _tasks,
    **{kind: _stages(kind) for kind in ("normalization", "reduction", "dissimilarity", "mapping", "filter")},
    "method": _generalizers,
    "strategy": _strategies,
    "robot": _robots,
}


def problem(message: str) -> PydanticCustomError:
    """A value that cannot work, said in a sentence (the schema adds the file, section and key)."""
    return PydanticCustomError("cgda", message.replace("{", "{{").replace("}", "}}"))


# ------------------------------------------------------------------------------------------ field makers


def integer(default: int | None, minimum: int, maximum: int | None = None) -> Any:
    """An integer field from ``minimum`` (to ``maximum``); a None default makes it optional."""
    valid = f"an integer >= {minimum}" if maximum is None else f"an integer from {minimum} to {maximum}"
    return Field(default, ge=minimum, le=maximum, description=_optional(valid, default))


def number(default: float | None, *, above: float | None = None, at_least: float | None = None) -> Any:
    """A finite number field, > ``above`` or >= ``at_least``; a None default makes it optional."""
    valid = (
        "a finite number"
        + (f" > {above:g}" if above is not None else "")
        + (f" >= {at_least:g}" if at_least is not None else "")
    )
    return Field(default, gt=above, ge=at_least, description=_optional(valid, default))


def existing_path(default: str | None) -> Any:
    """A path to a file or folder that must exist, relative to the config file's folder, or shipped data as
    ``dataset:NAME/inside`` (:func:`cgda.datasets.resolve`); checked as absolute."""
    return Field(
        default,
        description=_optional("the path of an existing file or folder, or dataset:NAME/... (cgda datasets)", default),
        json_schema_extra={"path": True},
    )


def flag(default: bool) -> Any:
    return Field(default, description="true or false")


def choice(default: str, kind: str) -> Any:
    """A name from the registry ``CHOICES[kind]``."""
    return Field(default, json_schema_extra={"choices": kind})


def _extra(field: FieldInfo) -> dict:
    """What a field's maker noted in its schema (``choices``: a kind of :data:`CHOICES`; ``path``)."""
    extra = field.json_schema_extra
    return extra if isinstance(extra, dict) else {}


def _optional(valid: str, default: object) -> str:
    return valid + ("; leave the key out for none" if default is None else "")


_FOLDER_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def _signed_name(name: str) -> str:
    # [demonstrations] frames.axes: a recorded feature's name, "-" before it for the opposite sign.
    if not name.removeprefix("-") or name.startswith("--"):
        raise problem(f"{name!r} is no feature name (valid: a recorded feature's name, '-' before it to flip it)")
    return name


def _positive(value: float) -> float:
    if not value > 0:
        raise problem(f"{value!r} is not > 0 (valid: a finite number > 0)")
    return value


def _folder_name(name: str) -> str:
    # The run folder is runs/<name>-<strategy>-seed<S>: a separator or ".." would put it elsewhere.
    if not _FOLDER_NAME.fullmatch(name):
        raise problem(f"{name!r} cannot name a folder inside runs/")
    return name


# ---------------------------------------------------------------------------------------------- sections


class Section(BaseModel):
    """A table of the file: unknown keys are refused, types are strict (no "10" for 10, no true for 1)."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)

    @field_validator("*")
    @classmethod
    def _registered(cls, value: object, info: ValidationInfo) -> object:
        extra = _extra(cls.model_fields[str(info.field_name)])
        kind = extra.get("choices")
        if isinstance(kind, str) and value not in list(CHOICES[kind]()):
            raise problem(f"unknown {kind} {value!r}")
        if extra.get("path") and isinstance(value, str):
            path = resolve(value, Path((info.context or {}).get("folder", ".")))
            if not path.exists():
                raise problem(f"{value!r}: no such file or folder (from {path.parent})")
            return str(path.resolve())
        return value


class ExperimentSection(Section):
    name: Annotated[str, AfterValidator(_folder_name)] = Field(
        "experiment", description="letters, digits, '.', '_', '-', not starting with '.', '_' or '-'"
    )
    seed: int = integer(0, 0, MAX_SEED)
    # Modules imported before the rest is checked, for the stages they register (cgda.stages.register).
    plugins: list[str] = Field([], description="a list of module names")


class TeachSection(Section):
    task: str = choice("block-moving", "task")
    demos: int = integer(10, 1)
    incorrect: int = integer(2, 0)
    width: int = integer(640, MIN_WIDTH, MAX_PIXELS)
    height: int = integer(480, MIN_HEIGHT, MAX_PIXELS)
    robot: str = choice("talos", "robot")

    @model_validator(mode="after")
    def _incorrect_among_demos(self) -> TeachSection:
        if self.incorrect > self.demos:
            raise problem(f"incorrect: {self.incorrect} is more than demos = {self.demos} (valid: 0 to {self.demos})")
        return self


class SelectSection(Section):
    demonstration_selection: bool = flag(True)
    feature_selection: bool = flag(True)
    normalization: str = choice("none", "normalization")
    reduction: str = choice("columns", "reduction")
    dissimilarity: str = choice("dtw", "dissimilarity")
    mapping: str = choice("sum", "mapping")
    filter: str = choice("zscore", "filter")
    alpha: float = number(0.5, above=0)
    band: int | None = integer(None, 0)
    # For the physical normalization: a JSON {"feature": [lo, hi], ...}; without it, the task's own limits.
    limits: str | None = existing_path(None)

    @model_validator(mode="after")
    def _something_to_do(self) -> SelectSection:
        if not (self.demonstration_selection or self.feature_selection):
            raise problem(
                "demonstration_selection and feature_selection are both false: nothing to select "
                "(valid: at least one true)"
            )
        if self.feature_selection and self.mapping != "sum":
            raise problem(
                f"mapping: {self.mapping!r} applies to demonstration selection only, and "
                "feature_selection is true (valid: sum, or feature_selection = false)"
            )
        return self


class GeneralizeSection(Section):
    method: str = choice("lab", "method")
    n_intervals: int | None = integer(None, 2)
    # The lab's T for its paint task; the same default as cgda.generalization.generalize_lab's.
    interval_seconds: float = number(10.0, above=0)
    n_points: int | None = integer(None, 2)
    # xgnitive's cgda-generalization.py exactly (cgda.generalization.interval_means).
    lab_compatible: bool = flag(False)
    # The goal starts and ends at the demonstrations' mean first and last samples (cgda.generalization.generalize_lab).
    demonstrated_ends: bool = flag(False)

    @model_validator(mode="after")
    def _one_rule_for_the_ends(self) -> GeneralizeSection:
        if self.lab_compatible and self.demonstrated_ends:
            raise problem(
                "demonstrated_ends: true adds points that the lab's script does not make, and "
                "lab_compatible is true (valid: at most one of them true)"
            )
        return self


class FramesSection(Section):
    """``[demonstrations] frames``: a recording from another robot put into the executing task's frames
    (:mod:`cgda.runner.frames`): signed axes, features re-based at their first sample onto the task's start, an
    axis-angle re-based as a rotation."""

    axes: dict[str, Annotated[str, AfterValidator(_signed_name)]] = Field(
        {}, description='a table {feature = "recorded feature" or "-recorded feature"}'
    )
    rebase: list[str] = Field([], description="a list of recorded feature names")
    rebase_rotation: list[str] | None = Field(
        None, description="a list of 4 recorded feature names (axis x, y, z, angle [deg])"
    )


class DemonstrationsSection(Section):
    """Recorded demonstrations instead of teaching: ``from`` a folder (or .npz archive), relative to the config
    file, or a list of folders that hold the same demonstrations seen by different sensors, joined file by file
    (:func:`cgda.demonstrations.load_joined`; ``offsets``: how far each later folder's clock reads ahead of the
    first's [s], one each, else each file is aligned by its start); the columns as cgda select reads them;
    ``feature_names`` names the recorded columns as the executing task's features (the lab's files carry none)."""

    # "from" is a Python keyword: its field is declared through the class body's namespace (read it with
    # getattr(section, "from")).
    __annotations__["from"] = "str | list[str] | None"
    vars()["from"] = Field(
        None,
        description="the path of an existing file or folder, or dataset:NAME/... (cgda datasets), or a list of "
        "2 or more folders to join; leave the key out for none",
        json_schema_extra={"path": True},
    )
    offsets: list[float] | None = Field(None, min_length=1, description="a list of finite numbers [s]")
    time_column: int = integer(1, 0)
    first_feature_column: int = integer(2, 0)
    feature_names: list[str] | None = Field(None, min_length=1, description="a list of feature names")
    frames: FramesSection | None = None

    @field_validator("from")
    @classmethod
    def _folders_to_join(cls, value: object, info: ValidationInfo) -> object:
        """Each folder of a join resolved and checked as a single ``from`` is (:meth:`Section._registered`)."""
        if not isinstance(value, list):
            return value
        if len(value) < 2:
            raise problem(f"a list of {len(value)} folder(s): a join needs 2 or more (one folder: give its path)")
        resolved = []
        for folder in value:
            path = resolve(folder, Path((info.context or {}).get("folder", ".")))
            if not path.exists():
                raise problem(f"{folder!r}: no such file or folder (from {path.parent})")
            resolved.append(str(path.resolve()))
        return resolved

    @model_validator(mode="after")
    def _an_offset_per_joined_folder(self) -> DemonstrationsSection:
        joined = getattr(self, "from")
        if self.offsets is not None:
            later = len(joined) - 1 if isinstance(joined, list) else 0
            if later == 0:
                raise problem("offsets: an offset is for a join; from names one folder (valid: from = [A, B, ...])")
            if len(self.offsets) != later:
                raise problem(f"offsets: {len(self.offsets)} for {later} folder(s) after the first (valid: one each)")
        return self

    @model_validator(mode="after")
    def _frames_of_recorded_features(self) -> DemonstrationsSection:
        """A join is read when the file is (its folders' bad names, counts or times are input errors before any
        work), and ``frames`` must name features it holds."""
        source = getattr(self, "from")
        if self.frames is not None and source is None:
            raise problem("frames: for recorded demonstrations, and from names none (valid: from = FOLDER or [A, B])")
        if self.frames is None and not isinstance(source, list):
            return self
        from cgda.demonstrations import read_demonstrations
        from cgda.runner.frames import frames_problem

        recorded = read_demonstrations(
            source, offsets=self.offsets, time_column=self.time_column, first_feature_column=self.first_feature_column
        ).demonstrations.feature_names
        names = self.feature_names or recorded
        wrong = None if self.frames is None else frames_problem(self.frames.model_dump(), names)
        if wrong is not None:
            raise problem(wrong)
        return self


class ExecuteSection(Section):
    strategy: str = choice("fte", "strategy")
    n_waypoints: int = integer(5, 1)
    steps_per_segment: int = integer(10, 1)
    population: int = integer(16, 2)
    sigma0: float = number(0.3, above=0)
    max_evaluations: int = integer(1000, 1)
    target_fitness: float | None = number(None, at_least=0)
    # OET: a waypoint's search that has not improved for this many generations restarts from a point drawn over the box.
    restart_after: int | None = integer(None, 1)
    # IET, OET: evaluations kept for the last stage's (waypoint's) search; the others share the rest.
    final_evaluations: int | None = integer(None, 1)
    # IET: each stage looks this many stages ahead (1: the lab's IET); the last stage refines every waypoint
    # together with this step (None: the lab's, the last waypoint alone). cgda.execution.offline says why.
    lookahead: int = integer(1, 1)
    refine_sigma0: float | None = number(None, above=0)
    goal_points: int | None = integer(None, 2)
    robot: str = choice("talos", "robot")
    # Per feature, the difference [its unit] the search's fitness counts as one (1 for the others): features in N, m
    # and degrees weighed against each other (cgda.runner.steps.execute.Scaled, ScaledOnline for OET).
    feature_scales: dict[str, Annotated[float, AfterValidator(_positive)]] = Field(
        {}, description="a table {feature = a finite number > 0}"
    )

    @model_validator(mode="after")
    def _budget_for_every_stage(self) -> ExecuteSection:
        from cgda.execution import STRATEGIES
        from cgda.execution.problem import checked_budget

        stages = STRATEGIES[self.strategy].n_stages(self.n_waypoints)
        # The execution's own rule, asked at load. IET's reserved rollout is left out: with an equal share it
        # never binds (stages x a generation is more than one generation and one rollout).
        final = self.final_evaluations if stages > 1 else None
        try:
            checked_budget(self.max_evaluations, self.population, stages, final_evaluations=final)
        except SettingsError as error:
            raise problem(str(error)) from None
        return self


class TaskSection(Section):
    """A table whose keys are partly the task's own (its schema, :class:`cgda.tasks.TaskSettings`): the runner's
    keys are fields here, the task's are checked against its schema once the task is known
    (:meth:`Experiment._task_sections`) and kept in ``model_extra``."""

    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=False)

    def task_values(self) -> dict:
        """The task's keys (every one, its defaults filled in, once checked)."""
        return dict(self.model_extra or {})


class PerturbSection(TaskSection):
    """A world that changes under the robot while it executes (the executor is not told: it only senses); what
    changes, and how much, are the task's keys (:attr:`cgda.tasks.Task.perturbation_schema`)."""

    enabled: bool = flag(False)
    at: float = Field(0.4, ge=0.0, le=1.0, description="a number from 0 to 1: the fraction of the motion")


class WorldSection(TaskSection):
    """The task's world (:attr:`cgda.tasks.Task.world_schema`: masses, friction, geometry, with the task's
    defaults), and ``randomize``: ``{key: [lo, hi]}`` for any number of it, drawn per seed (:mod:`cgda.runner.world`)."""

    randomize: dict[str, Any] = Field({}, description="a table of world keys to [lo, hi] ranges")


class VerifySection(Section):
    width: int = integer(640, MIN_WIDTH, MAX_PIXELS)
    height: int = integer(480, MIN_HEIGHT, MAX_PIXELS)


class Experiment(BaseModel):
    """A whole experiment file: one field per section, each with all its defaults."""

    model_config = ConfigDict(extra="forbid", strict=True)

    experiment: ExperimentSection = Field(default_factory=ExperimentSection)
    teach: TeachSection = Field(default_factory=TeachSection)
    select: SelectSection = Field(default_factory=SelectSection)
    generalize: GeneralizeSection = Field(default_factory=GeneralizeSection)
    execute: ExecuteSection = Field(default_factory=ExecuteSection)
    verify: VerifySection = Field(default_factory=VerifySection)
    demonstrations: DemonstrationsSection = Field(default_factory=DemonstrationsSection)
    perturb: PerturbSection = Field(default_factory=PerturbSection)
    world: WorldSection = Field(default_factory=WorldSection)

    @model_validator(mode="after")
    def _task_sections(self) -> Experiment:
        """``[perturb]``'s and ``[world]``'s keys against the task's schemas (its defaults filled in)."""
        from cgda.tasks import get_task

        task = get_task(self.teach.task)
        perturb = self.perturb.model_dump(exclude=set(self.perturb.task_values()))
        perturb.update(_task_keys("perturb", PerturbSection, task.perturbation_schema, self.perturb.task_values()))
        world = _task_keys("world", WorldSection, task.world_schema, self.world.task_values())
        randomize = _randomize(task.world_schema, world, self.world.randomize)
        self.perturb = PerturbSection(**perturb)
        self.world = WorldSection(randomize=randomize, **world)
        return self

    @model_validator(mode="after")
    def _scales_of_task_features(self) -> Experiment:
        from cgda.tasks import get_task

        features = get_task(self.teach.task).feature_names
        unknown = [name for name in self.execute.feature_scales if name not in features]
        if unknown:
            raise problem(
                f"[execute] feature_scales: {unknown[0]!r} is not a feature of task {self.teach.task!r} "
                f"(valid: {', '.join(features)})"
            )
        return self

    @model_validator(mode="after")
    def _enough_demonstrations(self) -> Experiment:
        if self.select.demonstration_selection and self.teach.demos < 2:
            raise problem(
                f"[teach] demos: {self.teach.demos}, but demonstration selection compares at least 2 "
                "(valid: demos >= 2, or [select] demonstration_selection = false)"
            )
        return self


def _task_keys(section: str, runner: type[Section], schema: type[BaseModel] | None, values: Mapping) -> dict:
    """The task's keys of ``section`` checked against its ``schema`` (None: it has none), defaults filled in."""
    if schema is None:
        if values:
            valid = ", ".join(runner.model_fields)
            raise problem(f"[{section}] unknown key {next(iter(values))!r} (valid: {valid}; the task has no others)")
        return {}
    try:
        return schema.model_validate(dict(values)).model_dump()
    except ValidationError as error:
        first = error.errors(include_url=False)[0]
        dotted = ".".join(str(part) for part in first["loc"])
        raise problem(_message({**first, "loc": (section, dotted)}, models={section: (runner, schema)})) from None


def _randomize(schema: type[BaseModel] | None, world: Mapping, ranges: Mapping) -> dict:
    """``[world.randomize]`` as ``{dotted key: [lo, hi]}``: each key a number of the task's world, each range two
    finite numbers lo <= hi, both of which the world's schema accepts there."""
    from cgda.runner.world import flat_keys, number_keys, set_dotted

    numbers = number_keys(schema) if schema is not None else {}
    flat = flat_keys(ranges)
    for dotted, pair in flat.items():
        where = f"[world.randomize] {dotted}"
        if dotted not in numbers:
            raise problem(f"{where}: not a number of the task's world (valid: {', '.join(numbers) or 'none'})")
        if not (
            isinstance(pair, list)
            and len(pair) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pair)
            and pair[0] <= pair[1]
        ):
            raise problem(f"{where}: {pair!r} is not a range (valid: [lo, hi], two finite numbers, lo <= hi)")
        for value in pair:
            probe = copy.deepcopy(dict(world))
            set_dotted(probe, dotted, float(value))
            assert schema is not None
            try:
                schema.model_validate(probe)
            except ValidationError:
                valid = numbers[dotted].description or "the task's range"
                raise problem(f"{where}: {value!r} is out of the world's range (valid: {valid})") from None
    return {dotted: [float(v) for v in pair] for dotted, pair in sorted(flat.items())}


# Every section and key an experiment understands, with its default (None: optional, no value).
# Read from the schema without checking it, so that importing this module imports no registry.
SECTIONS: dict[str, type[Section]] = {
    "experiment": ExperimentSection,
    "teach": TeachSection,
    "select": SelectSection,
    "generalize": GeneralizeSection,
    "execute": ExecuteSection,
    "verify": VerifySection,
    "demonstrations": DemonstrationsSection,
    "perturb": PerturbSection,
    "world": WorldSection,
}
DEFAULTS: dict[str, dict] = {
    section: {key: field.default for key, field in model.model_fields.items()} for section, model in SECTIONS.items()
}


def defaults(section: str) -> dict:
    """The default of every key of a section (a copy)."""
    return copy.deepcopy(DEFAULTS[section])


# ---------------------------------------------------------------------------------------------- errors


def _field(model: type[BaseModel], dotted: str) -> FieldInfo | None:
    """The field of ``model`` a dotted key names (in its tables too), or None."""
    *parents, last = dotted.split(".")
    for part in parents:
        annotation = model.model_fields[part].annotation if part in model.model_fields else None
        if not (isinstance(annotation, type) and issubclass(annotation, BaseModel)):
            return None
        model = annotation
    return model.model_fields.get(last)


def _keys(models: tuple[type[BaseModel], ...], dotted: str) -> list[str]:
    """The keys valid beside ``dotted`` (at its level of the tables) in any of ``models``."""
    prefix = dotted.rpartition(".")[0]
    found: list[str] = []
    for model in models:
        for part in prefix.split(".") if prefix else []:
            annotation = model.model_fields[part].annotation if part in model.model_fields else None
            model = annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else BaseModel
        found += [f"{prefix}.{key}" if prefix else key for key in model.model_fields]
    return found


def _valid(section: str, key: str, models: Mapping[str, tuple] | None = None) -> str:
    candidates = (models or {}).get(section) or ((SECTIONS[section],) if section in SECTIONS else ())
    field = next((f for f in (_field(model, key) for model in candidates) if f is not None), None)
    if field is None:
        return ""
    extra = _extra(field)
    if "choices" in extra:
        return ", ".join(sorted(CHOICES[extra["choices"]]()))
    return field.description or ""


_SAID = {
    "int_type": "not an integer",
    "float_type": "not a number",
    "bool_type": "not true or false",
    "string_type": "not a string",
    "finite_number": "not a finite number",
    "model_type": "not a table",
    "dict_type": "not a table",
    "greater_than_equal": "too small",
    "greater_than": "too small",
    "less_than_equal": "too large",
}


def _message(error: Mapping, options: bool = False, models: Mapping[str, tuple] | None = None) -> str:
    """One pydantic error as ``[section] key: problem (valid: ...)`` (or ``--key: ...`` for ``options``);
    ``models`` gives, per section, the models its keys come from (by default :data:`SECTIONS`')."""
    location = [str(part) for part in error["loc"]]
    kind, value = error["type"], error.get("input")
    if not location:  # a rule across sections: the message names them
        return error["msg"]
    section = location[0]
    if len(location) == 1:
        if kind == "extra_forbidden":
            # A name that cannot be shown as it is (a line break in it) is quoted, so the error stays one line.
            shown = section if section.isprintable() else repr(section)
            return f"unknown section [{shown}] (valid: {', '.join(DEFAULTS)})"
        if kind == "cgda":
            return f"[{section}] {error['msg']}"
        return f"[{section}]: {_SAID.get(kind, error['msg'])} (valid: a table of keys)"
    key = location[1]
    if kind == "extra_forbidden":
        known = _keys((models or {}).get(section) or (SECTIONS[section],), key)
        return f"[{section}] unknown key {key!r} (valid: {', '.join(known)})"
    problem = error["msg"] if kind == "cgda" else f"{value!r} is {_SAID.get(kind, error['msg'])}"
    valid = _valid(section, key, models)
    where = "--" + key.replace("_", "-") if options else f"[{section}] {key}"
    return f"{where}: {problem}" + (f" (valid: {valid})" if valid else "")


def check(
    config: Mapping[str, Mapping], source: object, folder: str | Path = ".", given: Iterable[tuple[str, str]] = ()
) -> dict:
    """The configuration with every default filled in, or an InputError naming ``source`` and the key.

    ``folder`` is where relative paths start (the config file's folder); ``given`` are the (section, key)
    pairs that came from the command line, so that an error about one of them says so.

    Raises
    ------
    InputError
        For an unknown section or key, a value of the wrong type or out of its range, an unknown name,
        or values that cannot work together.
    """
    try:
        return Experiment.model_validate(config, context={"folder": folder}).model_dump()
    except ValidationError as error:
        first = error.errors(include_url=False)[0]
        from_options = tuple(str(part) for part in first["loc"][:2]) in set(given)
        raise InputError(source, _message(first) + ("; given on the command line" if from_options else "")) from None


def check_options(section: str, values: Mapping[str, object]) -> dict:
    """A command's options checked as the keys of one section are, with that section's defaults filled in.

    Raises
    ------
    SettingsError
        Naming the option (``--key``) and what is valid.
    """
    given = {key: value for key, value in values.items() if value is not None}
    try:
        return SECTIONS[section].model_validate(given).model_dump()
    except ValidationError as error:
        first = error.errors(include_url=False)[0]
        raise SettingsError(_message({**first, "loc": (section, *first["loc"])}, options=True)) from None


def load_config(path: str | Path, overrides: Mapping[str, Mapping[str, object]] | None = None) -> dict:
    """Read and check an experiment TOML file; missing keys take their defaults.

    ``overrides`` (``{section: {key: value}}``, None values ignored) replace the file's values before the
    check, so that a bad command-line value is refused as the file's would be.

    Raises
    ------
    InputError
        For a missing or unparsable file, or any problem :func:`check` finds.
    """
    path = Path(path)
    loaded = read_toml(path)
    _load_plugins(path, loaded)
    given = [
        (section, key, value)
        for section, values in (overrides or {}).items()
        for key, value in values.items()
        if value is not None
    ]
    for section, key, value in given:
        if isinstance(loaded.get(section, {}), dict):
            loaded.setdefault(section, {})[key] = value
    return check(loaded, path, path.parent, [(section, key) for section, key, _ in given])


def read_toml(path: Path) -> dict:
    """A TOML file's tables, or an InputError naming the file."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except OSError as error:
        raise InputError(path, error.strerror or str(error)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError(path, f"not valid TOML ({error})") from None


def _load_plugins(path: Path, loaded: Mapping) -> None:
    """Import the modules ``[experiment] plugins`` names (found beside the file too): their stages' names
    are then valid in the rest of it."""
    section = loaded.get("experiment")
    plugins = section.get("plugins") if isinstance(section, Mapping) else None
    if isinstance(plugins, list) and all(isinstance(name, str) for name in plugins):
        from cgda.errors import CGDAError
        from cgda.plugins import load_plugins

        try:
            load_plugins(plugins, [path.parent])
        except CGDAError as error:
            raise InputError(path, f"[experiment] plugins: {error}") from None


def override(config: dict, section: str, key: str, value: object) -> dict:
    """A copy of ``config`` with one value replaced (command-line options win over the file)."""
    if value is None:
        return config
    changed = copy.deepcopy(config)
    changed[section][key] = value
    return changed


def toml_value(value: object) -> str:
    """A checked value (bool, str, number, a list or a table of them) as TOML."""
    if isinstance(value, Mapping):
        items = [f"{_toml_key(str(key))} = {toml_value(item)}" for key, item in value.items() if item is not None]
        return "{" + ", ".join(items) + "}"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(map(toml_value, value)) + "]"
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{value!r} has no place in a checked configuration")
    return repr(value)


def _toml_key(key: str) -> str:
    """A key as TOML: bare where it may be, quoted otherwise (a sweep's grid keys, ``"select.alpha"``)."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else toml_value(key)


def config_text(config: Mapping[str, Mapping]) -> str:
    """The configuration as TOML; keys without a value (None) are left out, so they keep their defaults."""
    parts = []
    for section, values in config.items():
        lines = [f"{_toml_key(key)} = {toml_value(value)}" for key, value in values.items() if value is not None]
        parts.append(f"[{section}]\n" + "".join(line + "\n" for line in lines))
    return "\n".join(parts)
