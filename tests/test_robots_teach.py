"""Scripted teachers and the teach entry point: argument checks, the motions' invariants, and (slow) a whole
taught set perceived through the head camera against the simulator's ground truth, then selected by DMF."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cgda.demonstrations import load_demonstrations
from cgda.errors import CGDAError
from cgda.runner.cache import write_files
from cgda.runner.config import TeachSection
from cgda.runner.engines import LocalEngine
from cgda.runner.pipeline import run_parts
from cgda.runner.steps.teach import teach_parts
from cgda.selection import dmf
from robots.tasks.block_moving.features import BLOCK_FEATURES
from robots.tasks.block_moving.scene import BlockScene
from robots.tasks.block_moving.teacher import BlockTeacher
from robots.tasks.paint.prediction import painted_percentage
from robots.tasks.paint.scene import PaintScene
from robots.tasks.paint.teacher import PaintTeacher
from robots.teach import teach
from robots.teachers import minimum_jerk


@pytest.mark.parametrize(
    "arguments, message",
    [
        (dict(task="ironing"), "valid: block-moving, iron, paint"),
        (dict(task="paint", demos=0), "--demos"),
        (dict(task="paint", demos=3, incorrect=4), "--incorrect"),
        (dict(task="paint", demos=3, incorrect=-1), "--incorrect"),
    ],
)
def test_invalid_arguments_are_settings_errors(tmp_path, arguments, message):
    with pytest.raises(CGDAError, match=message):
        teach(out=tmp_path, **arguments)
    assert not any(tmp_path.iterdir())


def test_minimum_jerk_starts_and_ends_at_rest():
    s = np.linspace(0.0, 1.0, 101)
    blend = minimum_jerk(s)
    assert blend[0] == 0.0 and blend[-1] == 1.0 and np.all(np.diff(blend) >= 0.0)
    speed = np.gradient(blend, s)
    assert abs(speed[0]) < 1e-3 and abs(speed[-1]) < 1e-3 and np.argmax(speed) == 50


def test_correct_block_demonstrations_put_green_on_the_unmoved_red():
    scene = BlockScene()
    teacher = BlockTeacher(scene)
    rng = np.random.default_rng(0)
    for side in teacher.sides(rng, 8):
        motion = teacher.demonstrate(rng, side=side)
        red, green = motion.paths["red"], motion.paths["green"]
        assert 3.0 <= motion.duration <= 6.0
        assert np.ptp(red, axis=0).max() == 0.0
        assert np.linalg.norm(red[0] - scene.red_start) < 0.01
        on_top = green[-1] - red[-1]
        assert abs(on_top[2] - scene.block_size) < 1e-9 and np.linalg.norm(on_top[:2]) < 0.01
        assert 0.08 < np.linalg.norm(green[0, :2] - red[0, :2]) < 0.15


def test_incorrect_block_demonstrations_move_the_red_clearly():
    scene = BlockScene()
    teacher = BlockTeacher(scene)
    rng = np.random.default_rng(1)
    for _ in range(5):
        motion = teacher.demonstrate(rng, incorrect=True)
        red, green = motion.paths["red"], motion.paths["green"]
        assert np.linalg.norm(red[-1] - red[0]) >= 0.1 - 3 * teacher.tremor
        assert np.linalg.norm(green[-1, :2] - red[-1, :2]) > 0.1 - 3 * teacher.tremor


def test_paint_demonstrations_visit_every_square_unless_incorrect():
    scene = PaintScene()
    teacher = PaintTeacher(scene)
    rng = np.random.default_rng(2)
    correct = teacher.demonstrate(rng)
    assert painted_percentage(correct.paths["brush"], scene.wall.centres, scene.wall.radius)[-1] == 100.0
    wrong = teacher.demonstrate(rng, incorrect=True)
    assert painted_percentage(wrong.paths["brush"], scene.wall.centres, scene.wall.radius)[-1] < 100.0


@pytest.fixture(scope="module")
def taught_blocks(tmp_path_factory):
    """The paper's set: 10 demonstrations, 2 incorrect, seed 0, at 640 x 480, recorded on two workers as
    ``cgda run`` records them: the files :func:`teach` writes in one process (tests/test_parallel_teaching.py),
    sooner (129 s against 167 s here)."""
    out = tmp_path_factory.mktemp("blocks")
    settings = {"demos": 10, "incorrect": 2, "width": 640, "height": 480, "robot": "talos"}
    with LocalEngine(2) as engine:
        files = run_parts(teach_parts("block-moving", 0, TeachSection(task="block-moving", **settings)), engine).files
    write_files(out, files)
    return out


@pytest.mark.slow
def test_taught_block_files_follow_the_lab_layout(taught_blocks):
    metadata = json.loads((taught_blocks / "demonstrations.json").read_text())
    assert metadata["features"] == list(BLOCK_FEATURES) and metadata["rate_hz"] == 25.0
    assert sum(d["incorrect"] for d in metadata["demonstrations"]) == 2
    demonstrations = load_demonstrations(taught_blocks)
    assert demonstrations.names == tuple(f"demo-{k:02d}" for k in range(1, 11))
    for demonstration, described in zip(demonstrations, metadata["demonstrations"]):
        assert demonstration.duration == pytest.approx(described["duration_s"], abs=1e-3)
        np.testing.assert_allclose(np.diff(demonstration.times), 0.04)
    assert teach(
        "block-moving",
        demos=2,
        incorrect=0,
        seed=3,
        out=taught_blocks.parent / "again",
        progress=False,
        width=64,
        height=48,
    ).is_dir()


@pytest.mark.slow
def test_perceived_blocks_match_the_ground_truth(taught_blocks):
    errors = []
    for demonstration in load_demonstrations(taught_blocks):
        truth = np.loadtxt(taught_blocks / "truth" / f"{demonstration.name}.csv", delimiter=",", skiprows=1)
        np.testing.assert_allclose(truth[:, 0], demonstration.times)
        for perceived, true in (
            (demonstration.values[:, 0:3], truth[:, 1:4]),
            (demonstration.values[:, 3:6], truth[:, 4:7]),
        ):
            errors.append(np.linalg.norm(perceived - true, axis=1))
    errors = np.concatenate(errors)
    assert np.median(errors) < 0.005
    assert errors.max() < 0.015


@pytest.mark.slow
@pytest.mark.parametrize("reduction", ["rows", "none"])
def test_dmf_keeps_the_correct_demonstrations_and_the_relevant_features(taught_blocks, reduction):
    metadata = json.loads((taught_blocks / "demonstrations.json").read_text())
    correct = tuple(d["name"] for d in metadata["demonstrations"] if not d["incorrect"])
    result = dmf(load_demonstrations(taught_blocks), normalization="none", reduction=reduction, alpha=0.5)
    assert result.demonstrations.kept == correct
    assert set(result.features.discarded) == {"x2", "y2", "x1-x2", "y1-y2"}


@pytest.mark.slow
def test_summing_columns_masks_one_incorrect_demonstration_on_seed_0(taught_blocks):
    """The paper's 'columns' reduction, on this seed: the known miss, pinned so that a change shows.

    Summing the 13 features per step cancels most of x2 + y2 + z2, and the larger outlier (demo-08, z about 3)
    inflates the spread so that demo-10 stays under alpha; it never discards a correct demonstration.
    """
    metadata = json.loads((taught_blocks / "demonstrations.json").read_text())
    incorrect = {d["name"] for d in metadata["demonstrations"] if d["incorrect"]}
    result = dmf(load_demonstrations(taught_blocks), normalization="none", reduction="columns", alpha=0.5)
    assert result.demonstrations.discarded == ("demo-08",) and incorrect == {"demo-08", "demo-10"}


@pytest.mark.slow
def test_perceived_paint_matches_the_ground_truth(tmp_path):
    out = teach("paint", demos=2, incorrect=1, seed=0, out=tmp_path, progress=False, width=320, height=240)
    for demonstration in load_demonstrations(out):
        truth = np.loadtxt(out / "truth" / f"{demonstration.name}.csv", delimiter=",", skiprows=1)
        agree = np.isclose(demonstration.values[:, 0], truth[:, 4])
        assert agree.mean() > 0.99
