"""--ros2-connect: the ROS 2 side on a site's router (an rmw_zenohd stand-in), the mission on its own."""

from __future__ import annotations

import contextlib
import queue
import time


from executive import bus
from executive.messages import Ignore, Pose, Reply, TourReport, decode, encode
from executive.ros2 import Ros2Options, types, wire
from executive.ros2.bridge import AgentBridge, SupervisorBridge
from tests.executive.test_ros2_start import _call
from tests.common import open_session


def test_ros2_connect_puts_topics_and_services_on_the_site_router():
    mission_ep, site_ep = (f"tcp/127.0.0.1:{bus.free_port()}" for _ in range(2))
    ks = bus.KeySpace("Site Test")
    with contextlib.ExitStack() as stack:
        mission = stack.enter_context(open_session(bus.router_config([mission_ep])))
        site = stack.enter_context(open_session(bus.router_config([site_ep])))  # the site's rmw_zenohd
        commands: list = []

        def on_command(query) -> None:  # the supervisor's command queryable, as the CLI reaches it
            cmd, _ = decode("command", query.payload.to_bytes())
            commands.append(cmd)
            query.reply(ks.command, encode(Reply(ok=True, command=type(cmd).__name__, message=f"ignoring {','.join(cmd.ids)}")))

        stack.enter_context(mission.declare_queryable(ks.command, on_command))
        on_site: queue.SimpleQueue = queue.SimpleQueue()
        on_mission: list = []
        stack.enter_context(site.declare_subscriber("0/**", lambda s: on_site.put(str(s.key_expr))))
        stack.enter_context(mission.declare_subscriber("0/**", lambda s: on_mission.append(str(s.key_expr))))
        opts = Ros2Options(domain=0, connect=site_ep)
        stack.enter_context(AgentBridge(mission, ks, "r1", opts))
        stack.enter_context(SupervisorBridge(mission, ks, opts))
        pub = stack.enter_context(mission.declare_publisher(ks.pose("r1")))
        tour = stack.enter_context(mission.declare_publisher(ks.tour("r1")))
        got: set[str] = set()
        deadline = time.monotonic() + 10
        while len(got) < 3:  # re-put until the site subscriber's declaration has reached the bridge's session
            assert time.monotonic() < deadline, got
            pub.put(encode(Pose(robot="r1", x=1.0, y=2.0, heading=0.0, plan_seq=1, state="driving", remaining=1.0)))
            tour.put(encode(TourReport(robot="r1", plan_seq=1, start=0, end=0, edges=[0], waypoints=[(0, 0), (1, 0)], length=1.0)))
            with contextlib.suppress(queue.Empty):
                while True:
                    got.add(on_site.get(timeout=0.2))
        assert got == {
            wire.data_key(0, "/bcov/site_test/r1/pose", types.MSG["pose"], types.type_hash(types.MSG["pose"])),
            wire.data_key(0, "/bcov/site_test/r1/path", types.MSG["path"], types.type_hash(types.MSG["path"])),
            wire.data_key(0, "/tf", types.MSG["tf"], types.type_hash(types.MSG["tf"])),
        }
        assert on_mission == []  # nothing ROS on the mission's router
        tokens = [str(r.ok.key_expr) for r in site.liveliness().get("@ros2_lv/0/**", timeout=2.0) if r.ok]
        assert {t.split("/")[8] for t in tokens if "/NN/" in t} == {"r1", "supervisor"}
        assert not [r for r in mission.liveliness().get("@ros2_lv/**", timeout=1.0) if r.ok]
        client = stack.enter_context(open_session(bus.client_config([site_ep])))
        resp = _call(client, "/bcov/site_test/ignore", types.SRV["ignore"],
                     types.message("bcov_msgs/srv/Ignore_Request", object_ids=["tank-1", "tank-2"]), 5, wire.gid_of("c"))
        assert resp.success and resp.message == "ignoring tank-1,tank-2"
        assert commands == [Ignore(ids=["tank-1", "tank-2"], stamp=commands[0].stamp)]
