"""Metrics: geometry of what came into view, per-episode counting, aggregation and tables."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semx.perception.mapping import column_rays, free_and_hit_points, seen_floor_points
from semx.evaluation.metrics import CoverageGrid, EpisodeMeter, EpisodeRecord, estimate, overall_summary, path_length, scene_summary
from semx.protocols import CameraIntrinsics, Detection, Frame, Pose, TopDownMap, VlmResult
from semx.evaluation.tables import table1, table2, to_csv, to_json, to_markdown

CAM = CameraIntrinsics(width=64, height=48, fov_deg=90.0, height_m=1.5)


def wall_depth(distance: float, cam: CameraIntrinsics = CAM, wall_height: float = 2.4) -> np.ndarray:
    """Exact z-depth of a level camera facing a wall ``distance`` m ahead over a flat floor.

    A pixel ray has forward component 1 per unit z, so z-depth is the ray parameter: the floor
    is hit at z = h / down-slope, the wall at z = distance; above the wall top is the far plane.
    """
    v = np.arange(cam.height)[:, None].astype(float)
    slope = (cam.cy - v) / cam.fy  # up per unit forward
    z_floor = np.where(slope < 0, cam.height_m / np.maximum(-slope, 1e-12), np.inf)
    z_wall = np.full_like(slope, distance)
    wall_top_ok = cam.height_m + slope * distance <= wall_height
    z = np.where(z_floor < z_wall, z_floor, np.where(wall_top_ok, z_wall, cam.far))
    return np.repeat(z, cam.width, axis=1).astype(np.float32)


def frame_at(pose: Pose, depth: np.ndarray) -> Frame:
    h, w = depth.shape
    return Frame(rgb=np.zeros((h, w, 3), np.uint8), depth=depth, seg=-np.ones((h, w), np.int32), pose=pose,
                 camera=CAM)


def test_column_rays_of_a_frame_reduced_again_are_the_first_ones_and_never_stale():
    from semx.perception import mapping

    depth, pose = wall_depth(2.5), Pose(0.0, 0.0, 0.0)
    first = column_rays(depth, pose, CAM)
    assert column_rays(depth, pose, CAM) is first  # the meter, the own map and a planner share it
    assert column_rays(depth.copy(), pose, CAM) is first  # the same samples, another array
    with pytest.raises(ValueError):
        first.block[0] = 0.0  # shared: no caller may change it
    moved = column_rays(depth, Pose(1.0, 0.0, 0.0), CAM)
    assert moved is not first and moved.floor_points[:, 0].min() > first.floor_points[:, 0].min()
    depth[:, :] = wall_depth(1.5)  # a buffer rewritten in place is a new frame
    nearer = column_rays(depth, pose, CAM)
    assert nearer is not first and np.nanmax(nearer.block) < np.nanmax(first.block)
    mapping._RECENT.clear()
    fresh = column_rays(wall_depth(2.5), pose, CAM)
    for name in ("bearing", "floor_near", "floor_far", "block", "floor_points"):
        assert np.array_equal(getattr(fresh, name), getattr(first, name), equal_nan=True)


def test_floor_seen_in_front_of_a_wall_lies_between_the_blind_zone_and_the_wall():
    rays = column_rays(wall_depth(2.5), Pose(0.0, 0.0, 0.0), CAM)
    # the central column sees floor from h / tan(fov/2) = 1.5 m (the blind zone) up to the wall
    mid = len(rays.bearing) // 2
    assert rays.floor_near[mid] == pytest.approx(1.5, abs=0.05)
    assert rays.block[mid] == pytest.approx(2.5, abs=0.01)
    pts = seen_floor_points(rays, max_range_m=10.0, step=0.05)
    assert pts[:, 0].min() >= 1.45 and pts[:, 0].max() <= 2.5 + 0.05
    # with a shorter visibility, nothing beyond it is seen
    short = seen_floor_points(rays, max_range_m=2.0, step=0.05)
    assert np.hypot(short[:, 0], short[:, 1]).max() <= 2.0 + 1e-9


def test_mapping_rotates_with_the_pose():
    rays = column_rays(wall_depth(2.5), Pose(1.0, 2.0, math.pi / 2), CAM)
    pts = seen_floor_points(rays, max_range_m=10.0, step=0.05)
    assert pts[:, 1].min() >= 2.0 + 1.45 and pts[:, 1].max() <= 2.0 + 2.55  # looking along +y
    free, hits = free_and_hit_points(rays, max_range_m=4.0, step=0.05)
    assert free[:, 1].min() >= 2.0 - 1e-9  # free space starts at the camera
    assert np.all(np.abs(hits[:, 1] - 4.5) < 0.6)  # the wall is at y = 4.5, across the whole view


def test_ceiling_returns_are_not_obstacles():
    depth = wall_depth(3.0)
    depth[:6] = 1.0  # something 1 m ahead, far above the camera (a ceiling)
    rays = column_rays(depth, Pose(0, 0, 0), CAM)
    assert rays.block[len(rays.bearing) // 2] == pytest.approx(3.0, abs=0.01)


def test_coverage_counts_reachable_cells_in_view():
    top = TopDownMap(occupancy=np.zeros((40, 40), bool), reachable=np.ones((40, 40), bool), origin=(-2.0, -2.0),
                     cell_size=0.1)
    grid = CoverageGrid(top, visibility_m=3.0)
    grid.observe(frame_at(Pose(-1.5, 0.0, 0.0), wall_depth(3.5)), CAM)
    seen = np.argwhere(grid.seen)
    xs = top.origin[0] + (seen[:, 1] + 0.5) * top.cell_size
    assert xs.min() >= -1.5 + 1.4 and xs.max() <= 2.0  # inside the visible band, inside the map
    assert 0.05 < grid.coverage() < 0.5
    assert grid.explored_m2() == pytest.approx(grid.seen.sum() * 0.01)


def test_path_length_of_a_trace():
    assert path_length([(0, 0, 0), (0.25, 0, 0), (0.25, 0, 1.0), (0.25, 0.25, 1.0)]) == pytest.approx(0.5)
    assert path_length([(1, 1, 0)]) == 0.0


def test_episode_meter_counts_detections_queries_and_collisions():
    top = TopDownMap(occupancy=np.zeros((10, 10), bool), reachable=np.ones((10, 10), bool), origin=(0, 0),
                     cell_size=0.5)
    meter = EpisodeMeter("x", "s", 0, 1, top, 3.0)
    depth = wall_depth(2.0)
    meter.start(frame_at(Pose(1, 1, 0), depth))
    d = [Detection("chair", 0.5, (0, 0, 1, 1), 3), Detection("chair", 0.25, (0, 0, 1, 1), 4)]
    meter.step(frame_at(Pose(1.25, 1, 0), depth), {"pose": (1.25, 1, 0), "detections": d, "detector_called": True})
    meter.step(frame_at(Pose(1.25, 1, 0), depth), {"pose": (1.25, 1, 0), "collided": True, "detector_called": False,
                                                   "detections": [Detection("chair", 0.5, (0, 0, 1, 1), 3)]})
    meter.step(frame_at(Pose(1.25, 1, 0), depth), {"pose": (1.25, 1, 0), "vlm_queried": True,
                                                   "vlm": VlmResult(ok=False, error="timeout", cost_usd=0.01)})
    r = meter.finish()
    assert (r.steps, r.tdo, r.tdc, r.collisions) == (3, 3, 1, 1)
    assert r.tcs == pytest.approx(1.25) and r.mc == pytest.approx(1.25 / 3)
    assert (r.unique_instances, r.unique_classes) == (2, 1)
    assert (r.vlm_queries, r.vlm_failed, r.vlm_cost_usd) == (1, 1, pytest.approx(0.01))
    assert r.vlm_query_rate == pytest.approx(1 / 3)
    assert r.path_length_m == pytest.approx(0.25)
    assert r.detect_steps == [(1, 2), (2, 1)] and r.query_steps == [3]
    assert 0 < r.coverage <= 1 and r.detector_frames == 2


def test_estimate_is_a_student_t_interval():
    e = estimate([1.0, 2.0, 3.0, 4.0])
    assert e.mean == pytest.approx(2.5)
    # t_{0.975, 3} = 3.18245 times s / sqrt(n)
    assert e.ci95 == pytest.approx(3.18245 * np.std([1, 2, 3, 4], ddof=1) / 2, rel=1e-5)
    assert math.isnan(estimate([5.0]).ci95) and estimate([5.0]).mean == 5.0


def _rec(label, scene, ep, pl, tdo, tcs, phase=None, training_seed=None, coverage=0.0):
    return EpisodeRecord(label=label, scene_id=scene, episode=ep, seed=0, steps=10, path_length_m=pl, tdo=tdo,
                         tcs=tcs, mc=tcs / tdo if tdo else 0.0, detector_frames=10, phase=phase,
                         training_seed=training_seed, coverage=coverage)


def test_max_pl_is_per_scene_then_averaged_and_tdo_adds_up_over_scenes():
    recs = [_rec("P1", "a", 0, 1.0, 10, 4.0, 1), _rec("P1", "a", 1, 3.0, 20, 6.0, 1),
            _rec("P1", "b", 0, 2.0, 30, 9.0, 1), _rec("P1", "b", 1, 2.0, 10, 3.0, 1)]
    s = overall_summary(recs)
    assert s["max_pl"].mean == pytest.approx((3.0 + 2.0) / 2)
    assert s["tdo_total"] == pytest.approx(15 + 20) and s["tcs_total"] == pytest.approx(5 + 6)
    assert s["mc"] == pytest.approx(11 / 35)
    a = scene_summary(recs[:2])
    assert a["mc"] == pytest.approx(10 / 30) and a["max_pl"] == 3.0


def test_tables_and_writers():
    recs = [_rec("frontier", "a", 0, 1.0, 10, 4.0), _rec("Phase 1 (g)", "a", 0, 2.0, 5, 1.0, 1),
            _rec("Phase 1 (g)", "b", 0, 2.0, 0, 0.0, 1)]
    t1 = table1(recs)
    assert [r["label"] for r in t1.rows] == ["Phase 1 (g)", "frontier"]  # phases first
    csv_text = to_csv(t1)
    header = csv_text.splitlines()[0].split(",")
    assert header[:5] == ["label", "max_pl", "max_pl_ci95", "tdo_total", "tcs_total"]
    assert '"rows"' in to_json(t1)
    md = to_markdown(table2(recs))
    assert "| Scene | Phase 1 (g) PL (m) | Phase 1 (g) TDO |" in md


def test_rows_without_any_detector_run_show_a_slash():
    r = _rec("Phase 1 (g)", "a", 0, 1.0, 0, 0.0, 1)
    r.detector_frames = 0
    t1 = table1([r])
    assert t1.rows[0]["tdo_total"] == "/" and t1.rows[0]["mc"] == "/"
    assert table2([r]).rows[0]["Phase 1 (g)|tdo"] == "/"


def test_rows_say_what_their_interval_is_over():
    recs = [_rec("Phase 1 (g)", s, 0, 1.0, 5, 1.0, 1, training_seed=0) for s in "ab"]
    recs += [_rec("frontier", s, e, 1.0, 5, 1.0) for s in "ab" for e in (0, 1)]
    t1 = table1(recs)
    over = {r["label"]: r["interval"] for r in t1.rows}
    assert over == {"Phase 1 (g)": "2 episodes; Max PL: 2 rooms", "frontier": "4 episodes; Max PL: 2 rooms"}
    assert "| ± over |" in to_markdown(t1).splitlines()[2]
    t2 = table2(recs)
    assert t2.rows[0]["frontier|over"] == "2 episodes"


def test_several_training_seeds_give_intervals_over_seeds():
    recs = [_rec("Phase 1 (g)", s, 0, pl, 5, 1.0, 1, training_seed=seed, coverage=cov)
            for seed, pl, cov in ((0, 1.0, 0.2), (1, 3.0, 0.4), (2, 5.0, 0.9)) for s in "ab"]
    row = table1(recs).rows[0]
    assert row["interval"] == "3 training seeds"
    assert row["max_pl"].n == 3 and row["max_pl"].over == "training seeds"
    assert row["max_pl"].mean == pytest.approx(3.0)
    assert row["coverage"].mean == pytest.approx(50.0)  # per-seed means 20, 40, 90 (%)
    assert row["coverage"].ci95 == pytest.approx(estimate([20.0, 40.0, 90.0]).ci95)
    assert row["tdo_total"].mean == pytest.approx(10.0) and row["tdo_total"].n == 3


def test_the_paired_table_compares_each_phase_with_each_baseline():
    recs = [_rec("Phase 1 (g)", s, e, 1.0, 5, 1.0, 1, training_seed=seed, coverage=0.5 + 0.1 * seed)
            for seed in (0, 1, 2) for s in "ab" for e in (0, 1)]
    recs += [_rec(b, s, e, 1.0, 5, 1.0, coverage=c) for b, c in (("random", 0.3), ("frontier", 0.6))
             for s in "ab" for e in (0, 1)]
    from semx.evaluation.tables import evaluation_tables, paired_table

    t = paired_table(recs)
    cov = {(r["label"], r["baseline"]): r for r in t.rows if r["measure"] == "Coverage (%)"}
    assert set(cov) == {("Phase 1 (g)", "random"), ("Phase 1 (g)", "frontier")}
    r = cov[("Phase 1 (g)", "random")]
    assert r["seeds"] == 3 and r["episodes"] == 4
    assert r["over_seeds"].startswith("+30.0 ± ")  # per-seed differences 20, 30, 40 points
    assert r["better"].value == pytest.approx(1.0)
    assert "(paired t-test, two-sided α = 0.05)" in t.note and "Phase 1 (g) vs random, +5 coverage points: " in t.note
    assert [x.name for x in evaluation_tables(recs)] == ["table1", "table2", "paired"]
    assert '"low"' in to_json(t) and "better_low" in to_csv(t).splitlines()[0]


def test_every_measure_reads_record_fields_and_is_documented():
    from pathlib import Path

    from semx.evaluation.measures import MEASURES, PER_EPISODE, ROOM_MAX, ROOM_SUM, RATIO, PER_EVENT

    doc = (Path(__file__).resolve().parents[2] / "docs" / "metrics.md").read_text(encoding="utf-8")
    fields = set(EpisodeRecord.__dataclass_fields__)
    for key, m in MEASURES.items():
        assert m.fields and set(m.fields) <= fields, key
        assert m.aggregation in (*PER_EPISODE, ROOM_MAX, ROOM_SUM, RATIO, PER_EVENT), key
        assert f"| `{key}` | {m.header} |" in doc, f"docs/metrics.md: no row for {key}"


def test_declared_aggregations_on_hand_made_records():
    from semx.evaluation.measures import MEASURES

    recs = [_rec("P", "a", 0, 1.0, 10, 4.0), _rec("P", "a", 1, 3.0, 20, 6.0), _rec("P", "b", 0, 2.0, 30, 9.0)]
    recs[0].stuck_steps, recs[0].query_levels, recs[1].query_levels = 25, [1, 1], [-1]
    value = {k: MEASURES[k].value(recs) for k in MEASURES}
    assert value["max_pl"] == pytest.approx((3.0 + 2.0) / 2)  # per room the longest, mean over rooms
    assert value["tdo_total"] == pytest.approx(15 + 30)  # per room the mean, summed
    assert value["mc"] == pytest.approx((5 + 9) / 45)
    assert value["stuck_share"] == pytest.approx(1 / 3)
    assert value["query_level"] == pytest.approx(1 / 3)  # over the three queries, pooled
    assert MEASURES["coverage"].format(0.4567) == "45.7" and MEASURES["mc"].format(0.31111) == "0.311"
    assert MEASURES["tdo_total"].summarize(recs) == pytest.approx(45.0)  # one evaluation: a bare total
    assert MEASURES["max_pl"].summarize(recs).over == "rooms"
    assert MEASURES["collisions"].higher_is_better is False


def test_a_table_on_the_terminal_shows_its_brackets_as_text():
    # rich would read "[bootstrap]" as a style tag and drop it from the header and the note
    from rich.console import Console

    from semx.evaluation.tables import Column, Table, to_rich

    t = Table("t", "Title [x]", [Column("a", "P(better) [bootstrap]"), Column("b", "B")],
              [{"a": "0.50 [0.40, 0.60]", "b": "[red]"}], note="P(better) [bootstrap]: see [docs].")
    for transpose in (False, True):
        con = Console(width=200, record=True)
        con.print(to_rich(t, transpose=transpose))
        text = " ".join(con.export_text().split())  # the caption wraps at the table's width
        assert "P(better) [bootstrap]" in text and "[red]" in text and "see [docs]." in text
        assert "Title [x]" in text
