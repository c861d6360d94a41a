"""`fleetcal render`: a PNG still and a GIF of the episode; bad options exit 2."""

from __future__ import annotations

import imageio.v3 as iio
import pytest

from fleetcal.cli.main import main


def _scenario(tmp_path):
    p = tmp_path / "two.yaml"
    p.write_text(
        "name: two\nseed: 1\nepisodes: 1\niterations: 3\n"
        "cell:\n  robots:\n    - {id: a, model: ur5}\n"
        "    - {id: b, model: irb120, base: {position_m: [1.2, 0, 0]}}\n"
        "poses: {program: grid, count: 8, per_iteration: 4}\nvalidation: {count: 3}\n"
    )
    return p


def test_still_and_gif(tmp_path, capsys):
    out, gif = tmp_path / "pics" / "cell.png", tmp_path / "ep.gif"
    rc = main(
        [
            "render",
            str(_scenario(tmp_path)),
            "--out",
            str(out),
            "--iteration",
            "2",
            "--width",
            "200",
            "--height",
            "120",
            "--gif",
            str(gif),
            "--gif-width",
            "100",
        ]
    )
    assert rc == 0
    assert iio.imread(out).shape == (120, 200, 3)
    frames = iio.imread(gif, index=None)
    # iterations 0..3; Pillow merges identical consecutive frames (the last two may be)
    assert frames.shape[0] >= 3 and frames.shape[1:3] == (60, 100)
    printed = capsys.readouterr().out
    said = f"({frames.shape[0]} frames" + ("" if frames.shape[0] == 4 else " for 4 iterations")
    assert "iteration 2" in printed and said in printed, printed  # what the file holds


@pytest.mark.parametrize(
    "args, field",
    [
        (["--iteration", "99"], "--iteration"),
        (["--out", "x.jpg"], "--out"),
        (["--width", "3"], "--width"),
        (["--fps", "2"], "--fps"),
        (["--gif-width", "200"], "--gif-width"),
        (["--episode", "4294967296"], "--episode"),  # past the env's seeds
    ],
)
def test_bad_options_exit_2(tmp_path, capsys, args, field):
    assert main(["render", str(_scenario(tmp_path)), *args]) == 2
    assert field in capsys.readouterr().err
