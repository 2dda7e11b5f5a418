from __future__ import annotations

from pathlib import Path

from choreocam.data.check import CheckReport


def test_report_verdict_and_summary():
    r = CheckReport("dcm", Path("/d"), counts={"pieces": 3})
    assert r.ok and "usable" in r.summary() and "pieces: 3" in r.summary()
    r.warn("extra file x.txt")
    assert r.ok
    for i in range(25):
        r.error(f"c{i}.json: bad")
    text = r.summary(limit=5)
    assert not r.ok and "NOT usable: 25 error(s)" in text and "and 20 more errors" in text
    assert r.to_dict()["ok"] is False and len(r.to_dict()["errors"]) == 25
