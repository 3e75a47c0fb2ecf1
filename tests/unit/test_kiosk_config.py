"""The kiosk's TOML config: every key has a default documented in docs/kiosk.md, an
unknown key or a bad value is refused at start with one line naming it, exit status 2."""
from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from animesh.app.kiosk.config import (
    SECTIONS,
    TABLES,
    config_from_dict,
    example_toml,
    load_config,
    parse_chord,
    reference_markdown,
)
from animesh.engine.errors import UserError

DOCS = Path(__file__).resolve().parents[2] / "docs" / "kiosk.md"


def test_docs_list_every_key_with_its_default():
    text = DOCS.read_text()
    # The reference tables in docs/kiosk.md are the ones the declarations make, word for word.
    assert reference_markdown() in text
    for table, keys in list(SECTIONS.items()) + list(TABLES.items()):
        for k in keys:
            assert f"| `{k.name}` |" in text, (table, k.name)


def test_an_empty_config_is_every_default(tmp_path):
    cfg = config_from_dict({"kiosk": {"state_dir": str(tmp_path)}})
    assert cfg.kiosk.dwell_seconds == 1.0 and cfg.kiosk.record is False and cfg.kiosk.performers == 2
    assert cfg.status.listen == ("127.0.0.1", 8377)  # a listener on loopback unless asked
    assert [d.route for d in cfg.devices] == ["osceleton"]
    assert [c.target for c in cfg.creatures] == ["squid"] and cfg.creatures[0].name == "squid"
    assert cfg.creatures[0].drive == {"arms": ["*"]}
    assert cfg.log.file == str(tmp_path / "kiosk.log")


def test_the_printed_config_reads_back_as_the_defaults(tmp_path):
    printed = tomllib.loads(example_toml())
    a, b = config_from_dict(printed), config_from_dict({})
    for name in SECTIONS:
        assert vars(getattr(a, name)) == vars(getattr(b, name)), name
    assert [vars(x) for x in a.creatures] == [vars(x) for x in b.creatures]
    assert [vars(x) for x in a.devices] == [vars(x) for x in b.devices]


def test_a_full_config(tmp_path, data_dir):
    text = f"""
[kiosk]
performers = 3
dwell_seconds = 2
cycle_gesture = "step_sideways"
record = true
state_dir = "{tmp_path}"
colours = ["#ff0000", "#00ff00", "#0000ff"]
[screen]
exit_keys = "ctrl+alt+F12"
[status]
listen = "0.0.0.0:9000"
[[device]]
route = "kinectv2-osc"
port = 12000
[[device]]
route = "leap"
[[creature]]
target = "squid"
performers = 1
[creature.drive]
arms = ["tentacle*"]
legs = ["arm*"]
[[creature]]
target = "{data_dir / 'gltf' / 'Fox.glb'}"
attract_bind = ["LeftArm,LeftForeArm,LeftHand=b_LeftUpperArm_09,b_LeftForeArm_010,b_LeftHand_011"]
"""
    p = tmp_path / "kiosk.toml"
    p.write_text(text)
    cfg = load_config(p)
    assert cfg.kiosk.dwell_seconds == 2.0 and cfg.kiosk.cycle_gesture == "step_sideways"
    assert cfg.kiosk.colours[0] == (255, 0, 0)
    assert cfg.status.listen == ("0.0.0.0", 9000)
    assert [(d.route, d.port) for d in cfg.devices] == [("kinectv2-osc", 12000), ("leap", None)]
    assert [c.name for c in cfg.creatures] == ["squid", "Fox"]
    assert cfg.creatures[0].drive == {"arms": ["tentacle*"], "legs": ["arm*"]}


BAD = [
    ({"kiosk": {"dwel_seconds": 1}}, "[kiosk] unknown key 'dwel_seconds'"),
    ({"kiosk": {"dwell_seconds": -1}}, "[kiosk] dwell_seconds must be a number > 0, got -1"),
    ({"kiosk": {"dwell_seconds": "long"}}, "[kiosk] dwell_seconds must be a finite number"),
    ({"kiosk": {"performers": 9}}, "[kiosk] performers must be an integer from 1 to 6, got 9"),
    ({"kiosk": {"record": "yes"}}, "[kiosk] record must be true or false"),
    ({"kiosk": {"cycle_gesture": "jump"}}, "[kiosk] cycle_gesture must be one of"),
    ({"kiosk": {"colours": ["red"]}}, "[kiosk] colours must be a non-empty list of \"#rrggbb\" colours"),
    ({"kiosk": {"performers": 3, "colours": ["#ff0000", "#00ff00"]}}, "colours has 2 colours for 3 performers"),
    ({"screen": {"exit_keys": "q"}}, "[screen] exit_keys must be a key chord"),
    ({"screen": {"exit_keys": "ctrl+shift+banana"}}, "'banana' is not a key"),
    ({"screen": {"fps": 0}}, "[screen] fps must be a number >= 1"),
    ({"status": {"listen": "nowhere"}}, "[status] listen must be \"HOST:PORT\""),
    ({"log": {"max_bytes": 10}}, "[log] max_bytes must be an integer"),
    ({"device": [{"route": "kinect9"}]}, "[[device]] 1 route must be a device route"),
    ({"device": [{"route": "osceleton", "port": 70000}]}, "[[device]] 1 port must be an integer from 1 to 65535"),
    ({"device": {"route": "osceleton"}}, "device must be an array of tables"),
    ({"creature": [{"target": "blob.obj"}]}, "[[creature]] 1 target must be a built-in creature"),
    ({"creature": [{"target": "missing.glb"}]}, "[[creature]] 1 target: no such file"),
    ({"creature": [{"drive": {"nose": ["*"]}}]}, "'nose' is not a body part"),
    ({"creature": [{}, {}]}, "name 'squid' is used twice"),
    ({"creature": []}, "at least one [[creature]] is needed"),
    ({"screan": {}}, "unknown table [screan]"),
]


@pytest.mark.parametrize("raw, says", BAD, ids=[b[1][:40] for b in BAD])
def test_a_bad_config_is_refused_with_one_line_naming_it(raw, says, tmp_path):
    raw = dict(raw)
    raw.setdefault("kiosk", {}).setdefault("state_dir", str(tmp_path))
    with pytest.raises(UserError) as e:
        config_from_dict(raw, str(tmp_path / "kiosk.toml"))
    msg = str(e.value)
    assert says in msg
    assert "\n" not in msg and msg.startswith(str(tmp_path / "kiosk.toml"))


def test_the_cli_refuses_a_bad_config_with_exit_2_and_one_line(tmp_path, run_cli):
    p = tmp_path / "kiosk.toml"
    p.write_text('[kiosk]\ndwell_seconds = 0\n')
    rc, out, err = run_cli("kiosk", "--config", p)
    assert rc == 2
    assert err.count("\n") == 1 and "dwell_seconds must be a number > 0, got 0" in err
    assert "Traceback" not in err
    p.write_text('[kiosk\nperformers = 2\n')
    rc, out, err = run_cli("kiosk", "--config", p)
    assert rc == 2 and "not valid TOML" in err and err.count("\n") == 1
    rc, out, err = run_cli("kiosk", "--config", tmp_path / "nope.toml")
    assert rc == 2 and "no such config file" in err


def test_check_and_print_config(tmp_path, run_cli):
    p = tmp_path / "kiosk.toml"
    rc, out, err = run_cli("kiosk", "--print-config")
    assert rc == 0
    p.write_text(out.replace('state_dir = "~/.local/state/animesh-kiosk"', f'state_dir = "{tmp_path}"'))
    rc, out, err = run_cli("kiosk", "--config", p, "--check")
    assert rc == 0 and "ok (1 creatures, 1 devices" in out


@pytest.mark.parametrize("text, mods, key", [("ctrl+shift+q", {"ctrl", "shift"}, "q"),
                                             ("Ctrl+Alt+F12", {"ctrl", "alt"}, "f12"),
                                             ("super+escape", {"super"}, "escape")])
def test_key_chords(text, mods, key):
    assert parse_chord(text) == (frozenset(mods), key)


@pytest.mark.parametrize("text", ["q", "ctrl+", "hyper+q", "ctrl+shift+f13", "ctrl+qq"])
def test_bad_key_chords(text):
    with pytest.raises(ValueError):
        parse_chord(text)


def test_the_documented_example_config_is_a_valid_config(tmp_path):
    readme = (Path(__file__).resolve().parents[2] / "docs" / "kiosk.md").read_text()
    block = readme.split("```toml\n", 1)[1].split("```", 1)[0]
    raw = tomllib.loads(block)
    raw["kiosk"]["state_dir"] = str(tmp_path)
    cfg = config_from_dict(raw)
    assert cfg.creatures[0].drive == {"arms": ["tentacle*", "arm*"], "legs": ["arm*"]}
