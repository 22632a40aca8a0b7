"""Rule files are read strictly: a file that is not what export_rules writes is refused, naming the line and column."""

import json

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_friq import FiveRuleBase
from sb3_friq.rule_io import export_rules, import_rules, read_rules

BOX2 = spaces.Box(-1.0, 1.0, shape=(2,))
LABELS = [["N", "Z", "P"], ["N", "P"], ["L", "R"]]


def labelled_policy() -> FiveRuleBase:
    policy = FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=[[-1, 0, 1], [-1, 1]], labels=LABELS)
    policy.rule_q.copy_(th.arange(policy.n_rules, dtype=th.float64) / 7)
    return policy


@pytest.fixture
def exported(tmp_path):
    policy = labelled_policy()
    export_rules(policy, tmp_path / "rules.csv")
    export_rules(policy, tmp_path / "rules.json")
    return policy, tmp_path


def edited_csv(tmp_path, edit) -> str:
    lines = (tmp_path / "rules.csv").read_text().splitlines()
    path = tmp_path / "edited.csv"
    path.write_text("\n".join(edit(lines)) + "\n")
    return path


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda lines: [lines[0].replace("s1", "velocity"), *lines[1:]], r"columns must be s0, s1, \.\.\., action"),
        (lambda lines: [lines[0].replace(",q,", ",Q,"), *lines[1:]], "has no header"),
        (lambda lines: lines[1:], "has no header"),
        (lambda lines: [], "is empty"),
        (lambda lines: [lines[0]], "holds no rules"),
        (lambda lines: [lines[0] + ",comment", *(line + ",x" for line in lines[1:])], "no other columns than the labels"),
        (lambda lines: [lines[0], lines[1] + ",extra", *lines[2:]], r"line 2: 7 cells expected"),
        (lambda lines: [lines[0], lines[1].replace("-1.0", "minus one", 1), *lines[2:]], r"line 2, s0 must be a number"),
        (lambda lines: [lines[0], lines[1].replace("-1.0", "1e308", 1), *lines[2:]], r"rule 1 has observation dimension 0"),
        (lambda lines: [lines[0], "0.0,1.0,0.5,0.1,Z,P,0.5", *lines[2:]], "not one of the action cores"),
        (lambda lines: [lines[0], "0.0,1.0,1.0,nan,Z,P,R", *lines[2:]], r"line 2, q must be a finite number, got 'nan'"),
        (lambda lines: [lines[0], "nan,1.0,1.0,0.5,Z,P,R", *lines[2:]], r"line 2, s0 must be a finite number.*'don't care'"),
        (lambda lines: [lines[0], "0.0,1.0,,0.5,Z,P,R", *lines[2:]], r"line 2, action is empty: only a state antecedent"),
        (lambda lines: [lines[0], "0.0,1.0,1.0,,Z,P,R", *lines[2:]], r"line 2, q is empty"),
        (lambda lines: [lines[0].replace(",", ", "), *lines[1:]], "the header's names have spaces around them"),
        (lambda lines: [lines[0], "-1.0,-1.0,0.0,0.5,N,P,L", *lines[2:]], r"labelled \[.N., .P., .L.\], but"),
    ],
)
def test_a_csv_rule_file_that_export_rules_did_not_write_is_refused(exported, edit, match):
    _, tmp_path = exported
    fresh = labelled_policy()
    fresh.remove_rules([0])
    q, n = fresh.rule_q.clone(), fresh.n_rules
    with pytest.raises(ValueError, match=match):
        import_rules(fresh, edited_csv(tmp_path, edit))
    assert fresh.n_rules == n and th.equal(fresh.rule_q, q)  # all or nothing


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: {**d, "format": "rules"}, "not a rule file written by sb3_friq"),
        (lambda d: {**d, "version": 99}, "version 99"),
        (lambda d: {**d, "comment": "hi"}, r"unknown entries \['comment'\]"),
        (lambda d: {**d, "antecedents": ["x", "v", "action"]}, "columns must be"),
        (lambda d: {**d, "rules": [{**d["rules"][0], "weight": 1.0}]}, "optionally 'labels'"),
        (lambda d: {**d, "rules": [{**d["rules"][0], "antecedents": [0.0, 1.0]}]}, "needs 3 antecedents"),
        (lambda d: {**d, "rules": [{**d["rules"][0], "q": "high"}]}, "q must be a number"),
        (lambda d: {**d, "rules": [{**d["rules"][0], "q": True}]}, "q must be a number"),
        (lambda d: {**d, "rules": [{**d["rules"][0], "q": "1.5"}]}, "q must be a number, got '1.5'"),  # JSON numbers only
        (lambda d: {**d, "rules": [{**d["rules"][0], "q": 10**400}]}, "q must be a number within the float range"),
        (lambda d: {**d, "rules": [{**d["rules"][0], "q": None}]}, "q is empty"),
        (lambda d: {**d, "rules": [{**d["rules"][0], "antecedents": ["nan", 1.0, 0.0]}]}, "s0 must be a number, got 'nan'"),
        (lambda d: {**d, "rules": [{**d["rules"][0], "antecedents": [0.0, 1.0, None]}]}, "action is empty"),
        (lambda d: {**d, "rules": [{**d["rules"][0], "antecedents": [0.0, 1.0, 7.0]}]}, "not one of the action cores"),
        (lambda d: {**d, "rules": []}, "holds no rules"),
    ],
)
def test_a_json_rule_file_that_export_rules_did_not_write_is_refused(exported, edit, match):
    _, tmp_path = exported
    document = json.loads((tmp_path / "rules.json").read_text())
    (tmp_path / "edited.json").write_text(json.dumps(edit(document)))
    fresh = labelled_policy()
    q = fresh.rule_q.clone()
    with pytest.raises(ValueError, match=match):
        import_rules(fresh, tmp_path / "edited.json")
    assert th.equal(fresh.rule_q, q)


def test_unreadable_files_get_a_clear_error(tmp_path):
    (tmp_path / "binary.csv").write_bytes(b"\xff\xfe\x00\x01")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ValueError, match="not a CSV rule file"):
        read_rules(tmp_path / "binary.csv")
    with pytest.raises(ValueError, match="not a JSON rule file"):
        read_rules(tmp_path / "broken.json")
    with pytest.raises(FileNotFoundError):
        read_rules(tmp_path / "absent.csv")


def test_an_unlabelled_file_imports_into_a_labelled_policy_and_back(exported, tmp_path):
    policy, _ = exported
    plain = FiveRuleBase(BOX2, spaces.Discrete(2), state_cores=[[-1, 0, 1], [-1, 1]])
    import_rules(plain, tmp_path / "rules.csv")
    export_rules(plain, tmp_path / "plain.csv")
    assert read_rules(tmp_path / "plain.csv")["labels"] is None
    fresh = labelled_policy()
    fresh.rule_q.zero_()
    import_rules(fresh, tmp_path / "plain.csv")
    assert th.equal(fresh.rule_q, policy.rule_q)
    assert read_rules(tmp_path / "rules.json")["labels"][0] == ["N", "N", "L"]
    assert np.isnan(read_rules(tmp_path / "rules.csv")["points"]).sum() == 0
