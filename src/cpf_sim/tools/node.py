"""`cpf node list`: ros2node's list verb, same flags and output."""
from __future__ import annotations

import sys

from . import GraphNode, add_graph_arguments

HIDDEN_NODE_PREFIX = "_"


class ListVerb:
    """Output a list of available nodes."""

    name = "list"

    def add_arguments(self, parser):
        parser.add_argument("-a", "--all", action="store_true",
                            help="Display all nodes even hidden ones")
        parser.add_argument("-c", "--count-nodes", "--count", action="store_true",
                            help="Only display the number of nodes discovered")
        add_graph_arguments(parser)

    def main(self, args):
        with GraphNode(args) as g:
            g.discover()
            names = [
                ns + ("" if ns.endswith("/") else "/") + name
                for name, ns in g.node.get_node_names_and_namespaces()
                if args.all or (name and not name.startswith(HIDDEN_NODE_PREFIX))]
        if args.count_nodes:
            print(len(names))
        elif names:
            names.sort()
            if len(set(names)) < len(names):
                print("WARNING: Be aware that there are nodes in the graph that share an exact "
                      "name, which can have unintended side effects.", file=sys.stderr)
            print(*names, sep="\n")
        return 0


VERBS = [ListVerb]
