"""A participant of the bare lockstep barrier: acks every Step at once (benchmark only)."""
import sys

from cpf_msgs.msg import Ack, Step
from cpf_msgs_py import topics
from cpf_msgs_py.lean_node import LeanNode, run_node


class BarrierParticipant(LeanNode):
    def __init__(self, name: str):
        super().__init__(name)
        self.name = name
        self.ack_pub = self.create_publisher(Ack, topics.ACK, topics.lockstep_qos())
        self.step_sub = self.create_subscription(Step, topics.STEP, self.on_step,
                                                 topics.lockstep_qos())
        self.stop_at_run_end()
        self.timer = self.create_timer(0.05, self.announce_ready)

    def announce_ready(self):
        if self.ack_pub.get_subscription_count() >= 1 and self.step_sub.get_publisher_count() >= 1:
            self.timer.cancel()
            self.ack_pub.publish(Ack(step=topics.READY_STEP, participant=self.name))

    def on_step(self, msg):
        self.ack_pub.publish(Ack(step=msg.step, participant=self.name))


def main():
    return run_node(lambda: BarrierParticipant(sys.argv[1]), label="participant")


if __name__ == "__main__":
    sys.exit(main())
