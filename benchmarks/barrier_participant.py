"""A participant of the bare lockstep barrier: acks every Step at once (benchmark only)."""
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from cpf_msgs_py.lean_node import LeanLoop, LeanNode

from cpf_msgs.msg import Ack, RunControl, Step
from cpf_msgs_py import topics


class BarrierParticipant(LeanNode):
    def __init__(self, name: str):
        super().__init__(name)
        self.name, self.done = name, False
        self.ack_pub = self.create_publisher(Ack, topics.ACK, topics.lockstep_qos())
        self.step_sub = self.create_subscription(Step, topics.STEP, self.on_step,
                                                 topics.lockstep_qos())
        self.create_subscription(RunControl, topics.CONTROL, self.on_control,
                                 topics.latched_qos())
        self.timer = self.create_timer(0.05, self.announce_ready)

    def announce_ready(self):
        if self.ack_pub.get_subscription_count() >= 1 and self.step_sub.get_publisher_count() >= 1:
            self.timer.cancel()
            self.ack_pub.publish(Ack(step=topics.READY_STEP, participant=self.name))

    def on_step(self, msg):
        self.ack_pub.publish(Ack(step=msg.step, participant=self.name))

    def on_control(self, msg):
        self.done = msg.state != RunControl.RUNNING


def main():
    rclpy.init(args=sys.argv)
    node = BarrierParticipant(sys.argv[1])
    executor = LeanLoop(node)
    try:
        while rclpy.ok() and not node.done:
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
