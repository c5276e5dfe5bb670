"""How every node of the stack runs: signals handled by us, an orderly stop, no traceback.

Why not rclpy's own signal handlers: on SIGINT they shut the context down at once, from the
signal, so a timer callback already running publishes into a dead context (RCLError: publisher's
context is invalid) and a node's last words (the driver's torque off) race the shutdown. Here a
signal only asks the spin loop to end; the node then stops its timers, does its last work and is
destroyed before the context goes. Imported by the nodes only (it needs rclpy).
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable

from archimede_description.parameters import ParameterError


def run_node(make_node: Callable[[], object], name: str, argv: list[str] | None = None) -> int:
    """Start rclpy, build the node, spin until SIGINT or SIGTERM, stop it in order. A node that
    cannot be built (a bad parameter, a missing file) is one line on stderr and exit code 2. The
    node may define `stop()`: called after its timers are cancelled, before it is destroyed."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=argv if argv is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = make_node()
    except (ParameterError, ValueError, OSError) as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        for timer in list(node.timers):
            timer.cancel()
        stop_node = getattr(node, "stop", None)
        if stop_node is not None:
            stop_node()
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0
