"""The register map: the shipped example loads, and every kind of mistake fails with one line
naming the file and the entry."""
import subprocess
import sys

import pytest
import yaml

from climber_sim.register_map import MapError, load_map, parse_map, shipped_map


def shipped():
    return yaml.safe_load(shipped_map().read_text())


def test_the_shipped_map_is_the_documented_wiring():
    m = load_map(shipped_map(), 4)
    assert [leg.name for leg in m.legs] == ["L1", "R1", "L2", "R2"]
    assert m.unit == 1 and m.rig_key is None
    assert m.legs[2].coils == {"lift_raise": 10, "lift_lower": 11, "swing_forward": 12,
                               "swing_back": 13, "vacuum": 14}
    assert m.legs[3].inputs["swing_back"] == 15 and m.distance.register == 4
    assert m.describe("input", 9) == "L2 lift lower end stop"
    assert m.describe("coil", 19) == "R2 vacuum solenoid"
    assert m.legs[0].pressure.value(2000) == pytest.approx(20.0)
    assert m.timing["lift_s"] == 0.8


def edit(change):
    doc = shipped()
    change(doc)
    return doc


@pytest.mark.parametrize("change, words", [
    (lambda d: d.pop("unit"), ["the top level", "missing 'unit'"]),
    (lambda d: d.update(unit=300), ["unit", "300 is out of range", "0..255"]),
    (lambda d: d.update(units=1), ["unknown entry 'units'"]),
    (lambda d: d["legs"].pop("R2"), ["legs", "3 legs mapped"]),
    (lambda d: d["legs"].update(X9=d["legs"].pop("R2")), ["legs", "no leg 'X9'", "L1, R1, L2, R2"]),
    (lambda d: d["legs"]["L2"]["coils"].pop("vacuum"), ["legs.L2.coils", "missing 'vacuum'"]),
    (lambda d: d["legs"]["R1"]["coils"].update(vacuum=4),
     ["legs.R1.coils.vacuum", "coil 4 is already legs.L1.coils.vacuum"]),
    (lambda d: d["legs"]["L1"]["inputs"].update(lift_up="zero"),
     ["legs.L1.inputs.lift_up", "must be an integer", "'zero'"]),
    (lambda d: d["legs"]["L1"]["inputs"].update(lift_up=True), ["must be an integer", "True"]),
    (lambda d: d["legs"]["L2"].update(pressure=4),
     ["distance.register", "input register 4 is already legs.L2.pressure"]),
    (lambda d: d["legs"]["L1"]["coils"].update(lift_raise=70000), ["70000 is out of range"]),
    (lambda d: d["pressure"].update(scale=0), ["pressure.scale", "must be above 0"]),
    (lambda d: d["pressure"].update(range=[50, 10]), ["pressure.range", "50.0 is not below"]),
    (lambda d: d["pressure"].update(seal_kpa=120), ["pressure.seal_kpa", "not within"]),
    (lambda d: d["distance"].update(range=5), ["distance.range", "must be [low, high]"]),
    (lambda d: d["timing"].update(lift_s=-1), ["timing.lift_s", "-1 is out of range"]),
    (lambda d: d["timing"].update(home_tries=1.5), ["timing.home_tries", "integer"]),
    (lambda d: d.update(rig_key=65533), ["rig_key", "out of range"]),
])
def test_a_bad_map_is_refused_naming_the_entry(change, words):
    with pytest.raises(MapError) as err:
        parse_map(edit(change), "robot.yaml")
    msg = str(err.value)
    assert msg.startswith("robot.yaml: ") and "\n" not in msg, msg
    for w in words:
        assert w in msg, msg


def test_the_leg_count_must_match_the_run():
    with pytest.raises(MapError, match="4 legs mapped, the run has 6"):
        load_map(shipped_map(), 6)


def test_unreadable_and_broken_files_are_named(tmp_path):
    with pytest.raises(MapError, match="nothere.yaml: cannot read"):
        load_map(tmp_path / "nothere.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("unit: 1\nlegs: [unclosed\n")
    with pytest.raises(MapError, match=r"bad.yaml: not valid YAML at line \d"):
        load_map(bad)


def test_legs_may_come_in_any_order_and_are_kept_in_leg_order():
    doc = shipped()
    doc["legs"] = dict(reversed(list(doc["legs"].items())))
    assert [leg.name for leg in parse_map(doc).legs] == ["L1", "R1", "L2", "R2"]


def test_the_pure_core_and_the_driver_module_import_without_pymodbus():
    code = ("import sys; sys.modules['pymodbus'] = None\n"
            "import climber_sim.bridge, climber_sim.register_map, climber_sim.modbus_driver\n"
            "import climber_sim.rig, climber_sim.plant\n"
            "from climber_sim.register_map import load_map, shipped_map\n"
            "load_map(shipped_map(), 4); print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
