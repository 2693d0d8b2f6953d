"""A pinned ROS_DOMAIN_ID is claimed as a leased one: a second run on it is refused in one line,
unless the domain is the lease of a process that started this one (a test, a study)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from delta_bringup.errors import ConfigError
from delta_bringup.processes import claim_domain_id, lease_domain_id

HOLD = textwrap.dedent(
    """
    import sys, time
    from delta_bringup.processes import claim_domain_id
    with claim_domain_id(int(sys.argv[1])):
        print("held", flush=True)
        time.sleep(60)
    """
)
CLAIM = textwrap.dedent(
    """
    import sys
    from delta_bringup.errors import ConfigError
    from delta_bringup.processes import claim_domain_id
    try:
        with claim_domain_id(int(sys.argv[1])):
            print("claimed")
    except ConfigError as error:
        print(f"refused: {error}")
    """
)


def test_a_domain_another_run_holds_is_refused_in_one_line():
    domain = 219  # outside the leased range: nothing else takes it
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(domain)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ConfigError) as error, claim_domain_id(domain):
            pass
        text = str(error.value)
        assert "\n" not in text and f"ROS_DOMAIN_ID={domain} is in use by another run" in text
    finally:
        holder.kill()
        holder.wait()
    with claim_domain_id(domain):  # free again once the holder is gone
        pass


def test_a_child_may_use_its_parent_s_lease():
    with lease_domain_id() as domain:
        out = subprocess.run(
            [sys.executable, "-c", CLAIM, str(domain)], capture_output=True, text=True, check=True
        ).stdout
        assert out.strip() == "claimed"
        with claim_domain_id(domain):  # this process holds it: nothing to do
            pass
