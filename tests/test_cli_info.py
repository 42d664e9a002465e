"""``slicer info``: exit codes, text and JSON output, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from service.cli import main
from tests.io.writers import cloud, ply_bytes


@pytest.fixture
def ply_file(tmp_path: Path) -> Path:
    path = tmp_path / "cloud.ply"
    path.write_bytes(ply_bytes(cloud(500, seed=2).astype(np.float32)))
    return path


def test_text_output_lists_every_fact(ply_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(ply_file)]) == 0
    out = capsys.readouterr().out
    for label in ("format:   ply", "points:   500", "dropped:  0", "bounds:", "spacing:"):
        assert label in out


def test_json_output_has_the_contract_keys(
    ply_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", str(ply_file), "--json"]) == 0
    facts = json.loads(capsys.readouterr().out)
    assert {"format", "points", "dropped", "bounds", "spacing", "dropped_by_reason"} <= set(facts)
    assert (facts["format"], facts["points"], facts["dropped"]) == ("ply", 500, 0)
    assert np.array(facts["bounds"]).shape == (2, 3) and facts["spacing"] > 0


def test_dropped_rows_are_a_number_plus_reasons(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "rows.xyz"
    path.write_bytes(b"0 0 0\n1 0 0\nnan 1 1\n0 1 0\n0.5 0.")
    assert main(["info", str(path), "--json"]) == 0
    facts = json.loads(capsys.readouterr().out)
    assert (facts["points"], facts["dropped"]) == (3, 2)
    assert facts["dropped_by_reason"] == {"nan": 1, "truncated": 1}
    assert main(["info", str(path)]) == 0
    assert "dropped:  2 (1 nan, 1 truncated)" in capsys.readouterr().out


@pytest.mark.parametrize("content", [b"5 5 5\n", b"1 2 3\n1 2 3\n1 2 3\n"])
def test_fewer_than_two_distinct_points_has_null_spacing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes
) -> None:
    path = tmp_path / "one.xyz"
    path.write_bytes(content)
    assert main(["info", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["spacing"] is None
    assert main(["info", str(path)]) == 0
    assert "spacing:  n/a" in capsys.readouterr().out


def test_format_option_forces_the_reader(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "noext"
    path.write_bytes(b"1;2;3\n4;5;6\n")
    assert main(["info", str(path), "--format", "csv", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["format"] == "csv"


@pytest.mark.parametrize(
    ("name", "content"),
    [("bad.ply", b"ply\nformat ascii 1.0\nelement vertex 99\n"), ("bad.xyz", b"hello\n")],
)
def test_bad_input_exits_1_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: bytes
) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    assert main(["info", str(path)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and str(path) in captured.err


def test_missing_file_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(tmp_path / "absent.ply")]) == 1
    assert "No such file" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["info"], ["info", "x.ply", "--format", "vrml"]])
def test_bad_arguments_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exited:
        main(argv)
    assert exited.value.code == 2
    assert "usage:" in capsys.readouterr().err


def test_console_run_prints_no_traceback(tmp_path: Path) -> None:
    path = tmp_path / "random.ply"
    path.write_bytes(np.random.default_rng(0).bytes(2000))
    done = subprocess.run(
        [sys.executable, "-m", "service.cli", "info", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 1
    assert "Traceback" not in done.stderr and done.stderr.startswith("slicer: error: ")


@pytest.mark.data
def test_real_truncated_file_reports_its_dropped_line(
    shared_data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["info", str(shared_data / "gymball.xyz"), "--json"]) == 0
    facts = json.loads(capsys.readouterr().out)
    assert (facts["points"], facts["dropped"]) == (35_935, 1)
