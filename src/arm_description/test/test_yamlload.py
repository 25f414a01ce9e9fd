"""safe_yaml: yaml.safe_load's objects from the C parser, yaml.safe_load's messages for bad text."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from arm_description import yamlload
from arm_description.yamlload import safe_yaml

CONFIG = Path(yamlload.__file__).parent / "config"
SHIPPED = sorted(Path(__file__).parents[3].glob("src/*/config/*.yaml")) + sorted(CONFIG.glob("*.yaml"))

DOCS = [
    "a: 1\nb: [1.5, -2e3, .inf, -.inf, .nan]\nc: {d: null, e: ~, f: yes, g: 'yes', h: 0o17, i: 0x1f}\n",
    "- 2026-12-17\n- 2026-12-17T08:00:00Z\n- !!binary aGVsbG8=\n- 1_000\n- '001'\n- 1:20\n",
    "anchors: &x {k: [1, 2]}\nref: *x\nmerged: {<<: *x, z: 3}\n",
    "",
    "# only a comment\n",
    "text: |\n  two\n  lines\nfolded: >\n  one\n  line\n",
]


@pytest.mark.parametrize("text", DOCS + [p.read_text(encoding="utf-8") for p in SHIPPED],
                         ids=[f"doc{i}" for i in range(len(DOCS))] + [p.name for p in SHIPPED])
def test_the_same_objects_as_safe_load(text: str) -> None:
    want = yaml.safe_load(text)
    got = safe_yaml(text)
    assert repr(got) == repr(want)  # repr: NaN compares unequal to itself


@pytest.mark.parametrize("text", ["x: [1, \n", "a: b: c\n", "k: 'open\n", "- a\nb: c\n", "\t- tab\n",
                                  "!!python/object:os.system {}\n"])
def test_bad_text_raises_safe_loads_error_message(text: str) -> None:
    with pytest.raises(yaml.YAMLError) as want:
        yaml.safe_load(text)
    with pytest.raises(yaml.YAMLError) as got:
        safe_yaml(text)
    assert got.type is want.type and str(got.value) == str(want.value)


def test_the_c_parser_is_used_where_pyyaml_has_it() -> None:
    assert (yamlload._FAST is yaml.CSafeLoader) == bool(getattr(yaml, "__with_libyaml__", False))
    assert SHIPPED, "no shipped YAML file found to compare"
