"""LeanExecutor runs what rclpy's SingleThreadedExecutor runs: timers, subscriptions (also raw
and with message info), services (also coroutine callbacks), clients with their futures' done
callbacks, tasks; it leaves TakenByThread subscriptions alone and ends spin on a callback's error."""
import pytest
from std_msgs.msg import String
from std_srvs.srv import Trigger

from swingboard_common.intake import TakenByThread, taken_by_thread
from swingboard_common.lean_executor import LeanExecutor

pytestmark = pytest.mark.node


@pytest.fixture
def lean(ros_context):
    made = []

    def make(*nodes):
        executor = LeanExecutor(context=ros_context)
        for node in nodes:
            executor.add_node(node)
        made.append(executor)
        return executor
    yield make
    for executor in made:
        executor.shutdown(timeout_sec=1.0)


def test_timers_subscriptions_services_clients_and_done_callbacks_run(ros_nodes, lean, spin):
    node = ros_nodes.node("lean_probe")
    seen = {"timer": 0, "plain": [], "raw": [], "info": [], "done": [], "async": [], "task": []}
    node.create_timer(0.01, lambda: seen.__setitem__("timer", seen["timer"] + 1))
    node.create_subscription(String, "/lean/topic", lambda m: seen["plain"].append(m.data), 10)
    node.create_subscription(String, "/lean/topic", lambda m: seen["raw"].append(m), 10, raw=True)
    node.create_subscription(String, "/lean/topic", lambda m, info: seen["info"].append(info), 10)
    taken = node.create_subscription(String, "/lean/topic", taken_by_thread, 10, callback_group=TakenByThread())

    def serve(request, response):
        response.success, response.message = True, "served"
        return response

    async def serve_async(request, response):
        response.success, response.message = True, "served async"
        return response

    node.create_service(Trigger, "/lean/trigger", serve)
    node.create_service(Trigger, "/lean/trigger_async", serve_async)
    client = node.create_client(Trigger, "/lean/trigger")
    client_async = node.create_client(Trigger, "/lean/trigger_async")
    publisher = node.create_publisher(String, "/lean/topic", 10)
    executor = lean(node)
    assert spin(executor, lambda: publisher.get_subscription_count() == 4 and client.service_is_ready()
                and client_async.service_is_ready(), 20.0)
    for text in ("a", "b", "c"):
        publisher.publish(String(data=text))
    future = client.call_async(Trigger.Request())
    future.add_done_callback(lambda f: seen["done"].append(f.result().message))
    future_async = client_async.call_async(Trigger.Request())
    future_async.add_done_callback(lambda f: seen["async"].append(f.result().message))
    executor.create_task(lambda: seen["task"].append("ran"))
    assert spin(executor, lambda: len(seen["plain"]) == 3 and len(seen["raw"]) == 3 and len(seen["info"]) == 3
                and seen["done"] and seen["async"] and seen["task"] and seen["timer"] >= 3, 20.0)
    assert seen["plain"] == ["a", "b", "c"]
    assert all(isinstance(raw, bytes) for raw in seen["raw"])
    assert all("received_timestamp" in info for info in seen["info"])
    assert seen["done"] == ["served"] and seen["async"] == ["served async"] and seen["task"] == ["ran"]
    # The executor never took the TakenByThread subscription's messages: they still wait.
    assert [taken.handle.take_message(String, False)[0].data for _ in range(3)] == ["a", "b", "c"]


def test_a_callback_error_ends_spin_once(ros_nodes, lean):
    node = ros_nodes.node("lean_error")

    def fail():
        raise RuntimeError("callback failed")

    node.create_timer(0.001, fail)
    executor = lean(node)
    with pytest.raises(RuntimeError, match="callback failed"):
        for _ in range(1000):
            executor.spin_once(timeout_sec=0.05)


def test_spin_until_future_complete(ros_nodes, lean):
    node = ros_nodes.node("lean_future")
    executor = lean(node)
    future = executor.create_task(lambda: "done")
    executor.spin_until_future_complete(future, timeout_sec=5.0)
    assert future.result() == "done"
