"""The Fast DDS profile of a run's node processes (ROS-free: it only writes XML).

Why: every node waits at its end until its reliable readers acknowledged what it published
(`ros.runtime.drain`), and a Fast DDS reader acknowledges only in answer to the writer's
heartbeat, sent every 3 s by default: each node of a run then waited 0-3 s after the last
step (2.1 s on average over the nodes of a 32-vehicle run), and the clock as long again for
its DONE. With a heartbeat every HEARTBEAT_S the end takes at most that; the lockstep itself
is not slowed (32 vehicles: 20.5-26.2 ms/step with the default, 22.4-25.3 with 0.2 s, on a
shared 2-core machine).

A user's own profile (FASTRTPS_DEFAULT_PROFILES_FILE already set) is left in place: it then
decides, and `writer_profile_xml()` is the element to add to it.
"""
from __future__ import annotations

import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

__all__ = ["HEARTBEAT_S", "PROFILES_ENV", "writer_profile_xml", "profile_xml", "dds_profile"]

HEARTBEAT_S = 0.2
PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"


def writer_profile_xml() -> str:
    """The default data writer profile: the heartbeat period (the rest is ROS's QoS)."""
    sec = int(HEARTBEAT_S)
    nanosec = round((HEARTBEAT_S - sec) * 1e9)
    return ('  <data_writer profile_name="cpf_writer" is_default_profile="true">\n'
            '    <times>\n'
            f'      <heartbeatPeriod><sec>{sec}</sec><nanosec>{nanosec}</nanosec>'
            '</heartbeatPeriod>\n'
            '    </times>\n'
            '  </data_writer>\n')


def profile_xml() -> str:
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
            + writer_profile_xml() + '</profiles>\n')


@contextmanager
def dds_profile(env: dict):
    """`env` (the nodes' environment) with PROFILES_ENV naming a profile file of this run,
    unless it is set already; the file is removed on exit (the nodes read it at start)."""
    if env.get(PROFILES_ENV):
        yield env
        return
    folder = Path(tempfile.mkdtemp(prefix="cpf-dds-"))
    try:
        path = folder / "fastdds_profile.xml"
        path.write_text(profile_xml())
        env[PROFILES_ENV] = str(path)
        yield env
    finally:
        shutil.rmtree(folder, ignore_errors=True)
