"""The comparison with the paper: its figures quoted once, ours beside them."""

from __future__ import annotations

from slung_drake.physics.envelope import StopReason
from slung_drake.report.compare import (
    PAPER,
    SUN_FIGURE_EIGHT,
    comparison_table,
    paper_scenarios,
    team_scenarios,
    team_table,
)
from slung_drake.simulation.metrics import METRIC_KEYS
from slung_drake.simulation.team_metrics import TEAM_METRIC_KEYS


def _metrics(**values) -> dict:
    m = dict.fromkeys(METRIC_KEYS, 0)
    m.update(ground_contact_s=None, load_settling_s=None)
    m.update(values)
    return m


def test_table_pairs_our_figures_with_the_papers() -> None:
    results = {"waypoint_square": {"nmpc": _metrics(rmsd_quad_m=0.25, rmsd_load_m=0.2),
                                   "lqr": _metrics(rmsd_quad_m=0.6, ground_contact_s=1.5)}}
    left = StopReason(kind="gimbal_lock", time=1.984, block="load",
                      message="SlungLoad: load offset (r, s) = (1.5, 0) m ...")
    stopped = {"waypoint_square": {"nmpc": None, "lqr": left}}
    table = comparison_table(results, stopped).splitlines()
    assert len(table) == 4
    assert "0.250 (0.064)" in table[2] and "| yes |" in table[2]
    assert "0.600 (0.569)" in table[3] and "at 1.50 s" in table[3]
    assert "left the envelope at 1.984 s" in table[3]


def test_paper_figures_are_those_of_spec_section_4() -> None:
    assert PAPER[("waypoint_square", "nmpc")] == {"rmsd_quad_m": 0.064, "rmsd_load_m": 0.091}
    assert PAPER[("load_circle", "lqr")]["rmsd_load_m"] == 0.924


def test_publish_writes_each_table_between_its_markers_in_docs_and_readme(tmp_path) -> None:
    from slung_drake.report.compare import README_MARKERS, TEAM_MARKERS, publish_tables

    readme, docs = tmp_path / "README.md", tmp_path / "compare.md"
    for path in (readme, docs):
        path.write_text(f"intro\n{README_MARKERS[0]}\nold table\n{README_MARKERS[1]}\nmiddle\n"
                        f"{TEAM_MARKERS[0]}\nold teams\n{TEAM_MARKERS[1]}\nrest\n")
    publish_tables({TEAM_MARKERS: "| t | u |\n|---|---|"}, docs, readme)
    for path in (readme, docs):  # the team table alone: the paper's stays
        text = path.read_text()
        assert "old teams" not in text and "| t | u |" in text and "old table" in text
    publish_tables({README_MARKERS: "| a | b |\n|---|---|", TEAM_MARKERS: "| c |"}, docs,
                   readme)
    for path in (readme, docs):
        text = path.read_text()
        assert text.startswith("intro\n") and text.endswith("rest\n") and "middle" in text
        assert "| a | b |" in text and "| c |" in text and "old table" not in text


def _block(text: str, markers: tuple[str, str]) -> str:
    begin, end = markers
    return text[text.index(begin) + len(begin):text.index(end)].strip()


def test_readme_tables_are_the_generated_ones() -> None:
    """The README's tables are docs/compare.md's, copied by `compare --publish`, not hand-kept."""
    from pathlib import Path

    from slung_drake.report.compare import README_MARKERS, TEAM_MARKERS

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    generated = (root / "docs" / "compare.md").read_text(encoding="utf-8")
    for markers in (README_MARKERS, TEAM_MARKERS):
        assert _block(readme, markers) == _block(generated, markers)


def _team_metrics(**values) -> dict:
    m = dict.fromkeys(TEAM_METRIC_KEYS, 0.0)
    m.update(solve_ms_median=None, solve_ms_p95=None, solver_failures=0)
    m.update(values)
    return m


def test_team_table_rows_windows_solve_times_and_sun_et_al() -> None:
    results = {
        "team_plate": {"geometric": _team_metrics(rmsd_payload_m=0.05, solve_ms_median=1.234,
                                                  solve_ms_p95=5.0, solver_failures=2),
                       "lqr": _team_metrics(tension_excess_n=1.5, spacing_shortfall_m=0.04)},
        "team_figure_eight_fast": {"lqr": _team_metrics(rmsd_payload_m=None),
                                   "geometric": _team_metrics(rmsd_payload_m=0.149)}}
    left = StopReason(kind="gimbal_lock", time=9.5, block="payload", message="...")
    stopped = {"team_figure_eight_fast": {"lqr": left}}
    windows = {"team_plate": None, "team_figure_eight_fast": (13.89, 22.77)}
    table, note = team_table(results, stopped, windows).split("\n\n")
    rows = table.splitlines()
    assert len(rows) == 6 and rows[0].startswith("| scenario | controller | payload rmsd m")
    assert "| 0.050 | whole flight |" in rows[2]
    assert "| yes | 1.23 / 5.00 | 2 | yes | - |" in rows[2]
    assert "| no: tension 1.50 N, spacing 0.04 m |" in rows[3]
    assert "| - | 13.89-22.77 s |" in rows[4] and "left the envelope at 9.500 s" in rows[4]
    assert rows[5].endswith("| yes | 0.135 / 0.159 / 0.093 |") and "| - / - |" in rows[5]
    assert SUN_FIGURE_EIGHT["team_figure_eight"] == (0.032, 0.036, 0.102)
    assert note.startswith("Sun et al.:") and "crashed" in note


def test_the_team_table_flies_every_bundled_team_file() -> None:
    names = set(team_scenarios())
    assert {"team_lift", "team_plate", "team_box_gust", "team_figure_eight",
            "team_figure_eight_fast"} <= names
    assert not names & set(paper_scenarios())
