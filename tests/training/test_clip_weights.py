"""The paper presets never train on a random CLIP silently: the RN50 weights are required, and
``weights=random`` must be said (and is warned about)."""

import pytest

from pbrl.cli import command_line
from pbrl.training.config import check_clip_weights


@pytest.mark.parametrize("preset", ["paper_procthor_objectnav", "paper_robothor_fleenav"])
def test_paper_preset_without_clip_weights_stops_before_anything_runs(preset, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("PBRL_DEBUG", raising=False)
    assert command_line(["train", f"experiment={preset}", f"hydra.run.dir={tmp_path / 'run'}", "device=cpu"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "model.visual_encoder.weights is required for clip_rn50" in err[0]
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_random_weights_only_when_said():
    c = {"model": {"visual_encoder": {"name": "clip_rn50", "weights": "random"}}}
    with pytest.warns(UserWarning, match="randomly initialised"):
        check_clip_weights(c)
    assert c["model"]["visual_encoder"]["weights"] is None  # the encoder's random init
    for missing in (None, "???", ""):
        with pytest.raises(ValueError, match="weights=random"):
            check_clip_weights({"model": {"visual_encoder": {"name": "clip_rn50", "weights": missing}}})
    path = {"model": {"visual_encoder": {"name": "clip_rn50", "weights": "/models/RN50.pt"}}}
    check_clip_weights(path)
    assert path["model"]["visual_encoder"]["weights"] == "/models/RN50.pt"
    check_clip_weights({"model": {"visual_encoder": {"name": "small_cnn"}}})  # other encoders: nothing to say
