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


def read_rules(path: str | pathlib.Path, file_format: str | None = None) -> dict[str, Any]:
    """
    Read a rule file written by :func:`export_rules`.

    :param path: ``.csv`` or ``.json`` file
    :param file_format: ``"csv"`` or ``"json"`` to override the suffix
    :return: ``{"points": [R, m] float64 (NaN: don't care), "q": [R] float64, "antecedents": column names}``
    """
    path = pathlib.Path(path)
    chosen = _format(path, file_format)
    if not path.is_file():
        raise FileNotFoundError(f"no rule file at {path}")
    try:
        if chosen == "json":
            document = json.loads(path.read_text())
            columns = list(document["antecedents"])
            points = [[math.nan if v is None else float(v) for v in rule["antecedents"]] for rule in document["rules"]]
            q = [float(rule["q"]) for rule in document["rules"]]
        else:
            with path.open(newline="") as file:
                reader = csv.reader(file)
                header = next(reader)
                columns = header[: header.index("q")]
                width = len(columns)
                records = [row for row in reader if row]
            points = [[math.nan if cell == "" else float(cell) for cell in row[:width]] for row in records]
            q = [float(row[width]) for row in records]
    except (KeyError, ValueError, TypeError, StopIteration, IndexError, json.JSONDecodeError) as error:
        raise ValueError(f"{path} is not a rule file written by sb3_friq.rule_io ({error!r})") from error
    if any(len(point) != len(columns) for point in points):
        raise ValueError(f"{path} is not a rule file written by sb3_friq.rule_io: rules need {len(columns)} antecedents each")
    return {"points": np.array(points, dtype=np.float64).reshape(len(q), -1), "q": np.array(q), "antecedents": columns}


def import_rules(policy: FiveRuleBase, path: str | pathlib.Path, file_format: str | None = None) -> None:
    """
    Replace the rules of ``policy`` by those in ``path`` (the cores, scaling and labels stay the policy's).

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
    policy.set_rules(th.as_tensor(rules["points"]), th.as_tensor(rules["q"]))
