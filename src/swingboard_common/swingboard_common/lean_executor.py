"""A single-threaded executor that runs ready callbacks directly, without a Task per message.

rclpy's ``SingleThreadedExecutor`` (ros-jazzy-rclpy 7.1.6) wraps every ready callback in a
:class:`rclpy.task.Task` (a coroutine), and its handler triggers the executor's guard condition
two or three times per callback, so that the next ``spin_once`` returns from its wait at once
and rebuilds the whole wait set a second time for nothing. For a node taking a 250 Hz topic that
is most of the node's CPU (``bench/bench_executor_cost.py`` measures it). :class:`LeanExecutor`
keeps rclpy's wait (the same entities, the same filters, the same callback groups: an entity whose
group cannot execute it, such as :class:`~swingboard_common.intake.TakenByThread`, is not waited
on) and then runs every ready timer, subscription, service and client callback of that wait in
place, in rclpy's order (timers, subscriptions, clients, services per node). What it does not run
itself goes through rclpy's own machinery unchanged: pending tasks (``create_task``, a future's
done callbacks, coroutine callbacks), guard conditions with callbacks and waitables. A callback's
exception ends ``spin`` as in rclpy.
"""
from __future__ import annotations

import inspect
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities


class LeanExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor whose ready callbacks run directly after the wait (module docstring)."""

    def __init__(self, *, context=None) -> None:
        super().__init__(context=context)
        self._cache = None                 # (key, the entities waited on, their rclpy WaitSet)

    def shutdown(self, timeout_sec=None) -> bool:
        done = super().shutdown(timeout_sec)
        if self._cache is not None:
            self._cache[-1].destroy_when_not_in_use()
            self._cache = None
        return done

    def _entities(self, nodes):
        """The entities to wait on (those their callback group lets run) and a wait set for them,
        made again only when a node's entities changed (one created or destroyed)."""
        key = tuple(id(entity) for node in nodes for entity in (
            node, *node._subscriptions, *node._timers, *node._clients, *node._services, *node.waitables))
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1:]
        runnable = lambda entities: [e for node in nodes for e in entities(node) if e.callback_group.can_execute(e)]
        subscriptions, timers = runnable(lambda n: n.subscriptions), runnable(lambda n: n.timers)
        clients, services = runnable(lambda n: n.clients), runnable(lambda n: n.services)
        waitables = runnable(lambda n: n.waitables)
        count = NumberOfEntities(len(subscriptions), 2, len(timers), len(clients), len(services))
        for waitable in waitables:
            count += waitable.get_num_entities()
        if self._cache is not None:
            self._cache[-1].destroy_when_not_in_use()
        wait_set = _rclpy.WaitSet(count.num_subscriptions, count.num_guard_conditions, count.num_timers,
                                  count.num_clients, count.num_services, count.num_events, self._context.handle)
        self._cache = (key, subscriptions, timers, clients, services, waitables, wait_set)
        return self._cache[1:]

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
        nodes = self.get_nodes()
        with self._tasks_lock:         # rclpy keeps a task it ran until its next round: drop the done ones
            self._tasks = [entry for entry in self._tasks if not entry[0].done()]
            pending = bool(self._tasks)
        guarded = any(True for node in nodes for _ in node.guards)
        if pending or guarded or not isinstance(timeout_sec, (int, float, type(None))):
            super()._spin_once_impl(timeout_sec, wait_condition)   # rclpy's own path
            return
        if self._is_shutdown or wait_condition():
            return
        self._cb_iter = None               # rclpy's generator of an earlier wait: this wait sees what is ready
        subscriptions, timers, clients, services, waitables, wait_set = self._entities(nodes)
        guards = (self._guard, self._sigint_gc)
        handles = [entity.handle for entity in (*subscriptions, *timers, *clients, *services, *guards)]
        entered = []
        try:
            for handle in (*handles, *waitables, self._context.handle):
                try:
                    handle.__enter__()     # not destroyed while it is waited on
                except InvalidHandle:
                    continue
                entered.append(handle)
            if len(entered) < len(handles) + len(waitables) + 1:
                self._cache = None         # an entity is being destroyed: rclpy's path, which skips it
                super()._spin_once_impl(timeout_sec, wait_condition)
                return
            wait_set.clear_entities()
            for sub in subscriptions:
                wait_set.add_subscription(sub.handle)
            for client in clients:
                wait_set.add_client(client.handle)
            for service in services:
                wait_set.add_service(service.handle)
            for timer in timers:
                wait_set.add_timer(timer.handle)
            for guard in guards:
                wait_set.add_guard_condition(guard.handle)
            for waitable in waitables:
                waitable.add_to_wait_set(wait_set)
            wait_set.wait(timeout_sec_to_nsec(timeout_sec))
            if self._is_shutdown:
                return
            if not self._context.ok():
                raise ExternalShutdownException()
            ready_waitables = [w for w in waitables if w.is_ready(wait_set)]
            ready = wait_set.get_ready_entities("subscription")
            ready_subs = [s for s in subscriptions if s.handle.pointer in ready] if ready else ()
            ready = wait_set.get_ready_entities("timer")
            ready_timers = [t for t in timers if t.handle.pointer in ready and t.handle.is_timer_ready()] \
                if ready else ()
            ready = wait_set.get_ready_entities("client")
            ready_clients = [c for c in clients if c.handle.pointer in ready] if ready else ()
            ready = wait_set.get_ready_entities("service")
            ready_services = [s for s in services if s.handle.pointer in ready] if ready else ()
        finally:
            for handle in reversed(entered):
                handle.__exit__(None, None, None)
        for waitable in ready_waitables:      # QoS events and the like: rare, rclpy's task machinery
            self.create_task(waitable.execute, waitable.take_data())
        for timer in ready_timers:            # rclpy's order: timers, subscriptions, clients, services
            self._run_timer(timer)
        for sub in ready_subs:
            self._run_subscription(sub)
        for client in ready_clients:
            self._run_client(client)
        for service in ready_services:
            self._run_service(service)

    def _call(self, callback, *args):
        """Run a callback in place; a coroutine function goes to rclpy's task machinery."""
        if inspect.iscoroutinefunction(callback):
            return self.create_task(callback, *args), True
        return callback(*args), False

    def _run_timer(self, timer) -> None:
        if self._take(timer, lambda handle: handle.call_timer() or True):
            self._call(timer.callback)

    @staticmethod
    def _take(entity, take):
        """``take(handle)`` while the entity's handle is held; None if the entity is being destroyed."""
        try:
            with entity.handle:
                return take(entity.handle)
        except InvalidHandle:
            return None

    def _run_subscription(self, sub) -> None:
        taken = self._take(sub, lambda handle: handle.take_message(sub.msg_type, sub.raw))
        if taken is None:
            return
        if sub._callback_type is Subscription.CallbackType.MessageOnly:
            self._call(sub.callback, taken[0])
        else:
            self._call(sub.callback, *taken)

    def _run_client(self, client) -> None:
        header, response = self._take(client, lambda handle: handle.take_response(client.srv_type.Response)) \
            or (None, None)
        if header is None:
            return
        try:
            future = client.get_pending_request(header.request_id.sequence_number)
        except KeyError:                      # the request was cancelled
            return
        future._set_executor(self)
        future.set_result(response)           # done callbacks become tasks, run by rclpy's path

    def _run_service(self, service) -> None:
        request, header = self._take(service, lambda handle: handle.service_take_request(
            service.srv_type.Request)) or (None, None)
        if header is None:
            return
        if inspect.iscoroutinefunction(service.callback):
            async def answer():
                service.send_response(await service.callback(request, service.srv_type.Response()), header)
            self.create_task(answer)
            return
        service.send_response(service.callback(request, service.srv_type.Response()), header)


__all__ = ["LeanExecutor", "ShutdownException"]
