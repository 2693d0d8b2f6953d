"""The delay line's pure parts and the scenario's ``network:`` (no namespaces needed).

The draw is checked against the moments of a normal truncated at 0 (scipy.stats.truncnorm, an
independent implementation); loss against its binomial rate; the checksum clearing against a
datagram built by hand; the RTPS test against frames with and without the magic.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from scipy.stats import truncnorm

from delta_bringup.delay_line import DelayModel, clear_udp_checksum, is_rtps
from delta_bringup.errors import ConfigError
from delta_bringup.netns import NetworkConfig, network_from_dict
from delta_bringup.scenario import load_scenario, scenario_path


def udp_frame(payload: bytes, fragment_offset: int = 0, checksum: int = 0xABCD) -> bytes:
    eth = b"\x02" * 6 + b"\x04" * 6 + b"\x08\x00"
    total = 20 + 8 + len(payload)
    ip = struct.pack(
        "!BBHHHBBH4s4s", 0x45, 0, total, 1, fragment_offset, 64, 17, 0,
        bytes([10, 77, 0, 1]), bytes([10, 77, 0, 2]),
    )  # fmt: skip
    udp = struct.pack("!HHHH", 40000, 7410, 8 + len(payload), checksum)
    return eth + ip + udp + payload


@pytest.mark.parametrize("delay_ms, jitter_ms", [(1.0, 0.0), (1.0, 0.2), (0.5, 0.5), (0.2, 1.0)])
def test_draws_follow_a_normal_truncated_at_zero(delay_ms, jitter_ms):
    model = DelayModel(delay_ms * 1e-3, jitter_ms * 1e-3, 0.0, seed=3)
    draws = np.array([model.draw() for _ in range(40000)])
    assert np.all(draws >= 0.0)
    if jitter_ms == 0.0:
        assert np.all(draws == delay_ms * 1e-3)
        return
    mu, sigma = delay_ms * 1e-3, jitter_ms * 1e-3
    # max(0, N(mu, sigma)): a point mass at 0 plus the normal above it
    p0 = truncnorm.cdf(0.0, -math.inf, math.inf, mu, sigma)
    above = truncnorm(-mu / sigma, math.inf, loc=mu, scale=sigma)
    mean = (1 - p0) * above.mean()
    second = (1 - p0) * (above.var() + above.mean() ** 2)
    n = len(draws)
    assert abs(draws.mean() - mean) < 5 * math.sqrt(second / n)
    assert np.mean(draws == 0.0) == pytest.approx(p0, abs=5 * math.sqrt(p0 * (1 - p0) / n) + 1e-4)
    assert draws.std() == pytest.approx(math.sqrt(second - mean**2), rel=0.03)


def test_loss_is_seeded_and_at_its_rate():
    def losses(seed):
        model = DelayModel(1e-3, 0.0, 0.05, seed=seed)
        return [model.draw() is None for _ in range(20000)]

    assert losses(1) == losses(1) and losses(1) != losses(2)
    rate = np.mean(losses(1))
    assert rate == pytest.approx(0.05, abs=5 * math.sqrt(0.05 * 0.95 / 20000))


BAD_MODELS = [
    dict(delay_s=-1e-3),
    dict(delay_s=1e-3, loss=1.0),
    dict(delay_s=math.nan),
    dict(delay_s=1e-3, jitter_s=-1.0),
]


@pytest.mark.parametrize("bad", BAD_MODELS)
def test_bad_models_are_refused(bad):
    with pytest.raises(ValueError):
        DelayModel(**bad)


def test_udp_checksum_is_cleared_and_nothing_else_changes():
    frame = udp_frame(b"RTPS" + bytes(20))
    cleared = clear_udp_checksum(frame)
    at = 14 + 20 + 6
    assert cleared[at : at + 2] == b"\x00\x00"
    assert cleared[:at] == frame[:at] and cleared[at + 2 :] == frame[at + 2 :]
    later_fragment = udp_frame(b"x" * 30, fragment_offset=185)
    assert clear_udp_checksum(later_fragment) == later_fragment
    arp = b"\xff" * 6 + b"\x02" * 6 + b"\x08\x06" + bytes(28)
    assert clear_udp_checksum(arp) == arp


def test_rtps_datagrams_are_told_apart():
    assert is_rtps(udp_frame(b"RTPS\x02\x03" + bytes(14)))
    assert not is_rtps(udp_frame(b"HTTP" + bytes(16)))
    assert not is_rtps(udp_frame(b"RTPS" + bytes(16), fragment_offset=100))


def test_network_config_is_checked_by_name():
    assert network_from_dict(None) is None
    config = network_from_dict({"delay_ms": 1, "jitter_ms": 0.2})
    assert config == NetworkConfig(delay_ms=1.0, jitter_ms=0.2)
    assert config.remote == ("joint1_controller", "joint2_controller", "joint3_controller")
    for bad, name in (({"delay_ms": -1}, "delay_ms"), ({"loss_percent": 100}, "loss_percent"),
                      ({"delay": 1}, "unknown"), ({"remote": "plant"}, "remote")):  # fmt: skip
        with pytest.raises(ConfigError, match=name):
            network_from_dict(bad)


def test_remote_scenarios_load_with_their_link():
    lockstep = load_scenario(scenario_path("figure8_remote"))
    realtime = load_scenario(scenario_path("figure8_remote_realtime"))
    assert lockstep.mode == "lockstep" and realtime.mode == "realtime"
    assert lockstep.network == realtime.network == NetworkConfig(delay_ms=1.0, seed=1)
