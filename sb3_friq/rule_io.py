"""
Export and import rule bases as CSV or JSON: antecedents (state variables, then the action), consequent and,
when the rule base has them, linguistic labels. A "don't care" antecedent is written as an empty CSV cell or a
JSON ``null`` (NaN in memory). Files are written atomically (a temporary file renamed into place).
"""

from __future__ import annotations

import csv
import io
import json
import math
import pathlib
import reprlib
from typing import Any

import numpy as np
import torch as th

from sb3_friq.persistence import atomic_save
from sb3_friq.policies import FiveRuleBase

FORMAT_VERSION = 1


def _column_names(policy: FiveRuleBase) -> list[str]:
    return [f"s{n}" for n in range(policy.n_state_dims)] + ["action"]


def _format(path: pathlib.Path, file_format: str | None) -> str:
    chosen = file_format or path.suffix.lower().lstrip(".")
    if chosen not in ("csv", "json"):
        raise ValueError(f"rule files are .csv or .json (or pass file_format='csv' / 'json'), got {path.name!r}")
    return chosen


def export_rules(policy: FiveRuleBase, path: str | pathlib.Path, file_format: str | None = None) -> None:
    """
    Write every rule of ``policy`` to ``path``.

    :param policy: the rule base
    :param path: ``.csv`` or ``.json`` file
    :param file_format: ``"csv"`` or ``"json"`` to override the suffix
    """
    path = pathlib.Path(path)
    chosen = _format(path, file_format)
    columns = _column_names(policy)
    rows = policy.rules_table()
    if chosen == "json":
        document = {
            "format": "sb3_friq rule base",
            "version": FORMAT_VERSION,
            "antecedents": columns,
            "rules": [
                {
                    "antecedents": [None if math.isnan(v) else v for v in row["antecedents"]],
                    "q": row["q"],
                    **({"labels": list(row["labels"])} if "labels" in row else {}),
                }
                for row in rows
            ],
        }
        text = json.dumps(document, indent=1) + "\n"
    else:
        buffer = io.StringIO()
        writer = csv.writer(buffer)
        labelled = policy.labels is not None
        writer.writerow([*columns, "q", *([f"label_{c}" for c in columns] if labelled else [])])
        for row in rows:
            values = ["" if math.isnan(v) else repr(v) for v in row["antecedents"]]
            writer.writerow([*values, repr(row["q"]), *(row["labels"] if labelled else [])])
        text = buffer.getvalue()

    def write(file: io.BufferedIOBase) -> None:
        file.write(text.encode())

    atomic_save(path, write)


def _number(cell: Any, where: str, dont_care: bool = True, text: bool = True) -> float:
    """
    One antecedent or consequent of a rule file: a finite number, or (``None`` / an empty cell, where ``dont_care``)
    NaN, a "don't care".

    :param dont_care: whether this cell may be "don't care" (a state antecedent; not the action nor q)
    :param text: whether numbers come as text (a CSV cell), not as JSON numbers
    """
    if cell is None or cell == "":
        if dont_care:
            return math.nan
        raise ValueError(f"{where} is empty: only a state antecedent may be 'don't care' (an empty cell or null)")
    if isinstance(cell, bool) or not isinstance(cell, (str, int, float) if text else (int, float)):
        raise ValueError(f"{where} must be a number, got {cell!r}")
    try:
        value = float(cell)
    except (ValueError, OverflowError) as error:
        raise ValueError(f"{where} must be a number within the float range, got {reprlib.repr(cell)}") from error
    if not math.isfinite(value):
        # "nan" is not "don't care" (that is an empty cell or null), and no rule holds an infinite value.
        raise ValueError(f"{where} must be a finite number, got {cell!r} (an empty cell or null means 'don't care')")
    return value


def _check_columns(columns: list[str], where: str) -> None:
    expected = [f"s{n}" for n in range(len(columns) - 1)] + ["action"]
    if not columns or columns != expected:
        raise ValueError(
            f"{where}: the antecedent columns must be s0, s1, ..., action (as export_rules writes them), got {columns}"
        )


def _read_json(path: pathlib.Path) -> tuple[list[str], list[list[float]], list[float], list[list[str]] | None]:
    try:
        document = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path} is not a JSON rule file: {error}") from error
    if not isinstance(document, dict) or document.get("format") != "sb3_friq rule base":
        raise ValueError(f"{path} is not a rule file written by sb3_friq.rule_io (no 'format': 'sb3_friq rule base')")
    if document.get("version") != FORMAT_VERSION:
        raise ValueError(f"{path} has rule-file version {document.get('version')!r}; this sb3_friq reads {FORMAT_VERSION}")
    unknown = sorted(set(document) - {"format", "version", "antecedents", "rules"})
    if unknown:
        raise ValueError(f"{path} has unknown entries {unknown}")
    columns, rules = document.get("antecedents"), document.get("rules")
    if not isinstance(columns, list) or not isinstance(rules, list):
        raise ValueError(f"{path} needs 'antecedents' (column names) and 'rules' (a list)")
    _check_columns(columns, str(path))
    points, q, labels = [], [], []
    for k, rule in enumerate(rules, start=1):
        where = f"{path}, rule {k}"
        if not isinstance(rule, dict) or not {"antecedents", "q"} <= set(rule) <= {"antecedents", "q", "labels"}:
            raise ValueError(f"{where} must have 'antecedents', 'q' and optionally 'labels', got {rule!r}")
        values = rule["antecedents"]
        if not isinstance(values, list) or len(values) != len(columns):
            raise ValueError(f"{where} needs {len(columns)} antecedents ({', '.join(columns)}), got {values!r}")
        points.append([_number(v, f"{where}, {c}", c != "action", text=False) for v, c in zip(values, columns)])
        q.append(_number(rule["q"], f"{where}, q", dont_care=False, text=False))
        labels.append(rule.get("labels"))
    labelled = [entry is not None for entry in labels]
    if any(labelled) and not all(labelled):
        raise ValueError(f"{path}: either every rule has labels or none has")
    return columns, points, q, labels if all(labelled) and labels else None


def _read_csv(path: pathlib.Path) -> tuple[list[str], list[list[float]], list[float], list[list[str]] | None]:
    try:
        with path.open(newline="") as file:
            rows = [row for row in csv.reader(file) if row]
    except (UnicodeDecodeError, csv.Error) as error:
        raise ValueError(f"{path} is not a CSV rule file: {error}") from error
    if not rows:
        raise ValueError(f"{path} is empty: a rule file starts with the header s0, ..., action, q")
    header = rows[0]
    if any(cell != cell.strip() for cell in header):
        raise ValueError(f"{path}: the header's names have spaces around them ({header}); write s0,s1,...,action,q")
    if "q" not in header:
        raise ValueError(
            f"{path} has no header: its first line must be s0, ..., action, q (then label_... columns), got {header}"
        )
    width = header.index("q")
    columns = header[:width]
    _check_columns(columns, str(path))
    label_columns = header[width + 1 :]
    if label_columns and label_columns != [f"label_{c}" for c in columns]:
        raise ValueError(
            f"{path}: after q the header has {label_columns}; a rule file has no other columns than the labels "
            f"{[f'label_{c}' for c in columns]}"
        )
    points, q, labels = [], [], []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}, line {line}: {len(header)} cells expected (as in the header), got {len(row)}")
        points.append([_number(cell, f"{path}, line {line}, {c}", c != "action") for cell, c in zip(row[:width], columns)])
        q.append(_number(row[width], f"{path}, line {line}, q", dont_care=False))
        labels.append(row[width + 1 :])
    return columns, points, q, labels if label_columns else None


def read_rules(path: str | pathlib.Path, file_format: str | None = None) -> dict[str, Any]:
    """
    Read a rule file written by :func:`export_rules`, checking it strictly: the header (CSV) or the document's keys
    (JSON), one number per antecedent and consequent (empty / ``null``: "don't care"), nothing else.

    :param path: ``.csv`` or ``.json`` file
    :param file_format: ``"csv"`` or ``"json"`` to override the suffix
    :return: ``{"points": [R, m] float64 (NaN: don't care), "q": [R] float64, "antecedents": column names,
        "labels": one list per rule, or None}``
    :raises ValueError: naming the line (or rule) and the column of the first problem
    """
    path = pathlib.Path(path)
    chosen = _format(path, file_format)
    if not path.is_file():
        raise FileNotFoundError(f"no rule file at {path}")
    columns, points, q, labels = _read_json(path) if chosen == "json" else _read_csv(path)
    if not q:
        raise ValueError(f"{path} holds no rules (a rule base needs at least one)")
    q_array = np.array(q, dtype=np.float64)
    if not np.isfinite(q_array).all():
        k = int(np.argmax(~np.isfinite(q_array)))
        raise ValueError(f"{path}: rule {k + 1} has the consequent {q[k]!r}; consequents must be finite")
    return {
        "points": np.array(points, dtype=np.float64).reshape(len(q), len(columns)),
        "q": q_array,
        "antecedents": columns,
        "labels": labels,
    }


def import_rules(policy: FiveRuleBase, path: str | pathlib.Path, file_format: str | None = None) -> None:
    """
    Replace the rules of ``policy`` by those in ``path``, all or nothing (the cores, scaling and labels stay the
    policy's): the file must have the policy's antecedents, every rule must fit its cores (actions on action cores,
    states within the outermost cores, see :meth:`FiveRuleBase.set_rules`), and labels in the file must be the
    policy's names for those values.

    :param policy: the rule base to fill; its number of antecedents must match the file
    :param path: ``.csv`` or ``.json`` file
    :param file_format: ``"csv"`` or ``"json"`` to override the suffix
    """
    rules = read_rules(path, file_format)
    if len(rules["antecedents"]) != policy.n_antecedents:
        raise ValueError(
            f"{path} has rules over {len(rules['antecedents'])} antecedents {rules['antecedents']}, the policy has "
            f"{policy.n_antecedents} ({policy.n_state_dims} state dimensions + the action)"
        )
    try:
        policy.checked_state_dict({"rule_points": rules["points"], "rule_q": rules["q"]})
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from error
    if rules["labels"] is not None and policy.labels is not None:
        for k, (point, given) in enumerate(zip(rules["points"], rules["labels"]), start=1):
            expected = policy._antecedent_labels(point)
            if list(given) != list(expected or []):
                raise ValueError(
                    f"{path}: rule {k} is labelled {list(given)}, but this rule base calls those values {expected}: the "
                    "file belongs to a rule base with other labels or cores"
                )
    policy.set_rules(th.as_tensor(rules["points"]), th.as_tensor(rules["q"]))
