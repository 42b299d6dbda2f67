import json

from npt_train import choice_rules


def cand(name, pmd, fit):
    return {"candidate": name, "pmd_e4": pmd, "fit_m": fit, "edge_distortion": 0.05}


def test_margin_rule_leaves_the_network_only_for_a_clear_gap(tmp_path):
    lines = [
        # Learned 1.2x closer: below the 1.3 margin, the network stays.
        {"set": "seen", "candidates": [cand("refined", 10.0, 0.072), cand("learned", 20.0, 0.060),
                                       cand("learned_network_guess", 30.0, 0.065)]},
        # The guess 1.5x closer: taken.
        {"set": "wide_unseen", "candidates": [cand("refined", 90.0, 0.105), cand("learned", 50.0, 0.080),
                                              cand("learned_network_guess", 40.0, 0.070)]},
    ]
    pick = choice_rules.margin_rule("fit_m", 1.3)
    assert [pick(line["candidates"])["candidate"] for line in lines] == ["refined", "learned_network_guess"]
    pmd, _, taken = choice_rules.score(lines, pick)
    assert pmd[0] == 10.0 and pmd[2] == 40.0
    assert taken == {"refined": 1, "learned_network_guess": 1}
    path = tmp_path / "pairs.jsonl"
    path.write_text("".join(json.dumps(line) + "\n" for line in lines))
    choice_rules.main([str(path), "--json"])
