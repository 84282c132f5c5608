"""Numbers that can exist: every JSON under results/ is strict JSON (RFC 8259: no NaN, no Infinity), and every
interval on a rate lies in [0, 1]; singlib's writer turns a NaN into null with the reason beside it, and its reader
turns it back."""

import json
import math
from pathlib import Path

import pytest

from singlib.files import NULL_REASON_SUFFIX, atomic_write_json, json_text, read_json, restore_missing

ROOT = Path(__file__).resolve().parents[1]
RECORDS = sorted((ROOT / "results").rglob("*.json"))

RATE_INTERVALS = ("success_ci", "success_ci_code", "success_seed_ci", "fell_ci")
"""The keys whose value is a 95 % interval of a rate (a fraction of episodes)."""


def strict_load(path: Path):
    def refuse(constant):
        raise ValueError(f"{path.relative_to(ROOT)}: {constant} is not JSON")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def walk(value, where=""):
    """(path, key, value) of every dict entry, recursively."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield where, key, item
            yield from walk(item, f"{where}/{key}")
    elif isinstance(value, list):
        for k, item in enumerate(value):
            yield from walk(item, f"{where}[{k}]")


def test_there_are_records_to_check():
    assert len(RECORDS) > 50, "results/ should hold the committed runs' JSON records"


@pytest.mark.parametrize("path", RECORDS, ids=lambda p: str(p.relative_to(ROOT / "results")))
def test_every_record_is_strict_json_with_rate_intervals_in_0_1(path):
    record = strict_load(path)
    for where, key, value in walk(record):
        if key in RATE_INTERVALS and value is not None:
            assert isinstance(value, list) and len(value) == 2, f"{path.name}{where}/{key}: {value!r}"
            if value == [None, None]:
                assert key + NULL_REASON_SUFFIX in _parent(record, where), f"{path.name}{where}/{key}: no reason"
                continue
            low, high = value
            assert 0 <= low <= high <= 1, f"{path.name}{where}/{key} = {value}: not an interval on a rate"


def _parent(record, where):
    node = record
    for part in filter(None, where.replace("[", "/[").split("/")):
        node = node[int(part[1:-1])] if part.startswith("[") else node[part]
    return node


def test_a_nan_is_written_as_null_with_its_reason_and_read_back(tmp_path):
    value = {"p_seeds": math.nan, "success_seed_ci": [math.nan, math.nan], "rows": [{"std_pushes": math.inf}],
             "fine": 0.5, "nested": {"mean_pushes": math.nan}}
    text = json_text(value)
    parsed = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} written"))
    assert parsed["p_seeds"] is None and "seeds" in parsed["p_seeds" + NULL_REASON_SUFFIX]
    assert parsed["success_seed_ci"] == [None, None] and parsed["success_seed_ci" + NULL_REASON_SUFFIX]
    assert parsed["rows"][0]["std_pushes"] is None and parsed["nested"]["mean_pushes" + NULL_REASON_SUFFIX]
    back = restore_missing(parsed)
    assert math.isnan(back["p_seeds"]) and all(math.isnan(v) for v in back["success_seed_ci"])
    assert math.isnan(back["rows"][0]["std_pushes"]) and back["fine"] == 0.5
    assert not any(key.endswith(NULL_REASON_SUFFIX) for _, key, _ in walk(back))
    atomic_write_json(tmp_path / "r.json", value, digest=True)
    again = read_json(tmp_path / "r.json", "a record")
    assert math.isnan(again["nested"]["mean_pushes"]) and again["fine"] == 0.5


def test_a_real_null_stays_null():
    """A None that was a None (no reason beside it) is not turned into NaN."""
    assert restore_missing(json.loads(json_text({"model": None, "rate": 0.9}))) == {"model": None, "rate": 0.9}
