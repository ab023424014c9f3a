"""Every command is a Hydra app (pbrl/commands): ``--cfg job`` prints its composed config, ``-m`` runs a
multirun with one output dir per job, and a run's Hydra record lands in the command's output folder."""

import json

import pytest

from pbrl.cli import COMMANDS, main


@pytest.mark.parametrize("cmd", sorted(COMMANDS))
def test_cfg_job_prints_the_composed_config(cmd, capsys):
    assert main([cmd, "--cfg", "job"]) == 0
    printed = capsys.readouterr().out
    assert "torch_threads:" in printed and not printed.startswith("hydra:") and "\nhydra:" not in printed


SYNTHETIC = ["method=pairwise", "comparisons.rollouts=synthetic", "scenario=urgent", "comparisons.num_particles=200"]


def test_a_run_writes_its_hydra_record_beside_the_output(tmp_path, capsys):
    out = tmp_path / "infer" / "w.json"
    assert main(["infer", *SYNTHETIC, "comparisons.num_queries=5", f"out={out}"]) == 0
    assert json.loads(capsys.readouterr().out)["written_to"] == str(out)
    assert (tmp_path / "infer" / ".hydra" / "config.yaml").is_file() and (tmp_path / "infer" / "infer.log").is_file()


def test_multirun_gives_each_job_its_output_dir(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    argv = ["infer", "-m", *SYNTHETIC, "comparisons.num_queries=5,10", "out=${hydra:runtime.output_dir}/w.json"]
    assert main([*argv, f"hydra.sweep.dir={sweep}"]) == 0
    capsys.readouterr()
    for i, n in enumerate((5, 10)):
        assert len(json.loads((sweep / str(i) / "w.json").read_text())["w"]) == 5
        assert f"comparisons.num_queries={n}" in (sweep / str(i) / ".hydra" / "overrides.yaml").read_text()


def test_a_user_error_leaves_no_run_dir(tmp_path):
    with pytest.raises(ValueError, match="unknown house preset"):
        main(["render-house", "house.preset=nope", f"out_dir={tmp_path / 'tour'}"])
    assert not (tmp_path / "tour").exists()
