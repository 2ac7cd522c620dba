"""`caiman schema`: the spec tables generated from the pydantic models, and docs/schema.md in sync."""

from __future__ import annotations

from pathlib import Path

import pytest

from caiman import schema
from caiman.spec import TaskSpec

DOC = Path(__file__).resolve().parents[1] / "docs" / "schema.md"


def test_the_committed_schema_doc_matches_the_models() -> None:
    assert DOC.read_text() == schema.document(), "regenerate: caiman schema --markdown > docs/schema.md"


@pytest.mark.parametrize("name", sorted(schema.SCHEMAS))
def test_every_field_is_listed_once_with_a_meaning(name: str) -> None:
    rows = schema.rows(schema.SCHEMAS[name])
    paths = [r.path for r in rows]
    assert len(paths) == len(set(paths))
    assert [p for p in paths if "." not in p and "[" not in p] == list(schema.SCHEMAS[name].model_fields)
    assert [r.path for r in rows if not r.description] == []


def test_rows_carry_types_defaults_and_bounds() -> None:
    rows = {r.path: r for r in schema.rows(TaskSpec)}
    assert rows["object.mass"].type == "float" and rows["object.mass"].allowed == "> 0"
    assert rows["object.mass"].default == "required"
    assert rows["object.kind"].type == "box | cart"
    assert rows["object.size"].allowed == "each > 0"
    assert rows["hl_dt"].default == "0.2"
    assert rows["arena"].default == "null" and "arena.x" in rows
    assert "target[kind=area].y" in rows and "target[kind=fixed].xy" in rows
    train = {r.path: r for r in schema.rows(schema.SCHEMAS["train"])}
    assert train["ppo.gamma"].allowed == "> 0; <= 1"
    assert train["num_envs"].allowed == "> 0; <= 1048576"
    assert train["policy.actor_hidden_dims"].allowed.startswith("at most 16 items")


def test_text_and_markdown_name_every_field() -> None:
    text, md = schema.text("method"), schema.markdown("method")
    for r in schema.rows(schema.SCHEMAS["method"]):
        assert f"{r.path}  [" in text and f"`{r.path}`" in md
