"""Topic names and QoS of a cpf run, in one place for every node and tool.

Lockstep and per-step topics are RELIABLE + KEEP_ALL: no step, ack, packet or status may be
dropped or merged whatever the scheduling (docs/architecture.md, "The lockstep protocol").
Latched facts (the run state, the scenario, the desired paths) are TRANSIENT_LOCAL so late
joiners (viewers, tools) get them. Odometry is for viewers alone (RViz, Foxglove), which the
run must never wait for: KEEP_LAST, so a stalled viewer cannot hold its writer back.
"""
from __future__ import annotations

STEP = "/cpf/step"
ACK = "/cpf/ack"
CONTROL = "/cpf/control"
SCENARIO = "/cpf/scenario"
REJECTED = "/cpf/rejected"   # the recorder files refused messages under <this>/<reason><topic>
UNVERIFIED = "/cpf/unverified"   # ... and the unsigned viewer topics under <this><topic>
CLOCK = "/clock"
TF = "/tf"                # the external plants' transforms odom -> <v>/base_link (REP 105)
TF_TYPE = "tf2_msgs/msg/TFMessage"
RELAY_STATS = "/relay/stats"
RELAY_FRAMES = "/relay/frames"   # acoustic channel: the frames decided at each step
STATUSES = "/cpf/statuses"  # lockstep: a vehicle process's statuses of a step (StatusBatch)
READY_STEP = -1           # Ack.step of the start-up handshake
RECORDER = "recorder"     # participant name of the recorder in the handshake
RELAY = "relay"
# samples a viewer topic's writer keeps for a reader that lags: RViz reads 10, but the recorder
# needs more under load (with 10 it lost 63 of 2601 odometry messages at a load of 24 on 2
# cores: a sample overwritten before a lost datagram was repaired); 1000 is 200 s of sim time
# at 10 Hz, while a repair takes a few 3 s heartbeat periods
VIEWER_DEPTH = 1000
WATCH_DEPTH = 100         # samples a viewer's best-effort reader queues (`watching_qos`)
TF_DEPTH = 100            # as tf2_ros's TransformBroadcaster (its DynamicBroadcasterQoS)


def packets_topic(vehicle: str) -> str:
    """Everything a vehicle transmits (DATA and ECHO), read by the relay."""
    return f"/{vehicle}/packets"


def inbox_topic(vehicle: str) -> str:
    """What the relay delivers to a vehicle (cpf_msgs/Delivery, one per step when non-empty)."""
    return f"/{vehicle}/inbox"


def status_topic(vehicle: str) -> str:
    return f"/{vehicle}/status"


def odom_topic(vehicle: str) -> str:
    return f"/{vehicle}/odom"


# a vehicle's odometry period (s of sim time): the full-rate record is the status, and viewers
# (RViz, `cpf topic echo`) need no more than 10 Hz
ODOM_PERIOD = 0.1


def odom_every(dt: float) -> int:
    """A vehicle's own plant's odometry is that of every this many steps (those k with
    k % odom_every == 0): live on /<v>/odom, and in a lockstep recording (D40)."""
    return max(1, round(ODOM_PERIOD / dt))


def path_topic(vehicle: str) -> str:
    return f"/{vehicle}/path"


def _qos(*, keep_all: bool, latched: bool, reliable: bool = True, depth: int = 1):
    # rclpy is imported here, not at module level: the names above are read without ROS
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        depth=1000 if keep_all else depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def lockstep_qos():
    """Lockstep and per-step topics: RELIABLE, KEEP_ALL, VOLATILE."""
    return _qos(keep_all=True, latched=False)


def latched_qos():
    """Latched facts (run state, scenario, desired paths): RELIABLE, TRANSIENT_LOCAL, depth 1."""
    return _qos(keep_all=False, latched=True)


def viewer_qos():
    """Viewer topics (odometry): RELIABLE, KEEP_LAST VIEWER_DEPTH, VOLATILE. A
    KEEP_LAST writer overwrites its oldest sample instead of waiting for a reader's ack, and
    a RELIABLE one matches both reliable readers (the recorder) and best-effort ones."""
    return _qos(keep_all=False, latched=False, depth=VIEWER_DEPTH)


def tf_qos():
    """/tf as tf2_ros's TransformBroadcaster offers it (and its listeners expect): RELIABLE,
    KEEP_LAST TF_DEPTH, VOLATILE."""
    return _qos(keep_all=False, latched=False, depth=TF_DEPTH)


def robot_reader_qos():
    """What an async run reads a robot's standard topics with (the vehicle its odometry, the
    plant node its command): BEST_EFFORT, KEEP_LAST 1, VOLATILE. Only the latest sample
    counts, and a best-effort reader matches the RELIABLE writers of most drivers and the
    BEST_EFFORT (sensor data) ones of others; their writers are `viewer_qos` (RELIABLE,
    KEEP_LAST), which any reader matches."""
    return _qos(keep_all=False, latched=False, reliable=False, depth=1)


def watching_qos(*, latched: bool):
    """What a viewer (`cpf_sim.ros.viewer`) reads with: the run's volatile topics BEST_EFFORT,
    KEEP_LAST WATCH_DEPTH (a reader that falls behind loses samples, and cannot hold a writer
    back: no reliable writer waits for a best-effort reader's ack); the latched facts
    RELIABLE + TRANSIENT_LOCAL depth 1, from their KEEP_LAST writers, so a late viewer gets
    them and a stopped one holds nothing back either."""
    if latched:
        return latched_qos()
    return _qos(keep_all=False, latched=False, reliable=False, depth=WATCH_DEPTH)


def recording_qos(*, latched: bool, reliable: bool = True):
    """What the recorder subscribes with: KEEP_ALL, and the durability and reliability the
    publishers offer (as rosbag2 adapts)."""
    return _qos(keep_all=True, latched=latched, reliable=reliable)


def vehicle_topics(vehicle: str) -> list[tuple[str, str]]:
    """(topic, type) of every topic a vehicle's part of the run uses."""
    return [(packets_topic(vehicle), "cpf_msgs/msg/CoordinationPacket"),
            (inbox_topic(vehicle), "cpf_msgs/msg/Delivery"),
            (status_topic(vehicle), "cpf_msgs/msg/VehicleStatus"),
            (odom_topic(vehicle), "nav_msgs/msg/Odometry"),
            (path_topic(vehicle), "nav_msgs/msg/Path")]


def viewer_topics(vehicle: str) -> set[str]:
    """A vehicle's unsigned topics, for viewers (RViz): nothing of the run reads them."""
    return {odom_topic(vehicle), path_topic(vehicle)}


def run_topics(vehicles: list[str], *, tf: bool = False) -> list[tuple[str, str]]:
    """(topic, type) of every topic of a run with these vehicles (and /tf: `tf`, a run with
    external plants)."""
    out = [(CLOCK, "rosgraph_msgs/msg/Clock"), (STEP, "cpf_msgs/msg/Step"),
           (ACK, "cpf_msgs/msg/Ack"), (CONTROL, "cpf_msgs/msg/RunControl"),
           (SCENARIO, "cpf_msgs/msg/Scenario"), (RELAY_STATS, "cpf_msgs/msg/RelayStats"),
           (RELAY_FRAMES, "cpf_msgs/msg/FrameLog"), (STATUSES, "cpf_msgs/msg/StatusBatch")]
    for v in vehicles:
        out += vehicle_topics(v)
    return out + [(TF, TF_TYPE)] if tf else out


def step_bytes_max(vehicles: list[str]) -> int:
    """The most bytes a Step of a run with these vehicles takes on the wire: its fields are of
    fixed size but for the names and the link tags (one per vehicle), so its defaults' length
    with those, with 256 bytes to spare (padding). A longer one is refused before its tag is
    computed (~1 ms per 256 KB). (Without the link tags every genuine Step of more than 32
    vehicles was over the bound.)"""
    from cpf_msgs.msg import Step
    from rclpy.serialization import serialize_message
    return 256 + len(serialize_message(Step(vehicles=list(vehicles),
                                            inbox_counts=[0] * len(vehicles),
                                            link_macs=[0] * (8 * len(vehicles)))))
