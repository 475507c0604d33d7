"""Results folders: plain JSON (no pickle), PNG figures, index.html, atomic writes."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drake_coop.report import (atomic_write_bytes, dumps, format_summary, from_jsonable_float, new_figure,
                               read_results, to_jsonable, write_results)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class _Point:
    x: float
    tag: str


def _figure():
    fig = new_figure(3, 2)
    ax = fig.add_subplot(111)
    ax.plot([0, 1, 2], [1, 0, 1])
    return fig


def test_to_jsonable_converts_numpy_and_non_finite():
    doc = to_jsonable({"arr": np.array([[1.0, np.nan], [np.inf, -np.inf]]), "i": np.int32(4),
                       "f": np.float64(0.5), "b": np.bool_(True), "t": (1, 2), "p": _Point(1.5, "a"),
                       "c": 1 + 2j, 3: "int key", "ints": np.arange(3)})
    assert doc == {"arr": [[1.0, None], ["inf", "-inf"]], "i": 4, "f": 0.5, "b": True, "t": [1, 2],
                   "p": {"x": 1.5, "tag": "a"}, "c": {"re": 1.0, "im": 2.0}, "3": "int key", "ints": [0, 1, 2]}
    assert type(doc["i"]) is int and type(doc["f"]) is float and type(doc["b"]) is bool
    json.dumps(doc, allow_nan=False)


def test_to_jsonable_rejects_unknown_objects_with_their_place():
    with pytest.raises(TypeError, match=r"results\['x'\]\[1\]"):
        to_jsonable({"x": [1, object()]})


def test_from_jsonable_float_inverts():
    assert math.isnan(from_jsonable_float(None))
    assert from_jsonable_float("inf") == math.inf and from_jsonable_float("-inf") == -math.inf
    assert from_jsonable_float(2) == 2.0


@settings(max_examples=60, deadline=None)
@given(st.recursive(st.floats(allow_nan=True, allow_infinity=True) | st.integers() | st.text(max_size=5)
                    | st.booleans() | st.none(),
                    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4),
                    max_leaves=20))
def test_dumps_is_always_strict_json(value):
    text = dumps({"v": value})

    def literal(name):  # json.loads calls this only for the bare literals NaN, Infinity, -Infinity
        raise AssertionError(f"non-strict JSON literal {name} in {text!r}")

    json.loads(text, parse_constant=literal)  # strings such as "NaN" (a key) are fine


def test_write_results_writes_json_png_and_index(tmp_path):
    out = tmp_path / "run"
    results = {"sweep": {"a": np.linspace(0, 1, 3), "gamma": np.array([2.0, np.nan, np.inf])},
               "a_min": np.float64(0.25)}
    folder = write_results(out, results, {"gamma_vs_a": _figure(), "other.png": _figure()},
                           summary={"a_min": 0.25, "n": 3}, title="T <&>", description="d")
    assert sorted(p.name for p in out.iterdir()) == [".drake-coop-manifest.json", "gamma_vs_a.png", "index.html",
                                                     "other.png", "results.json"]
    manifest = json.loads((out / ".drake-coop-manifest.json").read_text())
    assert sorted(manifest["files"]) == ["gamma_vs_a.png", "index.html", "other.png", "results.json"]
    doc = json.loads(folder.results_json.read_text())
    assert doc["sweep"] == {"a": [0.0, 0.5, 1.0], "gamma": [2.0, None, "inf"]}
    assert doc["a_min"] == 0.25 and doc["summary"] == {"a_min": 0.25, "n": 3} and doc["title"] == "T <&>"
    assert doc["figures"] == ["gamma_vs_a.png", "other.png"]
    with open(folder.results_json) as fh:  # json.load round trip
        assert json.load(fh) == doc
    for name in ("gamma_vs_a.png", "other.png"):
        data = (out / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 1000
    html = folder.index_html.read_text()
    assert html.startswith("<!DOCTYPE html>") and "T &lt;&amp;&gt;" in html
    assert '<img src="gamma_vs_a.png"' in html and '<img src="other.png"' in html
    assert "<th>a_min</th>" in html and "0.25" in html and 'href="results.json"' in html
    assert read_results(out) == doc and read_results(folder.results_json) == doc
    assert "a_min" in format_summary(doc) and format_summary(doc).splitlines()[0] == "T <&>"


def test_rewrite_replaces_files_and_leaves_no_temporaries(tmp_path):
    write_results(tmp_path, {"x": 1}, {"f": _figure()}, {"x": 1})
    write_results(tmp_path, {"x": 2}, {"f": _figure()}, {"x": 2})
    assert read_results(tmp_path)["x"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == [".drake-coop-manifest.json", "f.png", "index.html",
                                                          "results.json"]


def test_reserved_keys_and_bad_figure_names(tmp_path):
    with pytest.raises(ValueError, match="reserved"):
        write_results(tmp_path, {"summary": 1})
    with pytest.raises(ValueError, match="plain file name"):
        write_results(tmp_path, {}, {"../escape": _figure()})


def test_failed_write_keeps_old_file_and_removes_temporary(tmp_path):
    target = atomic_write_bytes(tmp_path / "a.txt", b"old")
    with pytest.raises(TypeError):
        atomic_write_bytes(target, "not bytes")  # fails while writing the temporary file
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_unconvertible_results_write_nothing(tmp_path):
    with pytest.raises(TypeError):
        write_results(tmp_path, {"x": object()}, {"f": _figure()})
    assert list(tmp_path.iterdir()) == []


def test_read_results_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_results(tmp_path)
    (tmp_path / "results.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a valid results file"):
        read_results(tmp_path)


def test_rerun_removes_the_old_run_s_files_only(tmp_path):
    write_results(tmp_path, {"x": 1}, {"a": _figure(), "b": _figure()}, {"x": 1}, extra_files=["rec.html"])
    (tmp_path / "rec.html").write_text("recording")  # written by the study itself, declared above
    (tmp_path / "checkpoint.json").write_text("{}")
    (tmp_path / "mine.png").write_bytes(b"user's")
    write_results(tmp_path, {"x": 2}, {"b": _figure()}, {"x": 2})
    assert sorted(p.name for p in tmp_path.iterdir()) == [".drake-coop-manifest.json", "b.png", "checkpoint.json",
                                                          "index.html", "mine.png", "results.json"]
    assert read_results(tmp_path)["figures"] == ["b.png"]


def test_rerun_into_a_folder_without_manifest_uses_its_figures_list(tmp_path):
    write_results(tmp_path, {"x": 1}, {"old": _figure()}, {"x": 1})
    (tmp_path / ".drake-coop-manifest.json").unlink()  # as written by an earlier version
    doc = json.loads((tmp_path / "results.json").read_text())
    doc["figures"] += ["../outside.png", "notes.txt"]  # never followed out of the folder, only .png
    (tmp_path / "results.json").write_text(json.dumps(doc))
    (tmp_path / "notes.txt").write_text("kept")
    write_results(tmp_path, {"x": 2}, {"new": _figure()}, {"x": 2})
    assert sorted(p.name for p in tmp_path.iterdir()) == [".drake-coop-manifest.json", "index.html", "new.png",
                                                          "notes.txt", "results.json"]


def test_extra_files_must_be_plain_names(tmp_path):
    with pytest.raises(ValueError, match="plain file names"):
        write_results(tmp_path, {}, extra_files=["../x.html"])


@pytest.mark.parametrize("doc, word", [({"summary": [1]}, "summary"), ({"title": 3}, "title"),
                                       ({"figures": "a.png"}, "figures"), ({"figures": [None]}, "figures")])
def test_read_results_refuses_a_wrong_shape(tmp_path, doc, word):
    (tmp_path / "results.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=f"'{word}' must be"):
        read_results(tmp_path)
