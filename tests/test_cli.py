"""The command line: happy paths, the JSON document and every bad input (exit status 2)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from rangeloc import Rig, load_workspace, locate
from rangeloc.cli import main


def run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture()
def square(maps_dir):
    return maps_dir / "paper" / "square1.geojson"


def test_locate_table_and_json_document(capsys, square, tmp_path):
    out_json = tmp_path / "loci.json"
    code, out, err = run(capsys, "locate", square, "--d1", 1, "--alpha", 45, "--d2", math.sqrt(2), "--json", out_json)
    assert code == 0, err
    assert "8 loci" in out and "arc" in out and "segment" in out
    doc = json.loads(out_json.read_text())
    assert doc["format"] == "rangeloc-loci/1"
    assert doc["query"]["beams"][1] == {"origin": [0.0, 0.0], "angle": pytest.approx(math.pi / 4), "reading": pytest.approx(math.sqrt(2))}
    assert doc["stats"]["seconds"] > 0
    ref = locate(load_workspace(square), Rig.rotating(math.pi / 4), [1, math.sqrt(2)])
    assert len(doc["loci"]) == len(ref.loci)
    for locus in doc["loci"]:
        w = locus["witness"]
        assert set(w) >= {"theta", "position", "hits"} and len(w["hits"]) == 2
        if locus["kind"] == "arc":
            lo, hi = locus["theta"]
            assert 0 <= lo < 2 * math.pi and lo < hi <= lo + 2 * math.pi + 1e-12
            A, B, C, D, E, F = locus["conic"]
            assert A + C == pytest.approx(1.0)
            # Every position of the arc satisfies the conic.
            th = np.linspace(lo, hi, 7)
            c, (u, v) = np.array(locus["center"]), np.array(locus["basis"])
            x, y = (c + np.cos(th)[:, None] * u + np.sin(th)[:, None] * v).T
            assert np.allclose(A * x * x + B * x * y + C * y * y + D * x + E * y + F, 0, atol=1e-9)
        else:
            assert locus["kind"] == "segment" and len(locus["start"]) == 2 and len(locus["end"]) == 2


def test_json_to_stdout_keeps_stdout_parseable(capsys, square):
    code, out, err = run(capsys, "locate", square, "--d1", 1, "--alpha", 90, "--d2", 1, "--json", "-")
    assert code == 0
    assert json.loads(out)["format"] == "rangeloc-loci/1"
    assert "loci in" in err  # the table went to stderr


@pytest.mark.parametrize("argv", [("--t", "-0.1,0.05", "--alpha", "-45"), ("--alpha", "405"), ("--alpha", "-45")])
def test_forms_users_type(capsys, square, argv):
    code, out, err = run(capsys, "locate", square, "--d1", 1, "--d2", 1.2, *argv)
    assert code == 0, err


def test_alpha_405_is_alpha_45(capsys, square):
    a = run(capsys, "locate", square, "--d1", 1, "--alpha", 405, "--d2", 1.3, "--json", "-")[1]
    b = run(capsys, "locate", square, "--d1", 1, "--alpha", 45, "--d2", 1.3, "--json", "-")[1]
    la, lb = json.loads(a)["loci"], json.loads(b)["loci"]
    assert len(la) == len(lb) > 0
    for x, y in zip(la, lb):
        assert x["edges"] == y["edges"] and np.allclose(x["witness"]["position"], y["witness"]["position"])


def test_simulate_then_locate_finds_the_pose(capsys, square):
    code, out, err = run(capsys, "simulate", square, "--pose", "0.5,-0.25,30", "--alpha", 100, "--t", "0.1,-0.05")
    assert code == 0, err
    d1, d2 = (float(line.split("=")[1]) for line in out.splitlines()[:2])
    code, out, err = run(capsys, "locate", square, "--d1", repr(d1), "--alpha", 100, "--d2", repr(d2), "--t", "0.1,-0.05", "--json", "-")
    doc = json.loads(out)
    assert code == 0 and doc["loci"]


def test_no_loci_is_a_valid_answer(capsys, square):
    code, out, err = run(capsys, "locate", square, "--d1", 10, "--alpha", 90, "--d2", 10)
    assert code == 0 and "0 loci" in out


def test_plot_option_writes_a_png(capsys, square, tmp_path):
    png = tmp_path / "f.png"
    code, out, err = run(capsys, "locate", square, "--d1", 1, "--alpha", 90, "--d2", 1, "--plot", png, "--dpi", 50, "--size", "4,3")
    assert code == 0, err
    from PIL import Image

    assert Image.open(png).size == (200, 150)


def test_demo_runs_and_writes_figure(capsys, tmp_path):
    out_png = tmp_path / "demo.png"
    code, out, err = run(capsys, "demo", "--out", out_png)
    assert code == 0, err
    assert "56 loci" in out and out_png.stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv,message",
    [
        (("locate", "MISSING", "--d1", 1, "--alpha", 30, "--d2", 1), "no such file"),
        (("locate", "P5", "--d1", 1, "--alpha", 30, "--d2", 1), "hole 1 crosses the exterior ring near"),
        (("locate", "SQ", "--d1", 0, "--alpha", 30, "--d2", 1), "reading d1 must be a positive distance"),
        (("locate", "SQ", "--d1", 1, "--alpha", 30, "--d2", -2), "reading d2 must be a positive distance"),
        (("locate", "SQ", "--d1", "nan", "--alpha", 30, "--d2", 1), "not a finite number"),
        (("locate", "SQ", "--d1", 1, "--alpha", 30, "--d2", "inf"), "not a finite number"),
        (("locate", "SQ", "--d1", 1, "--alpha", 0, "--d2", 1), "without an offset --t both readings are the same ray"),
        (("locate", "SQ", "--d1", 1, "--alpha", 720, "--d2", 1), "without an offset --t"),
        (("locate", "SQ", "--d1", 1, "--alpha", "x", "--d2", 1), "not a number"),
        (("locate", "SQ", "--d1", 1, "--d2", 1), "--alpha"),
        (("locate", "SQ", "--d1", 1, "--alpha", 30), "missing reading --d2"),
        (("locate", "SQ", "--d1", 1, "--alpha", 30, "--d2", 1, "--t", "1"), "expected 2 comma-separated numbers"),
        (("locate", "SQ", "--d1", 1, "--alpha", 30, "--d2", 1, "--plot", "OUT.xyz"), "xyz"),
        (("simulate", "SQ", "--pose", "5,5,0", "--alpha", 30), "is not in free space"),
        (("simulate", "SQ", "--pose", "1.95,0,0", "--alpha", 30, "--t", "0.2,0"), "beam 2's origin"),
        (("simulate", "SQ", "--pose", "1,1", "--alpha", 30), "expected 3 comma-separated numbers"),
        (("simulate", "DIR", "--pose", "0,0,0", "--alpha", 30), "is a directory"),
    ],
)
def test_bad_input_one_line_exit_2(capsys, maps_dir, tmp_path, argv, message):
    subst = {
        "MISSING": tmp_path / "nope.geojson",
        "P5": maps_dir / "paper" / "p5_as_published.txt",
        "SQ": maps_dir / "paper" / "square1.geojson",
        "DIR": tmp_path,
        "OUT.xyz": tmp_path / "out.xyz",
    }
    code, out, err = run(capsys, *[subst.get(a, a) for a in argv])
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rangeloc: error: "), err
    assert message in lines[0], lines[0]


def test_console_script_exit_status_and_no_traceback(maps_dir):
    p = subprocess.run(
        [sys.executable, "-m", "rangeloc", "locate", str(maps_dir / "paper" / "p5_as_published.txt"), "--d1", "1", "--alpha", "30", "--d2", "1"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
