"""Every setting is bounded where it is read: values that pass validation must not fail
later (issue 34). Each value below once reached a later step (an OverflowError, a core
schedule that grew until the allocation failed, minutes of withheld windows, a boolean
read as 1 s); now the config loader refuses it with one line naming the key."""

from __future__ import annotations

import pytest

from gnssins.config import ProcessConfig, load_config, parse_config
from gnssins.errors import FileFormatError

BASE = '[input]\nimu = "imu.txt"\ngnss = "gnss.pos"\n'

REFUSED = [
    ("input", "gnss_sd_scale", "1e300", r"\[input\] gnss_sd_scale: .*less than or equal"),
    ("input", "gnss_sd_floor_m", "1e300", r"\[input\] gnss_sd_floor_m"),
    ("imu_mounting", "time_offset_s", "nan", r"\[imu_mounting\] time_offset_s: .*finite"),
    ("imu_mounting", "time_offset_s", "true", r"\[imu_mounting\] time_offset_s: true/false"),
    ("imu_mounting", "time_offset_s", "1e9", r"\[imu_mounting\] time_offset_s: .*3600"),
    ("filter", "store_memory_mb", "inf", r"\[filter\] store_memory_mb: .*finite"),
    ("output", "rate_hz", "1e-300", r"\[output\] rate_hz: 1e-300 Hz"),
    ("filter", "max_rejected_run", "18446744073709551616", r"\[filter\] max_rejected_run"),
    ("input", "withhold_gnss_windows_s", "[[0, 1e9]]", r"withhold_gnss_windows_s: window"),
    ("input", "withhold_gnss_windows_s", "[[50, 10]]", r"window \[50, 10\]"),
    ("input", "withhold_gnss_every_s", "1e-6", r"must exceed withhold_gnss_duration_s"),
    ("input", "withhold_gnss_every_s", "0.001", r"must exceed withhold_gnss_duration_s"),
    ("filter", "zupt_interval_s", "1e-300", r"\[filter\] zupt_interval_s"),
    ("filter", "nhc_interval_s", "1e-300", r"\[filter\] nhc_interval_s"),
    ("filter", "static_intervals", "[[0, inf]]", r"\[filter\] static_intervals.0.1: .*finite"),
    ("filter", "zaru", "1", r"\[filter\] zaru"),
    ("filter", "innovation_gate", "1e300", r"\[filter\] innovation_gate"),
    ("output", "decimation", "1000000000000", r"\[output\] decimation"),
    ("imu_mounting", "misalignment_deg", "[1e300, 0, 0]", r"misalignment_deg: angles"),
    ("imu", "gyro_arw_deg_per_sqrt_h", "[true, 1, 1]", r"gyro_arw_deg_per_sqrt_h: true/false"),
    # (a fresh mutation corpus: a sigma of NaN in every GNSS innovation, exit 3)
    ("imu", "gyro_arw_deg_per_sqrt_h", "1e300", r"gyro_arw_deg_per_sqrt_h: must be within"),
    ("imu", "accel_gm_sigma2_m2_per_s4", "1e300", r"accel_gm_sigma2_m2_per_s4"),
    ("alignment", "motion_window_s", "1e-300", r"\[alignment\] motion_window_s"),
]


def with_key(section: str, key: str, value: str) -> str:
    text = BASE if section == "input" else BASE + f"[{section}]\n"
    return text + f"{key} = {value}\n"


@pytest.mark.parametrize(("section", "key", "value", "message"), REFUSED)
def test_a_value_no_later_step_can_use_is_refused_naming_its_key(section, key, value, message):
    with pytest.raises(FileFormatError, match=message) as e:
        parse_config(with_key(section, key, value), source="c.toml")
    assert "\n" not in str(e.value)


def test_the_bounds_keep_every_default_and_ordinary_values():
    cfg = parse_config(BASE)
    assert cfg == ProcessConfig.model_validate(cfg.model_dump())
    for section, key, value in [
        ("imu_mounting", "time_offset_s", "-0.25"),
        ("input", "withhold_gnss_every_s", "60.0"),
        ("input", "withhold_gnss_windows_s", "[[300.0, 330.0]]"),
        ("filter", "zupt_interval_s", "0.001"),
        ("output", "rate_hz", "0.5"),
        ("filter", "zaru", "false"),
    ]:
        parse_config(with_key(section, key, value))


def test_a_config_not_in_utf8_or_nested_too_deep_is_one_line(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes((BASE + "# Ma\u00dfstab\n").encode("latin-1"))
    with pytest.raises(FileFormatError, match=r"latin1\.toml, line 4: not UTF-8 text"):
        load_config(p)
    p = tmp_path / "utf16.toml"
    p.write_bytes(BASE.encode("utf-16"))
    with pytest.raises(FileFormatError, match=r"utf16\.toml, line 1: not UTF-8 text"):
        load_config(p)
    p = tmp_path / "deep.toml"
    p.write_text(BASE + "[filter]\nstatic_intervals = " + "[" * 1000 + "]" * 1000 + "\n")
    with pytest.raises(FileFormatError, match=r"deep\.toml: not valid TOML"):
        load_config(p)


@pytest.mark.parametrize(
    ("names", "message"),
    [
        (["trajectory"], r"sensor name 'trajectory': its file trajectory.csv would replace .*run"),
        (["innovations"], r"its file innovations.csv would replace one of the run's"),
        (["Trajectory"], r"its file Trajectory.csv would replace one of the run's"),
        (["cam", "cam_metashape"], r"'cam_metashape': its file cam_metashape.csv .*sensor 'cam'"),
    ],
)
def test_a_sensor_cannot_be_named_so_that_it_replaces_another_file(names, message):
    text = BASE + "".join(f'[[sensor]]\nname = "{n}"\n' for n in names)
    with pytest.raises(FileFormatError, match=message):
        parse_config(text)
