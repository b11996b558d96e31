"""ift_ros.ros.runtime.serve.threaded: a long request runs in a worker while the executor keeps serving; a request
``inline`` says is short runs in the executor thread; an unexpected exception is answered, not raised."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from typing import Any

import pytest
from rclpy.node import Node
from std_srvs.srv import SetBool

from ift_ros.ros.runtime import Caller, threaded
from tests.ros.runtime.pair import server_and_caller

pytestmark = pytest.mark.ros


@pytest.fixture
def served() -> Iterator[tuple[Caller, Any, list[str], threading.Thread]]:
    """A server whose SetBool runs inline when ``data`` is true; each answer records the thread it ran in."""
    ran_in: list[str] = []

    def setup(server: Node) -> None:
        def handle(req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
            ran_in.append(threading.current_thread().name)
            if not req.data and sum(not name.startswith("server-executor") for name in ran_in) == 2:
                raise RuntimeError("boom")  # the second request that runs in a worker fails unexpectedly
            resp.success = True
            return resp

        server.create_service(SetBool, "~/run", threaded(server, handle, inline=lambda req: bool(req.data)))

    with server_and_caller(setup) as (_, caller, spinner):
        yield caller, caller.client(SetBool, "/server/run"), ran_in, spinner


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
