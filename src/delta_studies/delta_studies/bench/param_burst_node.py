"""The ROS side of ``scripts/bench_param_burst``: the rclpy client node that sends the burst of
parameter sets and counts the answers (delta_studies.bench.param_burst runs the graphs)."""

from __future__ import annotations

import time

from delta_protocol.names import JOINTS, PARAMETER_EVENTS_TOPIC, controller_fqn

PARAMETER = "torque_limit_nm"
TARGET = controller_fqn(JOINTS[0])


def send_burst(domain: int, count: int, wait_s: float, settle_s: float, deadline_s: float) -> dict:
    """Wait for TARGET's parameter services, ``settle_s`` more, then send ``count`` set
    requests of PARAMETER (its current value) at once; wait up to ``deadline_s`` for the
    answers. Returns counts and times [s]."""
    import rclpy
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("bench_param_burst", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    # The target's own count of the sets it answered: each set publishes one ParameterEvent
    # (a no-op set too), whatever happens to the response on its way back.
    events: list[float] = []
    node.create_subscription(
        ParameterEvent,
        PARAMETER_EVENTS_TOPIC,
        lambda msg: events.append(time.monotonic()) if msg.node == TARGET else None,
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE),
    )
    try:
        # keep-all: rclpy's default client QoS keeps the last 10 responses only, so a burst's
        # responses taken more slowly than they arrive would be dropped here, not by the target
        client = AsyncParameterClient(
            node,
            TARGET,
            qos_profile=QoSProfile(
                history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE
            ),
        )
        if not client.wait_for_services(wait_s):
            return {"answered": 0, "sent": 0, "error": "parameter services not found"}
        # A request sent while the service's reader has not yet matched the client's writer is
        # lost (the client saw the service on the graph, which says nothing of the other side):
        # ask again, a few times.
        for _ in range(3):
            future = client.get_parameters([PARAMETER])
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            if future.result() is not None:
                break
        else:
            return {"answered": 0, "sent": 0, "error": f"no answer to a get of {PARAMETER}"}
        value = future.result().values[0].double_value
        time.sleep(settle_s)
        executor.spin_once(timeout_sec=0.0)
        events.clear()
        t0 = time.monotonic()
        futures = [client.set_parameters([Parameter(PARAMETER, value=value)]) for _ in range(count)]
        sent_s = time.monotonic() - t0
        end = t0 + deadline_s
        last = t0
        while time.monotonic() < end and not all(f.done() for f in futures):
            executor.spin_once(timeout_sec=0.01)
            if any(f.done() for f in futures):
                last = time.monotonic()
        answered = sum(1 for f in futures if f.done() and f.result() is not None)
        ok = sum(
            1
            for f in futures
            if f.done() and f.result() is not None and f.result().results[0].successful
        )
        return {
            "sent": count,
            "sent_in_s": sent_s,
            "answered": answered,
            "successful": ok,
            "answered_in_s": last - t0,
            "target_answered": len(events),
            "target_answered_in_s": (events[-1] - t0) if events else 0.0,
            # CLOCK_MONOTONIC, as the plant's timing report has its clock start
            "sent_at_monotonic_s": t0,
        }
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
