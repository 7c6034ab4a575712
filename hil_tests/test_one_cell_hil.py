"""The one cell, as a plant would run it: ``cell teach`` then ``cell run --start`` inspect parts
through all four devices (PLC, screen and robot twins as their own processes on the real wire,
the camera twin rendering from the robot's actual pose under the screen's actual framebuffer),
verdicts go to the PLC and results to the store in the data folder; a golden set taught on
another camera is refused as stale; and ``cell run --check`` commissions twins started by hand
as if they were hardware, naming the device that does not answer."""

from __future__ import annotations

import asyncio
import json
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from twins import TwinProcess, twin_factory_fixture  # noqa: F401  (the fixture)

from cell.protocols.jsonlines import request
from cell.results.store import ResultStore

ROOT = Path(__file__).resolve().parents[1]
CELL = [sys.executable, "-m", "cell"]

pytestmark = pytest.mark.slow


def small_recipe(tmp_path: Path) -> Path:
    """The demo recipe's first pose under both pattern phases (two exposures, one move)."""
    data = yaml.safe_load((ROOT / "recipes" / "emblem-demo.yaml").read_text())
    data["captures"] = data["captures"][:2]
    (tmp_path / "parts").mkdir(exist_ok=True)  # the mesh beside the recipe, as a recipe names it
    shutil.copy(ROOT / "recipes" / "parts" / "emblem.ply", tmp_path / "parts" / "emblem.ply")
    path = tmp_path / "emblem-small.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def sim_config(tmp_path: Path, robot_host: str, parts: int, **camera: object) -> Path:
    """The built-in sim cell with a small recipe, an ideal camera twin and an exact fixture
    (so two taught parts make bands that judge a good part OK), feeding ``parts`` parts."""
    data = yaml.safe_load((ROOT / "cell" / "data" / "sim-cell.yaml").read_text())
    recipe = small_recipe(tmp_path)
    rid = yaml.safe_load(recipe.read_text())["id"]
    data["recipes"] = [str(recipe)]
    data["data_dir"] = str(tmp_path / "data")
    data["devices"]["plc"]["twin"]["args"] = [
        "--recipe-id",
        str(rid),
        "--index-s",
        "0.5",
        "--parts",
        str(parts),
    ]
    data["devices"]["robot"]["host"] = robot_host
    data["devices"]["robot"]["twin"]["args"] = ["--speed", "8"]
    data["devices"]["camera"].update({"ideal": True, "jitter_mm": 0.0, "jitter_deg": 0.0})
    data["devices"]["camera"].update(camera)
    path = tmp_path / f"cell-{len(list(tmp_path.glob('cell-*.yaml')))}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def cell_cmd(*args: str, timeout_s: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*CELL, *args], capture_output=True, text=True, timeout=timeout_s, cwd=ROOT, check=False
    )


def ctl_status(address: str) -> dict:
    out = cell_cmd("ctl", "status", "--address", address, timeout_s=30)
    return json.loads(out.stdout)["status"]


def run_until(config: Path, parts: int, timeout_s: float = 240.0) -> tuple[dict, dict, str]:
    """``cell run --start`` until the cell has processed ``parts``; (first line, status, stderr)."""
    proc = subprocess.Popen(
        [*CELL, "run", "--config", str(config), "--start", "--operator-port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        assert proc.stdout is not None
        first = json.loads(proc.stdout.readline())
        status: dict = {}
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            status = ctl_status(first["operator"])
            if status["counters"]["inspected"] >= parts:
                break
            time.sleep(1.0)
        plc_log = asyncio.run(request(first["twins"]["plc"]["control"], "log"))
        first["plc_log"] = plc_log["parts"]
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
    assert proc.returncode == 0, err[-3000:]
    return first, status, err


def test_teach_then_run_inspects_through_all_four_devices(tmp_path):
    config = sim_config(tmp_path, "127.0.0.71", parts=2)
    taught = cell_cmd("teach", "--config", str(config), "--parts", "2")
    assert taught.returncode == 0, taught.stderr[-3000:]
    golden = json.loads(taught.stdout.strip().splitlines()[-1])
    assert golden["context"]["camera.kind"] == "sim"
    assert Path(golden["directory"]).is_relative_to(tmp_path / "data")

    first, status, _ = run_until(config, parts=2)
    assert first["inspects"] is True
    assert sorted(first["simulated"]) == ["camera", "plc", "robot", "screen"]
    assert status["counters"]["inspected"] >= 2
    store = ResultStore(tmp_path / "data" / "store")
    store.open_for_reading()
    try:
        parts = [p for p in store.parts() if p.verdict is not None]
        assert len(parts) >= 2
        for p in parts[:2]:
            assert p.verdict == "OK", p.reason  # a good part, judged against its golden data
            assert len(store.captures_of(p.id)) == 2
    finally:
        store.close()
    binned = {e["serial"]: e["bin"] for e in first["plc_log"] if e.get("bin")}
    assert len(binned) >= 2 and set(binned.values()) == {"ok"}


def test_golden_data_of_another_camera_is_refused_as_stale(tmp_path):
    config = sim_config(tmp_path, "127.0.0.72", parts=1)
    assert cell_cmd("teach", "--config", str(config), "--parts", "2").returncode == 0
    other = sim_config(tmp_path, "127.0.0.72", parts=1, quality="standard")
    _, status, err = run_until(other, parts=1)
    assert "stale" in err and "cell teach" in err
    last = status["last_result"]
    assert last["verdict"] == "INCOMPLETE" and "stale" in last["reason"]


def write_real_config(
    tmp_path: Path, plc: TwinProcess, screen: TwinProcess, robot_host: str, camera: TwinProcess
) -> Path:
    host, port = plc.host_port()
    data = yaml.safe_load((ROOT / "cell" / "data" / "real-cell.example.yaml").read_text())
    data["recipes"] = [str(small_recipe(tmp_path))]
    data["data_dir"] = str(tmp_path / "data")
    data["devices"]["plc"].update({"host": host, "port": port})
    data["devices"]["screen"]["url"] = str(screen.info["url"])
    data["devices"]["robot"]["host"] = robot_host
    data["devices"]["camera"].update(
        {"url": str(camera.info["url"]), "settings_url": str(camera.info["settings"])}
    )
    path = tmp_path / "real.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_check_commissions_twins_started_by_hand(
    tmp_path, twin_factory: Callable[..., TwinProcess]
):
    plc = twin_factory("plc", "--port", "0")
    screen = twin_factory("screen", "--port", "0", "--no-pty")
    robot = twin_factory("robot", "--host", "127.0.0.73", timeout_s=60.0)
    camera = twin_factory("camera", "--port", "0", "--width", "64", "--height", "48")
    config = write_real_config(tmp_path, plc, screen, "127.0.0.73", camera)

    ok = cell_cmd("run", "--config", str(config), "--check", timeout_s=120)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    lines = [ln for ln in ok.stdout.splitlines() if ln.startswith(("OK", "FAIL"))]
    assert [ln.split()[1] for ln in lines] == ["plc", "screen", "robot", "camera"]
    assert all(ln.startswith("OK") for ln in lines), ok.stdout
    assert "heartbeat" in lines[0] and "safety ok" in lines[2] and "64 x 48" in lines[3]

    robot.stop()
    bad = cell_cmd("run", "--config", str(config), "--check", timeout_s=180)
    assert bad.returncode == 2
    failed = [ln for ln in bad.stdout.splitlines() if ln.startswith("FAIL")]
    assert [ln.split()[1] for ln in failed] == ["robot"], bad.stdout
    assert "robot" in bad.stderr
