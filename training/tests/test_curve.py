"""The training-curve chart chains a warm-restarted run onto its parent and draws a PNG."""

import json

from PIL import Image

from npt_train import curve


def write_run(d, rows, init=None):
    d.mkdir()
    (d / "args.json").write_text(json.dumps({"init": init}))
    lines = ["step,elapsed_s,samples_per_s,loss,rec,edge,lr,val_pmd_e4"]
    lines += [f"{s},{t},1,1,1,1,1,{v}" for s, t, v in rows]
    (d / "log.csv").write_text("\n".join(lines) + "\n")


def test_restart_continues_parent(tmp_path):
    write_run(tmp_path / "a", [(50, 10.0, ""), (100, 20.0, 300.0), (150, 30.0, "")])
    write_run(tmp_path / "b", [(100, 5.0, 120.0)], init="elsewhere/a/checkpoint.pt")
    series = curve.chained([tmp_path / "a", tmp_path / "b"])
    assert series[0] == ("a", [(100, 20.0, 300.0)])
    # b starts where a's log ends (step 150, 30 s), not at a's last validation row.
    assert series[1] == ("b", [(250, 35.0, 120.0)])
    out = tmp_path / "c.png"
    assert curve.main([str(tmp_path / "a"), str(tmp_path / "b"), "-o", str(out)]) == 0
    assert Image.open(out).size == (900, 500)


def test_a_restart_of_a_restart_continues_from_where_its_parent_ended_on_the_shared_axis(tmp_path):
    write_run(tmp_path / "a", [(100, 20.0, 300.0)])
    write_run(tmp_path / "b", [(50, 5.0, 120.0)], init="x/a/checkpoint.pt")
    write_run(tmp_path / "c", [(10, 1.0, 90.0)], init="x/b/checkpoint.pt")
    series = curve.chained([tmp_path / "a", tmp_path / "b", tmp_path / "c"])
    # b ends at 100 + 50 = 150 steps, 25 s on the shared axis; c continues from there.
    assert series[2] == ("c", [(160, 26.0, 90.0)])
