import numpy as np

from pbrl.preferences.language_prompts import load_prompt_template
from pbrl.preferences.scenarios import load_scenarios


def test_five_objectnav_scenarios():
    sc = load_scenarios("objectnav")
    assert [s.name for s in sc] == [
        "Urgent",
        "Energy Conservation",
        "New Home",
        "Post-Rearrangement",
        "Quiet Operation",
    ]
    for s in sc:
        assert s.expert_weights.shape == (5,) and np.isclose(s.expert_weights.sum(), 1)
        assert s.description and s.instruction
    # each scenario's weights stress what its description asks for
    by = {s.key: s.expert_weights for s in sc}
    obj = sc[0].objectives
    assert obj[int(np.argmax(by["urgent"]))] == "time_efficiency"
    assert obj[int(np.argmax(by["quiet_operation"]))] == "safety"
    assert obj[int(np.argmax(by["new_home"]))] == "house_exploration"


def test_fleenav_scenarios_carry_the_papers_weights():
    sc = {s.key: s for s in load_scenarios("fleenav")}
    np.testing.assert_allclose(sc["quiet_operation"].expert_weights, [0.0, 0.3, 0.7])
    np.testing.assert_allclose(sc["urgent"].expert_weights, [1.0, 0.0, 0.0])


def test_test_instructions_match_scenarios():
    tpl = load_prompt_template("objectnav")
    sc = {s.key: s for s in load_scenarios("objectnav")}
    assert len(tpl.test_instructions) == 6
    for key, text in tpl.test_instructions:
        if key is not None:
            assert sc[key].instruction == text
