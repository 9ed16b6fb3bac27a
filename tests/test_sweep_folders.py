"""A sweep's folder: ``--resume`` only continues this sweep's results, anything else is refused.

One short sweep (two LQR flights) is flown once; each case copies its folder, changes one
thing and runs ``slung-drake sweep``: a refusal is one line naming the file and what differs,
exit code 2, and every file in the folder is left byte for byte as it was.
"""

from __future__ import annotations

import csv
import hashlib
import io
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from slung_drake.cli import main
from slung_drake.sweep import run as sweep_run
from slung_drake.sweep.run import read_results, run_sweep
from slung_drake.sweep.spec import load_sweep

SWEEP = """
name = "two"
scenario = "load_displacement"
controllers = ["lqr"]
duration = 0.3
[grid]
"load.mass" = [1.0, 2.0]
"""


@pytest.fixture(scope="module")
def flown(tmp_path_factory) -> Path:
    """The folder of the two-flight sweep, flown to the end; its sweep file is next to it."""
    top = tmp_path_factory.mktemp("flown")
    (top / "two.toml").write_text(SWEEP)
    run_sweep(load_sweep(top / "two.toml"), top / "out", workers=1)
    return top


def _copy(flown: Path, tmp_path: Path) -> tuple[Path, Path]:
    shutil.copy(flown / "two.toml", tmp_path / "two.toml")
    shutil.copytree(flown / "out", tmp_path / "out")
    return tmp_path / "two.toml", tmp_path / "out"


def _snapshot(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _rewrite_csv(path: Path, change: Callable[[list[list[str]]], None]) -> None:
    with path.open(newline="", encoding="utf-8") as stream:
        table = list(csv.reader(stream))
    change(table)
    buffer = io.StringIO()
    csv.writer(buffer).writerows(table)
    path.write_text(buffer.getvalue(), encoding="utf-8")


def _set_cell(column: str, value: str, row: int = 1) -> Callable[[list[list[str]]], None]:
    def change(table: list[list[str]]) -> None:
        table[row][table[0].index(column)] = value
    return change


def _other_sweeps_results(out: Path, tmp_path: Path) -> None:
    """results.csv replaced by that of a sweep with another grid (same columns)."""
    other = tmp_path / "other.toml"
    other.write_text(SWEEP.replace("[1.0, 2.0]", "[1.5]").replace('"two"', '"other"'))
    run_sweep(load_sweep(other), tmp_path / "other", workers=1)
    shutil.copy(tmp_path / "other" / "results.csv", out / "results.csv")


#: case -> (how the copied folder is changed, the file named, words the line must hold)
REFUSED: dict[str, tuple[Callable[[Path, Path], None], str, str]] = {
    "another sweep's flights": (_other_sweeps_results, "results.csv",
                                "not one of this sweep's flights"),
    "another sweep's columns": (
        lambda out, _: _rewrite_csv(out / "results.csv", _set_cell("load.mass", "load.length",
                                                                    row=0)),
        "results.csv", "header"),
    "an identity cell changed": (
        lambda out, _: _rewrite_csv(out / "results.csv", _set_cell("index", "7")),
        "results.csv", "line 2: index"),
    "a varied value changed": (
        lambda out, _: _rewrite_csv(out / "results.csv", _set_cell("load.mass", "1.5")),
        "results.csv", "line 2: load.mass"),
    "an unknown status": (
        lambda out, _: _rewrite_csv(out / "results.csv", _set_cell("status", "fine")),
        "results.csv", "line 2: status"),
    "a flight twice": (
        lambda out, _: _rewrite_csv(out / "results.csv", lambda t: t.append(list(t[1]))),
        "results.csv", "second row of one flight"),
    "a row of too many cells": (
        lambda out, _: _rewrite_csv(out / "results.csv", lambda t: t[2].append("x")),
        "results.csv", "line 3"),
    "not UTF-8": (
        lambda out, _: (out / "results.csv").write_bytes(
            (out / "results.csv").read_bytes() + b"\xff\xfe\n"),
        "results.csv", "not UTF-8"),
    "empty": (lambda out, _: (out / "results.csv").write_bytes(b""), "results.csv",
              "no header"),
    "not CSV": (lambda out, _: (out / "results.csv").write_text('index,"flight\n'),
                "results.csv", "not CSV"),
    "a folder named results.csv": (
        lambda out, _: ((out / "results.csv").unlink(), (out / "results.csv").mkdir()),
        "results.csv", "cannot be read"),
    "a folder named results.csv.partial": (
        lambda out, _: (out / "results.csv.partial").mkdir(), "results.csv.partial",
        "is not a file"),
    "another sweep's sweep.json": (
        lambda out, _: (out / "sweep.json").write_text(
            (out / "sweep.json").read_text().replace('"name": "two"', '"name": "three"')),
        "sweep.json", "name"),
    "a sweep.json that is not JSON": (
        lambda out, _: (out / "sweep.json").write_text("{"), "sweep.json", "unreadable"),
}


@pytest.mark.parametrize("case", REFUSED)
def test_resume_refuses_a_folder_that_is_not_this_sweeps(case: str, flown: Path,
                                                          tmp_path: Path, capsys) -> None:
    sweep_file, out = _copy(flown, tmp_path)
    change, name, words = REFUSED[case]
    change(out, tmp_path)
    before = _snapshot(out)
    capsys.readouterr()
    assert main(["sweep", str(sweep_file), "--out", str(out), "--resume"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"slung-drake: error: {out / name}: ") and words in lines[0], lines
    assert "allowed" in lines[0]
    assert _snapshot(out) == before


@pytest.mark.parametrize("folder", ["missing", "empty"])
def test_resume_refuses_a_folder_holding_no_sweep(folder: str, tmp_path: Path,
                                                  capsys) -> None:
    # Nothing to resume (a mistyped --out, most likely): refused, nothing made or written.
    (tmp_path / "two.toml").write_text(SWEEP)
    out = tmp_path / "out"
    if folder == "empty":
        out.mkdir()
    before = _snapshot(tmp_path)
    assert main(["sweep", str(tmp_path / "two.toml"), "--out", str(out), "--resume"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and f"{out}: --resume: holds no sweep to resume" in lines[0]
    assert "allowed" in lines[0]
    assert _snapshot(tmp_path) == before and out.exists() == (folder == "empty")


def test_a_sweep_without_resume_refuses_a_folder_holding_results(flown: Path, tmp_path: Path,
                                                                  capsys) -> None:
    sweep_file, out = _copy(flown, tmp_path)
    before = _snapshot(out)
    assert main(["sweep", str(sweep_file), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and f"{out / 'results.csv'}: --out: already holds" in lines[0]
    assert "--resume" in lines[0]
    assert _snapshot(out) == before


def test_resume_keeps_newer_metric_columns_and_removes_a_stale_partial(
        flown: Path, tmp_path: Path, capsys) -> None:
    # A newer version wrote one more metric column; an interrupted write left its .partial.
    sweep_file, out = _copy(flown, tmp_path)

    def add_column(table: list[list[str]]) -> None:
        for k, row in enumerate(table):
            row.append("newer_metric" if k == 0 else str(0.25 * k))

    _rewrite_csv(out / "results.csv", add_column)
    before = read_results(out / "results.csv")
    (out / "results.csv.partial").write_text("index,fl")
    assert main(["sweep", str(sweep_file), "--out", str(out), "--resume"]) == 0
    err = capsys.readouterr().err
    assert f"removed {out / 'results.csv.partial'}" in err
    assert "resuming, 2 of 2 flights already in" in err
    assert not (out / "results.csv.partial").exists()
    assert read_results(out / "results.csv") == before  # every cell kept, the new one too


def test_an_unreachable_scheduler_is_refused_before_any_folder_is_made(
        tmp_path: Path, monkeypatch, capsys) -> None:
    # Without --out the default folder would be runs/two-<time> under the working folder.
    # Nothing listens on port 1: the refusal is the connection's timeout, shortened here.
    monkeypatch.setattr(sweep_run, "CONNECT_TIMEOUT", 1.0)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "two.toml").write_text(SWEEP)
    assert main(["sweep", "two.toml", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "argument --scheduler: cannot connect" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.toml"]
