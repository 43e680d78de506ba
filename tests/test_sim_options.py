"""World options of the sim driver: parsing, validation, documentation.

These run without building a model (``proprio.drivers.sim.options`` does not import
MuJoCo), except the last two, which check that SimDriver itself routes its
keyword options through the same validation.
"""

from __future__ import annotations

import pytest

from proprio.contracts import DriverOptionError
from proprio.drivers.sim.model import BODY_NAMES, DEFAULT_TIMESTEP_S
from proprio.drivers.sim.options import (
    DRIFT_REFERENCE_LOAD_N,
    HARDWARE_CHANGE_MODES,
    PAYLOAD_AT_MODES,
    SimOptions,
    options_help,
    parse_options,
)

KNOWN = (
    "robot",
    "seed",
    "payload_kg",
    "payload_body",
    "mass_scale",
    "loadcell_noise_n",
    "loadcell_drift",
    "shoe_friction",
    "camera_noise",
    "hardware_change",
    "timestep",
    "payload_at",
    "joint_offset_std_rad",
    "servo_kp_scale",
    "backlash_rad",
    "link_scale",
    "com_offset_m",
)


def test_defaults() -> None:
    opts = parse_options({})
    assert opts == SimOptions()
    assert (opts.seed, opts.payload_kg, opts.payload_body, opts.mass_scale) == (0, 0.0, "Head", 1.0)
    assert (opts.loadcell_noise_n, opts.loadcell_drift, opts.camera_noise) == (0.05, 0.0, 0.0)
    assert opts.hardware_change == "start"
    assert opts.timestep == DEFAULT_TIMESTEP_S


def test_strings_from_the_cli_are_parsed() -> None:
    opts = parse_options(
        {
            "seed": "7",
            "payload_kg": "0.25",
            "payload_body": "Torso",
            "mass_scale": "1.1",
            "loadcell_noise_n": "0",
            "loadcell_drift": "0.1",
            "camera_noise": "2.5",
            "shoe_friction": "0.6",
            "hardware_change": "on_request",
            "timestep": "0.001",
        }
    )
    assert opts == SimOptions(
        seed=7,
        payload_kg=0.25,
        payload_body="Torso",
        mass_scale=1.1,
        loadcell_noise_n=0.0,
        loadcell_drift=0.1,
        camera_noise=2.5,
        shoe_friction=0.6,
        hardware_change="on_request",
        timestep=0.001,
    )


def test_python_values_are_accepted() -> None:
    opts = parse_options({"seed": 3, "payload_kg": 1, "camera_noise": 1.5})
    assert (opts.seed, opts.payload_kg, opts.camera_noise) == (3, 1.0, 1.5)


def test_unknown_option_names_it_and_lists_the_known_ones() -> None:
    with pytest.raises(DriverOptionError) as err:
        parse_options({"paylod_kg": "1"})
    msg = str(err.value)
    assert "paylod_kg" in msg and "'1'" in msg
    for key in KNOWN:
        assert key in msg


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("seed", "x"),
        ("seed", "1.5"),
        ("seed", "-1"),
        ("seed", True),
        ("payload_kg", "-0.1"),
        ("payload_kg", "heavy"),
        ("payload_kg", "nan"),
        ("payload_kg", "inf"),
        ("payload_body", "Tail"),
        ("mass_scale", "0"),
        ("mass_scale", "-1"),
        ("loadcell_noise_n", "-0.01"),
        ("loadcell_drift", "-0.1"),
        ("loadcell_drift", "1.0"),
        ("loadcell_drift", "lots"),
        ("camera_noise", "-1"),
        ("hardware_change", "later"),
        ("payload_at", "never"),
        ("timestep", "0"),
        ("timestep", "0.1"),
        ("timestep", "fast"),
        ("robot", "asimo"),
        ("joint_offset_std_rad", "-0.01"),
        ("servo_kp_scale", "0"),
        ("backlash_rad", "-0.01"),
        ("backlash_rad", "0.5"),
        ("link_scale", "1.5"),
        ("link_scale", "0"),
        ("com_offset_m", "0.1"),
        ("com_offset_m", "0.01,0"),
        ("com_offset_m", "a,b,c"),
    ],
)
def test_bad_values_name_option_and_value(key: str, value: object) -> None:
    with pytest.raises(DriverOptionError) as err:
        parse_options({key: value})
    msg = str(err.value)
    assert key in msg
    assert repr(value) in msg


def test_unknown_body_lists_the_bodies() -> None:
    with pytest.raises(DriverOptionError) as err:
        parse_options({"payload_body": "Tail"})
    for body in BODY_NAMES:
        assert body in str(err.value)


def test_hardware_change_modes_listed_in_error() -> None:
    with pytest.raises(DriverOptionError) as err:
        parse_options({"hardware_change": "later"})
    for mode in HARDWARE_CHANGE_MODES:
        assert mode in str(err.value)


def test_body_options_parse() -> None:
    opts = parse_options(
        {
            "joint_offset_std_rad": "0.01",
            "servo_kp_scale": "0.7",
            "backlash_rad": "0.02",
            "link_scale": "1.05",
            "com_offset_m": "0.01",
        }
    )
    assert (opts.joint_offset_std_rad, opts.servo_kp_scale, opts.backlash_rad) == (0.01, 0.7, 0.02)
    assert opts.link_scale == 1.05 and opts.com_offset_m == (0.01, 0.0, 0.0)
    assert parse_options({"com_offset_m": "0,-0.01,0.005"}).com_offset_m == (0.0, -0.01, 0.005)
    defaults = parse_options({})
    assert (defaults.joint_offset_std_rad, defaults.backlash_rad) == (0.0, 0.0)
    assert (defaults.servo_kp_scale, defaults.link_scale) == (1.0, 1.0)
    assert defaults.com_offset_m == (0.0, 0.0, 0.0) and defaults.robot == "nao_v6"


def test_help_documents_every_option_with_default() -> None:
    text = options_help()
    lines = text.splitlines()
    robots = lines.index("robots (robot=NAME):")
    assert [line.split(":")[0].strip() for line in lines[robots + 1 :]] == ["nao_v6", "op3"]
    lines = lines[:robots]
    assert [line.split(":")[0] for line in lines] == list(KNOWN)
    assert all("default" in line for line in lines)
    assert str(DRIFT_REFERENCE_LOAD_N) in text  # the drift formula is documented
    assert "kg" in text and " N " in text


def test_sim_driver_rejects_bad_options_before_building() -> None:
    from proprio.drivers.sim.driver import SimDriver

    with pytest.raises(DriverOptionError, match="mass_scale"):
        SimDriver(mass_scale="0")
    with pytest.raises(DriverOptionError, match="known options"):
        SimDriver(colour="blue")


def test_registry_exposes_help() -> None:
    from proprio.drivers.registry import driver_options_help

    assert driver_options_help("sim") == options_help()


def test_payload_at_defaults_to_the_hardware_change() -> None:
    assert parse_options({}).payload_at == "hardware_change"
    assert parse_options({"payload_at": "start"}).payload_at == "start"
    with pytest.raises(DriverOptionError) as err:
        parse_options({"payload_at": "later"})
    for mode in PAYLOAD_AT_MODES:
        assert mode in str(err.value)


@pytest.mark.sim
def test_payload_at_start_mounts_it_before_the_drift() -> None:
    """The MFSC scenario: the payload is on from the start, only the cells wait."""
    from proprio.drivers.sim.driver import SimDriver

    g = 9.81
    kwargs = {"loadcell_noise_n": 0, "loadcell_drift": 0.1, "payload_kg": 0.3}
    bare = SimDriver(loadcell_noise_n=0)
    driver = SimDriver(**kwargs, payload_at="start", hardware_change="on_request")
    try:
        gt0 = driver.simulator_ground_truth()
        nominal = driver.rig().nominal_calibration()
        w_bare = bare.simulator_ground_truth().weight_n
        assert gt0.weight_n - w_bare == pytest.approx(0.3 * g, rel=1e-3)  # payload on
        assert not gt0.hardware_changed and (gt0.calibration == nominal).all()  # cells not yet
        driver.hardware_change("shoes serviced")
        gt1 = driver.simulator_ground_truth()
        assert gt1.hardware_changed and not (gt1.calibration == nominal).all()
        assert gt1.weight_n == pytest.approx(gt0.weight_n)  # mounted once, not twice
    finally:
        bare.close()
        driver.close()
