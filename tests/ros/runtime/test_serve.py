"""ift_ros.ros.runtime.serve.threaded: a long request runs in a worker while the executor keeps serving; a request
``inline`` says is short runs in the executor thread; an unexpected exception is answered, not raised."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

import pytest

pytestmark = pytest.mark.ros

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from ift_ros.ros.runtime import Caller, threaded  # noqa: E402
from ift_ros.ros.runtime.serve import shutdown_pool  # noqa: E402
from tests.ros.conftest import fresh_domain_id  # noqa: E402


@pytest.fixture
def served() -> Iterator[tuple[Caller, Any, list[str], threading.Thread]]:
    """A server whose SetBool runs inline when ``data`` is true; each answer records the thread it ran in."""
    context = Context()
    rclpy.init(context=context, domain_id=fresh_domain_id(), signal_handler_options=SignalHandlerOptions.NO)
    server = rclpy.create_node("server", context=context)
    ran_in: list[str] = []

    def handle(req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        ran_in.append(threading.current_thread().name)
        if not req.data and sum(not name.startswith("server-executor") for name in ran_in) == 2:
            raise RuntimeError("boom")  # the second request that runs in a worker fails unexpectedly
        resp.success = True
        return resp

    server.create_service(SetBool, "~/run", threaded(server, handle, inline=lambda req: bool(req.data)))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(server)

    def spin() -> None:
        with contextlib.suppress(ExternalShutdownException):
            executor.spin()

    spinner = threading.Thread(target=spin, daemon=True, name="server-executor")
    spinner.start()
    client = rclpy.create_node("client", context=context)
    caller = Caller(client)
    srv = caller.client(SetBool, "/server/run")
    try:
        yield caller, srv, ran_in, spinner
    finally:
        executor.shutdown(timeout_sec=1.0)
        shutdown_pool(server)
        caller.destroy()
        client.destroy_node()
        server.destroy_node()
        rclpy.shutdown(context=context)


def test_inline_requests_run_in_the_executor_thread_the_others_in_a_worker(served: Any) -> None:
    caller, srv, ran_in, spinner = served
    assert caller.call(srv, SetBool.Request(data=True), 10.0).success
    assert caller.call(srv, SetBool.Request(data=False), 10.0).success
    assert ran_in[0] == spinner.name
    assert ran_in[1] != spinner.name and ran_in[1].startswith("server-worker")


def test_an_unexpected_error_in_a_worker_is_answered(served: Any) -> None:
    caller, srv, _, _ = served
    assert caller.call(srv, SetBool.Request(data=False), 10.0).success
    ans = caller.call(srv, SetBool.Request(data=False), 10.0)  # the second one in a worker: raises
    assert not ans.success and "internal error in server" in ans.message and "boom" in ans.message
    assert caller.call(srv, SetBool.Request(data=True), 10.0).success  # and the node keeps serving
