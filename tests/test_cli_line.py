from pathlib import Path

from cell.cli import build_parser
from cell.cli.line import options


def test_every_flag_reaches_the_shift():
    """Regression: --robot-speed was parsed and then dropped on the way to the shift."""
    args = build_parser().parse_args(
        [
            "line",
            "--parts",
            "7",
            "--seed",
            "3",
            "--out",
            "x",
            "--good-fraction",
            "0.25",
            "--teach",
            "4",
            "--quality",
            "fine",
            "--engine",
            "numpy",
            "--robot-host",
            "127.0.0.9",
            "--robot-speed",
            "3",
            "--no-images",
            "--teach-span",
            "2.5",
        ]
    )
    o = options(args)
    assert o.teach_span == 2.5
    assert (o.parts, o.seed, o.out, o.good_fraction, o.teach) == (7, 3, Path("x"), 0.25, 4)
    assert (o.quality, o.engine, o.robot_host, o.robot_speed, o.save_images) == (
        "fine",
        "numpy",
        "127.0.0.9",
        3.0,
        False,
    )


def test_the_shift_runs_the_configs_cell_with_only_the_flags_given():
    from cell.compose.shift import line_config

    args = build_parser().parse_args(["line", "--out", "x", "--quality", "standard"])
    cfg = line_config(options(args))
    camera = cfg.devices["camera"].options
    assert camera["quality"] == "standard" and camera["engine"] == "gl"  # engine: the config's
    assert camera["jitter_mm"] == 0.05
    assert cfg.devices["robot"].twin.args == ("--speed", "8")  # the config's robot speed
    assert cfg.data_dir == Path("x") and len(cfg.recipes) == 1

    fast = line_config(options(build_parser().parse_args(["line", "--robot-speed", "4"])))
    assert fast.devices["robot"].twin.args[-2:] == ("--speed", "4.0")
    elsewhere = build_parser().parse_args(["line", "--out", "x", "--data", "d"])
    assert options(elsewhere).out == Path("d")
