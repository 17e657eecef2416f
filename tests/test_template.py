"""`gnssins init`: the commented template parses to exactly the configuration it names,
covers every key of the schema, and the command writes it safely."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from gnssins.commands.init import expected, render, write_template
from gnssins.config import IMU_PROFILES, ProcessConfig, load_config, parse_config
from gnssins.errors import InputError
from gnssins.units import DEG_PER_H


@pytest.mark.parametrize("profile", sorted(IMU_PROFILES))
def test_template_is_the_profile(profile):
    text = render(profile, "data/imu.txt", "data/rover.pos")
    assert parse_config(text) == expected(profile, "data/imu.txt", "data/rover.pos")


def test_template_names_every_key():
    text = render()
    written = set(re.findall(r"^#? ?(\w+) =", text, flags=re.M))
    # [input] and [gnss_raw] are optional, [[sensor]] a list: their models are the
    # annotation's argument.
    listed = ("input", "sensor", "gnss_raw")
    schema = {
        key
        for name, field in ProcessConfig.model_fields.items()
        for key in (
            field.annotation.__args__[0] if name in listed else field.annotation
        ).model_fields
    }
    assert schema <= written, schema - written


def test_profiles_grade_the_sensors():
    nav, tac, mems = (IMU_PROFILES[k] for k in ("navigation", "tactical", "mems"))
    assert nav == ProcessConfig().imu  # the paper's values are the defaults
    assert nav.gyro_bias_sd_deg_per_h < tac.gyro_bias_sd_deg_per_h < mems.gyro_bias_sd_deg_per_h
    assert tac.gyro_bias_sd_deg_per_h == 1.0 and mems.gyro_bias_sd_deg_per_h == 10.0
    assert mems.gyro_arw_deg_per_sqrt_h == 0.2
    # Gauss-Markov sigma of the MEMS gyro: 3 deg/h.
    assert mems.gyro_gm_sigma2_rad2_per_s2 == pytest.approx((3 * DEG_PER_H) ** 2)


def test_init_command(tmp_path):
    (tmp_path / "data").mkdir()
    cfg = tmp_path / "flight.toml"
    cmd = [
        sys.executable,
        "-m",
        "gnssins",
        "init",
        str(cfg),
        "--imu",
        str(tmp_path / "data" / "i.txt"),
    ]
    r = subprocess.run([*cmd, "--profile", "mems"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    c = load_config(cfg)
    assert c.input is not None and c.input.imu == "data/i.txt" and c.input.gnss == "gnss.pos"
    assert c.imu == IMU_PROFILES["mems"]
    assert "cannot sense the earth rate" in cfg.read_text()
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 1 and "exists (use --force" in again.stderr
    assert subprocess.run([*cmd, "--force"], capture_output=True).returncode == 0
    assert load_config(cfg).imu == IMU_PROFILES["navigation"]
    bad = subprocess.run([*cmd, "--force", "--profile", "gold"], capture_output=True, text=True)
    assert bad.returncode == 1 and "'gold' is not one of" in bad.stderr


def test_init_with_raw_gnss_writes_a_gnss_raw_table(tmp_path):
    p = write_template(
        tmp_path / "raw.toml",
        imu="imu.npz",
        rover=str(tmp_path / "r.obs"),
        base_station=str(tmp_path / "b.obs"),
    )
    cfg = load_config(p)
    assert cfg.input is not None and cfg.input.gnss == ""
    assert cfg.gnss_raw is not None and cfg.gnss_raw.rover == "r.obs"
    assert cfg.gnss_raw.base == "b.obs" and cfg.gnss_raw.mode == "kinematic"
    with pytest.raises(InputError, match="not both"):
        write_template(tmp_path / "x.toml", gnss="g.pos", rover="r.obs")
