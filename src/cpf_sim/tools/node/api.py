"""What the node verbs share (ros2node.api): graph queries, keyword-only arguments.

A node is hidden when its name starts with HIDDEN_NODE_PREFIX (the ROS convention), as the
cpf tool's own node does, so `cpf node list` leaves it out unless `--all` is given.
"""
from __future__ import annotations

from ..graph import HIDDEN_NODE_PREFIX

__all__ = ["get_node_names"]


def get_node_names(*, node, include_hidden_nodes: bool = False) -> list[str]:
    """The full names ('/ns/name') of the nodes in the graph, in discovery order."""
    return [ns + ("" if ns.endswith("/") else "/") + name
            for name, ns in node.get_node_names_and_namespaces()
            if include_hidden_nodes or (name and not name.startswith(HIDDEN_NODE_PREFIX))]
