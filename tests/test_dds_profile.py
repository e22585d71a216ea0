"""The Fast DDS profile a run gives its nodes (cpf_sim.dds_profile)."""
import xml.etree.ElementTree as ET
from pathlib import Path

from cpf_sim.dds_profile import HEARTBEAT_S, PROFILES_ENV, dds_profile


def test_the_dds_profile_sets_the_writer_heartbeat_and_is_removed_after_the_run():
    env = {}
    with dds_profile(env) as run_env:
        path = Path(run_env[PROFILES_ENV])
        root = ET.parse(path).getroot()
        ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
        writer = root.find("p:data_writer", ns)
        assert writer.get("is_default_profile") == "true"
        period = writer.find("p:times/p:heartbeatPeriod", ns)
        assert int(period.find("p:sec", ns).text) + int(period.find("p:nanosec", ns).text) \
            * 1e-9 == HEARTBEAT_S
    assert not path.exists() and not path.parent.exists()
    mine = {PROFILES_ENV: "/etc/my_profile.xml"}       # a user's own profile is left alone
    with dds_profile(mine) as run_env:
        assert run_env[PROFILES_ENV] == "/etc/my_profile.xml"
