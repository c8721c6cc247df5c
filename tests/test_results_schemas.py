"""The log's JSON Schemas declare every field a real job writes, and the MCAP files carry them."""

from __future__ import annotations

import copy
import json
from collections import defaultdict
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader
from test_agents_job import small_job

from slimebot.agents.job import run_job
from slimebot.runlog.format import AFTER_TRAINING, TOPIC_FIELDS, closed_segments, read_log_dir, topic_schema

REPO = Path(__file__).resolve().parents[1]


def closed(schema: dict) -> dict:
    """``schema`` with every object that does not say otherwise closed to undeclared keys."""
    schema = copy.deepcopy(schema)
    stack = [schema]
    while stack:
        node = stack.pop()
        if node.get("type") == "object" and "additionalProperties" not in node:
            node["additionalProperties"] = False
        stack.extend(v for v in node.get("properties", {}).values())
        stack.extend(v for v in (node.get("items"), node.get("additionalProperties")) if isinstance(v, dict))
    return schema


@pytest.fixture(scope="module")
def job_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("schemas") / "job"
    run_job(small_job(), out)  # 6,144 steps: episodes, evaluations, champions, increments, updates
    return out / "log"


def test_every_logged_message_validates_against_its_full_schema(job_log):
    by_topic = defaultdict(list)
    for record in read_log_dir(job_log):
        by_topic[record.topic].append(record.payload)
    assert set(by_topic) == set(TOPIC_FIELDS) - set(AFTER_TRAINING)  # every training topic was written: each schema checked
    for topic, payloads in by_topic.items():
        jsonschema.Draft202012Validator.check_schema(topic_schema(topic))
        strict = jsonschema.Draft202012Validator(closed(topic_schema(topic)))
        for payload in payloads:
            errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in strict.iter_errors(payload)]
            assert not errors, f"{topic}: {errors}"
    # the untyped parts of old: the SB3 values and /eval's extra fields are declared now
    assert "train/value_loss" in topic_schema("/ppo/update")["properties"]["values"]["properties"]
    assert {"scores", "mean_contacts", "champion_generation"} <= set(topic_schema("/eval")["properties"])


def test_each_segment_carries_the_schemas_for_mcap_tools(job_log):
    with open(closed_segments(job_log)[0], "rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == set(TOPIC_FIELDS)
    for topic, schema in schemas.items():
        assert schema.encoding == "jsonschema" and json.loads(schema.data) == topic_schema(topic)


def test_a_message_with_an_undeclared_field_fails_the_strict_check():
    strict = jsonschema.Draft202012Validator(closed(topic_schema("/eval")))
    message = {"step": 1, "depth": 0.0, "n_episodes": 1, "mean_length": 3.0, "std_length": 0.0,
               "mean_score": 0.0, "lengths": [3]}
    assert strict.is_valid(message)
    assert not strict.is_valid({**message, "surprise": 1})
    assert not strict.is_valid({**message, "lengths": [3.5]})


def test_the_foxglove_layout_plots_declared_fields_against_the_step():
    layout = json.loads((REPO / "docs" / "foxglove" / "training.json").read_text())
    plots = {key: panel for key, panel in layout["configById"].items() if key.startswith("Plot!")}
    assert plots
    paths = [series["value"] for panel in plots.values() for series in panel["paths"]]
    for path in paths + [panel["xAxisPath"]["value"] for panel in plots.values()]:
        topic, field = path.split(".", 1)
        assert field.split("[")[0] in topic_schema(topic)["properties"], path
    assert {"/eval.mean_length", "/eval.depth"} <= set(paths) and any("contacts" in p for p in paths)
    assert all(panel["xAxisVal"] == "custom" and panel["xAxisPath"]["value"].endswith(".step") for panel in plots.values())


def test_the_log_format_page_names_every_topic_and_field():
    page = (REPO / "docs" / "log-format.md").read_text()
    for topic in TOPIC_FIELDS:
        row = next(line for line in page.splitlines() if line.startswith(f"| `{topic}` |"))
        missing = [field for field in topic_schema(topic)["properties"] if f"`{field}" not in row]
        assert not missing, f"docs/log-format.md's {topic} row lacks {missing}"
