"""A participant of the bare lockstep barrier: acks every Step at once (benchmark only)."""
import sys

from cpf_msgs.msg import Ack, Step
from rclpy.node import Node

from cpf_msgs_py import topics
from cpf_sim.ros.participant import ReadinessGate, Requirement, RunEnd
from cpf_sim.ros.runtime import Process, run_process


class BarrierParticipant(Node):
    """Acks Step k as soon as it arrives: what the lockstep barrier costs with no work."""

    def __init__(self, name: str):
        super().__init__(name, start_parameter_services=False)
        self.participant = name
        self.ack_pub = self.create_publisher(Ack, topics.ACK, topics.lockstep_qos())
        self.step_sub = self.create_subscription(Step, topics.STEP, self.on_step,
                                                 topics.lockstep_qos())

    def on_step(self, msg):
        self.ack_pub.publish(Ack(step=msg.step, participant=self.participant))


def make(name: str) -> Process:
    node = BarrierParticipant(name)
    ReadinessGate(node, name, [Requirement("a Step writer", node.step_sub.get_publisher_count, 1)],
                  ack_readers=1, ack_pub=node.ack_pub)
    return Process([node], RunEnd(node).exit_status)


def main():
    return run_process(lambda: make(sys.argv[1]), label="participant")


if __name__ == "__main__":
    sys.exit(main())
