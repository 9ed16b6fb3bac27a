"""The ``slung-drake`` command line."""

from __future__ import annotations

from pathlib import Path

import pytest

from slung_drake.cli import main


def test_lqr_demo_prints_a_table_and_writes_a_plot(tmp_path: Path, capsys) -> None:
    assert main(["lqr-demo", "--duration", "3", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "final load swing" in out and "min cable tension" in out
    png = tmp_path / "lqr_demo.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_bad_duration_is_rejected_before_simulating(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["lqr-demo", "--duration", "-1"])
    assert info.value.code == 2
    assert "--duration" in capsys.readouterr().err
