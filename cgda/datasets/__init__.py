"""What ships with cgda: the lab's real recordings and saved outputs, and the default experiments.

They are package data, so an installed wheel has them as a clone does. :func:`path` finds a dataset or a file
or folder inside it (``path("icra2018/paint/jr3")``); an experiment names one as
``dataset:icra2018/paint/paintSquaresOnScreen`` wherever it takes a path (:func:`resolve`), the same name from a
clone and from a wheel. Where the data come from and their licence: NOTICE.md beside them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cgda.errors import InputError, SettingsError

HERE = Path(__file__).resolve().parent
# The repository's experiments/ folder; a wheel carries it as package data (cgda/experiments is a link to it).
EXPERIMENTS = HERE.parent / "experiments"
SCHEME = "dataset:"
XGNITIVE = "https://github.com/roboticslab-uc3m/xgnitive"


@dataclass(frozen=True)
class Dataset:
    """One shipped dataset: a folder of this package, with where it comes from and under which licence."""

    name: str
    description: str
    source: str
    licence: str

    @property
    def folder(self) -> Path:
        return HERE / self.name

    def files(self) -> list[Path]:
        """Every file of the dataset, its README included, in name order."""
        return sorted(file for file in self.folder.rglob("*") if file.is_file())

    def size(self) -> int:
        """Bytes of all its files."""
        return sum(file.stat().st_size for file in self.files())


DATASETS = {
    dataset.name: dataset
    for dataset in (
        Dataset(
            "icra2018",
            "the lab's teaching recordings of TEO (iron, paint: 4 demonstrations each) and its saved DMF outputs",
            f"{XGNITIVE}, programs/demonstration-feature-selection/datasets/raw/icra2018",
            "LGPL-2.1",
        ),
        Dataset(
            "xgnitive-generalization",
            "the lab's saved generalization outputs (interval centres) from the icra2018 recordings",
            f"{XGNITIVE}, programs/generalization/src/results (printed by its cgda-generalization.py)",
            "LGPL-2.1",
        ),
    )
}


# The features of the lab's headerless recordings (icra2018/<action>/<sensor>, the README beside them): the lab's
# files carry no names, and its programs call them so (xgnitive's CgdaIronFitnessFunction: X, Y, Z and Fz). The
# JR3 gives forces [N] and torques [N m] in its own frame; the arm's Cartesian state is the hand's position [m]
# and its orientation as a unit axis and an angle [deg] (KDL's axis-angle, as YARP's cartesian "stat" sends it).
# The names are those of the simulated humanoid's wrist sensor and hand pose (issue 20's iron task), so that the
# lab's recordings are that task's features without renaming.
SENSOR_FEATURES = {
    "jr3": ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"),
    "teo/rightArm": ("X", "Y", "Z", "axis_x", "axis_y", "axis_z", "angle"),
    "teo/leftArm": ("X", "Y", "Z", "axis_x", "axis_y", "axis_z", "angle"),
    "paintSquaresOnScreen": ("painted",),
}


def sensor_features(folder: Path) -> tuple[str, ...] | None:
    """The feature names of a shipped sensor folder (``icra2018/iron/jr3``: Fx .. Tz), or None for any other
    folder (a user's own names its features in demonstrations.json or a header)."""
    try:
        inside = Path(folder).resolve().relative_to(HERE / "icra2018")
    except ValueError:
        return None
    return SENSOR_FEATURES.get("/".join(inside.parts[1:]))


def path(name: str) -> Path:
    """The shipped dataset ``name``, or a file or folder inside it (``"icra2018/paint/jr3"``).

    Raises
    ------
    SettingsError
        For an unknown dataset or a name that is not in it.
    """
    dataset, _, inside = name.partition("/")
    if dataset not in DATASETS:
        raise SettingsError(f"unknown dataset {dataset!r} (valid: {', '.join(DATASETS)})")
    found = _inside(name)
    if not found.exists():
        raise SettingsError(f"{name!r}: no such file or folder in the dataset {dataset} ({DATASETS[dataset].folder})")
    return found


def resolve(value: str, folder: Path) -> Path:
    """Where a configuration's path points: ``dataset:NAME[/inside]`` in the shipped data, else ``value`` relative
    to ``folder`` (the configuration's own). Whether it exists is the caller's check, which names the key."""
    if value.startswith(SCHEME):
        return _inside(value.removeprefix(SCHEME))
    return folder / Path(value).expanduser()


def _inside(name: str) -> Path:
    return HERE.joinpath(*name.split("/"))


def experiment_names() -> list[str]:
    """The experiments (and sweeps) that ship, by the name ``cgda run NAME`` (``cgda sweep NAME``) takes: the
    file's name without .toml."""
    return sorted(file.stem for file in EXPERIMENTS.glob("*.toml"))


def experiment_file(given: Path) -> Path:
    """The experiment (or sweep) file a command reads: ``given`` where it exists, else the shipped one that a bare
    name (``block_moving``) names.

    Raises
    ------
    InputError
        Where ``given`` is neither, naming the shipped ones.
    """
    if given.exists():
        return given
    shipped = experiment_names()
    if given.suffix == "" and given.parent == Path(".") and given.name in shipped:
        return EXPERIMENTS / f"{given.name}.toml"
    if given.stem in shipped:
        raise InputError(given, f"no such file; {given.stem!r} names the one that ships with cgda")
    raise InputError(given, f"no such file, nor the name of one that ships with cgda ({', '.join(shipped)})")


def listing() -> str:
    """What ``cgda datasets`` prints: each dataset's name, files, size, source and licence, then the experiments."""
    lines = []
    for dataset in DATASETS.values():
        lines += [
            f"{dataset.name}: {dataset.description}",
            f"  {len(dataset.files())} files, {dataset.size() / 1e3:.0f} kB, in {dataset.folder}",
            f"  source: {dataset.source}",
            f"  licence: {dataset.licence} (see {HERE / 'NOTICE.md'})",
        ]
    lines.append(f"experiments (cgda run NAME; a sweep: cgda sweep NAME): {', '.join(experiment_names())}")
    return "\n".join(lines) + "\n"
