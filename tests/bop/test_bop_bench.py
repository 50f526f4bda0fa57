"""The one-reference protocol on BOP datasets and ``coordar bench --bop`` end to end."""

import json

import numpy as np
import pytest

from coordar.bench.bop_cases import BopCaseSource, BopProtocol, plan_cases, spread
from coordar.bop.dataset import BopDataset
from coordar.bop.results import read_bop19_csv
from coordar_cli.main import main
from coordar.errors import InputError
from tests.bop._tiny import OBJ_ID, write_tiny


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_tiny(str(tmp_path_factory.mktemp("bop") / "tiny"))


def test_spread_keeps_first_and_last():
    assert spread(6, 1) == [0]
    assert spread(6, 3) == [0, 2, 5] or spread(6, 3) == [0, 3, 5]
    assert spread(6, 6) == list(range(6)) and spread(2, 5) == [0, 1] and spread(0, 3) == []


def test_one_reference_is_the_first_frame_and_the_rest_are_queries(tiny):
    ds = BopDataset(tiny.root)
    plans, skipped = plan_cases(ds, BopProtocol(refs=1, min_visib_fract=0.0))
    assert [p.query.key for p in plans] == [(s, i, 0) for s, i in
                                            [(1, 1), (1, 2), (2, 0), (2, 1), (2, 2)]]
    assert all(p.references[0].key == (1, 0, 0) and len(p.references) == 1 for p in plans)
    assert [p.case_id for p in plans] == list(range(5)) and skipped["below_min_visib"] == 0


def test_k_references_spread_over_the_sequence(tiny):
    ds = BopDataset(tiny.root)
    plans, _ = plan_cases(ds, BopProtocol(refs=3, min_visib_fract=0.0))
    refs = [a.key for a in plans[0].references]
    assert refs[0] == (1, 0, 0) and refs[-1] == (2, 2, 0) and len(refs) == 3
    assert len(plans) == 3 and not {p.query.key for p in plans} & set(refs)


def test_visibility_and_targets_filter_the_queries(tiny):
    ds = BopDataset(tiny.root)
    fracts = sorted(a.visib_fract for a in ds.annotations)
    cut = fracts[2] + 1e-9  # the two least visible instances and this one are left out
    plans, skipped = plan_cases(ds, BopProtocol(min_visib_fract=cut))
    assert skipped["below_min_visib"] == 3 and len(plans) == 2
    assert all(p.query.visib_fract >= cut and p.references[0].visib_fract >= cut for p in plans)
    with pytest.raises(InputError, match="no case for the protocol"):
        BopCaseSource(ds, BopProtocol(min_visib_fract=1.0))


def test_cases_carry_metres_masks_and_the_true_pose(tiny):
    ds = BopDataset(tiny.root)
    source = BopCaseSource(ds, BopProtocol(refs=2, min_visib_fract=0.0, visible_masks=False))
    case = source.get(source.case_ids[0])
    q = source.plans[case.case_id].query
    np.testing.assert_array_equal(case.query.mask, tiny.mask[(q.scene_id, q.im_id)])  # full
    np.testing.assert_allclose(case.T_cam_obj_gt, tiny.poses[(q.scene_id, q.im_id)], atol=1e-12)
    np.testing.assert_allclose(case.references[0].T_cam_obj, tiny.poses[(1, 0)], atol=1e-12)
    assert case.query.T_cam_obj is None and case.k == 2 and case.single_ref_index == 0
    assert 0.1 < case.diameter_m < 0.2 and case.model_points.shape == (2048, 3)
    assert float(np.median(case.query.depth[case.query.depth > 0])) < 1.0  # metres
    assert case.meta["obj_id"] == OBJ_ID and case.object_name == "obj_000005"


def test_bench_on_a_bop_folder_writes_the_tables_and_bop19_csvs(tiny, tmp_path):
    out = tmp_path / "run"
    argv = ["bench", "--bop", tiny.root, "--methods", "gt-roc", "--refs", "2",
            "--min-visib", "0", "--out", str(out), "--gallery", "1"]
    assert main(argv) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["protocol"]["refs"] == 2 and data["config"]["pairs"] == 4
    single = next(r for r in data["rows"] if r["refs"] == 1)
    assert single["n"] == 4 and single["add_01d"] == 100.0  # the true ROC: the true pose
    assert (out / "results.md").stat().st_size > 0 and (out / "worst_cases.png").is_file()
    csvs = sorted(p.name for p in (out / "bop19").iterdir())
    assert "gt-roc-k1_tiny-test.csv" in csvs and "gt-roc-k2-oracle_tiny-test.csv" in csvs
    ests = read_bop19_csv(str(out / "bop19" / "gt-roc-k1_tiny-test.csv"))
    records = [json.loads(line) for line in (out / "cases.jsonl").read_text().splitlines()]
    rec = {r["case_id"]: r for r in records if r["refs"] == 1}
    assert len(ests) == 4
    ds = BopDataset(tiny.root)
    plans, _ = plan_cases(ds, BopProtocol(refs=2, min_visib_fract=0.0))
    for est, plan in zip(ests, plans):
        assert (est.scene_id, est.im_id, est.obj_id) == (plan.query.scene_id, plan.query.im_id,
                                                         OBJ_ID)
        np.testing.assert_allclose(est.T_cam_model, rec[plan.case_id]["T_est"], atol=1e-12)
        assert est.time_s == pytest.approx(rec[plan.case_id]["ms"] / 1e3)  # one per image


def test_bench_needs_objects_or_bop(tmp_path, capsys):
    assert main(["bench", "--out", str(tmp_path), "--methods", "gt-roc"]) == 2
    assert "--objects" in capsys.readouterr().err
